//! The diagonal Gaussian policy π(a|s) = N(μ(s), diag σ²).

use candle_core::{D, DType, Module, Result, Tensor, Var};
use rand::Rng;

use super::{DEVICE, Mlp};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Where σ comes from.
#[derive(Clone)]
pub enum LogStd {
    /// One head outputs μ and log σ for each state, as in the BGAIL authors' code.
    StateDependent,
    /// A learned log σ shared by all states (vanilla GAIL's policy), initialised at 0.
    Constant(Var),
}

#[derive(Clone)]
pub struct GaussianPolicy {
    pub net: Mlp,
    pub log_std: LogStd,
    act_dim: usize,
}

/// A batch of Gaussians: mean and log σ, both `[batch, act_dim]`.
pub struct Dist {
    pub mean: Tensor,
    pub log_std: Tensor,
}

impl GaussianPolicy {
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        state_dependent_std: bool,
        dtype: DType,
        rng: &mut impl Rng,
    ) -> Result<Self> {
        let outputs = if state_dependent_std { 2 * act_dim } else { act_dim };
        let net = Mlp::new(obs_dim, hidden, outputs, 0.01, dtype, rng)?;
        let log_std = if state_dependent_std {
            LogStd::StateDependent
        } else {
            LogStd::Constant(Var::from_tensor(&Tensor::zeros(act_dim, dtype, &DEVICE)?)?)
        };
        Ok(Self { net, log_std, act_dim })
    }

    pub fn obs_dim(&self) -> usize {
        self.net.inputs()
    }

    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    pub fn dtype(&self) -> DType {
        self.net.dtype()
    }

    pub fn state_dependent_std(&self) -> bool {
        matches!(self.log_std, LogStd::StateDependent)
    }

    /// The distribution at each row of `obs` (already normalised), `[batch, obs_dim]`.
    pub fn dist(&self, obs: &Tensor) -> Result<Dist> {
        let out = self.net.forward(obs)?;
        match &self.log_std {
            LogStd::StateDependent => Ok(Dist {
                mean: out.narrow(D::Minus1, 0, self.act_dim)?,
                log_std: out.narrow(D::Minus1, self.act_dim, self.act_dim)?,
            }),
            LogStd::Constant(log_std) => {
                let log_std = log_std.as_tensor().unsqueeze(0)?.broadcast_as(out.shape())?;
                Ok(Dist { mean: out, log_std })
            }
        }
    }

    /// The parameters in their fixed order: the net's layers, then `log_std` if constant.
    pub fn named_vars(&self) -> Vec<(String, Var)> {
        let mut vars = self.net.named_vars();
        if let LogStd::Constant(v) = &self.log_std {
            vars.push(("log_std".into(), v.clone()));
        }
        vars
    }
}

impl Dist {
    pub fn detach(&self) -> Dist {
        Dist { mean: self.mean.detach(), log_std: self.log_std.detach() }
    }

    /// log π(a|s) for each row, `[batch]`.
    pub fn log_prob(&self, actions: &Tensor) -> Result<Tensor> {
        let d = self.mean.dim(D::Minus1)? as f64;
        let z = ((actions - &self.mean)? / self.log_std.exp()?)?;
        let quad = z.sqr()?.sum(D::Minus1)?;
        let log_det = self.log_std.sum(D::Minus1)?;
        quad.affine(-0.5, -0.5 * d * LN_2PI)? - log_det
    }

    /// KL(self ‖ other) for each row, `[batch]`.
    pub fn kl(&self, other: &Dist) -> Result<Tensor> {
        let var_self = (&self.log_std * 2.0)?.exp()?;
        let var_other = (&other.log_std * 2.0)?.exp()?;
        let num = (var_self + (&self.mean - &other.mean)?.sqr()?)?;
        let term = ((&other.log_std - &self.log_std)? + (num / (var_other * 2.0)?)?)?;
        term.affine(1.0, -0.5)?.sum(D::Minus1)
    }

    /// Differential entropy of each row, `[batch]`.
    pub fn entropy(&self) -> Result<Tensor> {
        let d = self.mean.dim(D::Minus1)? as f64;
        self.log_std.sum(D::Minus1)?.affine(1.0, 0.5 * d * (1.0 + LN_2PI))
    }
}
