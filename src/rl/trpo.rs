//! Trust-region policy optimisation (Schulman et al. 2015), as the BGAIL authors run it:
//! the natural gradient by conjugate gradient on Fisher-vector products, then a backtracking
//! line search under the KL bound.

use candle_core::{Result, Tensor};

use crate::nn::params::dot;
use crate::nn::policy::Dist;
use crate::nn::{GaussianPolicy, Params, check_second_order_autodiff, to_f64};

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrpoConfig {
    pub max_kl: f64,
    pub cg_iters: usize,
    pub cg_damping: f64,
    /// The FVP uses every `fvp_subsample`-th sample (1 uses all).
    pub fvp_subsample: usize,
    pub line_search_steps: usize,
}

impl Default for TrpoConfig {
    fn default() -> Self {
        Self { max_kl: 0.01, cg_iters: 10, cg_damping: 0.1, fvp_subsample: 5, line_search_steps: 10 }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrpoStats {
    /// Mean KL(old ‖ new) over the batch after the step (0 if rejected).
    pub kl: f64,
    pub entropy: f64,
    pub surrogate_gain: f64,
    /// Fraction of the full step taken; `None` when the line search kept the old parameters.
    pub step_fraction: Option<f64>,
}

/// F v, where F is the Hessian of the mean KL(old ‖ π_θ) at θ = θ_old: the Fisher information
/// of the policy. Computed by double backprop: ∇_θ (∇_θ KL · v).
pub fn fisher_vector_product(
    policy: &GaussianPolicy,
    params: &Params,
    obs: &Tensor,
    old: &Dist,
    v: &[f64],
) -> Result<Vec<f64>> {
    FisherOperator::new(policy, params, obs, old)?.apply(v)
}

/// The Fisher information at the current parameters, ready to multiply vectors: the graph of
/// ∇_θ KL is built once, and each product is one more backward pass through it. Conjugate
/// gradient takes 11 products per TRPO step; the first-order pass they share is done once.
pub struct FisherOperator<'a> {
    params: &'a Params,
    kl_grads: candle_core::backprop::GradStore,
}

impl<'a> FisherOperator<'a> {
    pub fn new(policy: &GaussianPolicy, params: &'a Params, obs: &Tensor, old: &Dist) -> Result<Self> {
        check_second_order_autodiff().map_err(candle_core::Error::Msg)?;
        let kl = old.kl(&policy.dist(obs)?)?.mean_all()?;
        Ok(Self { params, kl_grads: kl.backward()? })
    }

    /// F v.
    pub fn apply(&self, v: &[f64]) -> Result<Vec<f64>> {
        let grad_dot_v = self.params.dot_grads(&self.kl_grads, v)?;
        self.params.flat_grad(&grad_dot_v.backward()?)
    }
}

/// Solves A x = b for symmetric positive-definite A given as a product `a(v) = A v`,
/// starting from x = 0.
pub fn conjugate_gradient(
    mut a: impl FnMut(&[f64]) -> Result<Vec<f64>>,
    b: &[f64],
    iters: usize,
    tol: f64,
) -> Result<Vec<f64>> {
    let mut x = vec![0.0; b.len()];
    let mut r = b.to_vec();
    let mut p = b.to_vec();
    let mut rr = dot(&r, &r);
    for _ in 0..iters {
        if rr < tol {
            break;
        }
        let ap = a(&p)?;
        let alpha = rr / dot(&p, &ap);
        for i in 0..x.len() {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        let rr_new = dot(&r, &r);
        let beta = rr_new / rr;
        for i in 0..p.len() {
            p[i] = r[i] + beta * p[i];
        }
        rr = rr_new;
    }
    Ok(x)
}

/// The step a line search accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    pub fraction: f64,
    pub theta: Vec<f64>,
    pub surrogate: f64,
    pub kl: f64,
}

/// Backtracking line search from `theta_old` along `full_step`: tries fractions 1, ½, ¼, …
/// (`steps` of them) and accepts the first whose surrogate and KL (from `evaluate`) are
/// finite, whose KL is at most 1.5·`max_kl` and whose surrogate improves on `surrogate_old`.
/// Returns the accepted step, or `None`: then the caller keeps θ_old.
pub fn line_search(
    theta_old: &[f64],
    full_step: &[f64],
    surrogate_old: f64,
    max_kl: f64,
    steps: usize,
    mut evaluate: impl FnMut(&[f64]) -> Result<(f64, f64)>,
) -> Result<Option<Accepted>> {
    let mut fraction = 1.0;
    for _ in 0..steps {
        let theta: Vec<f64> = theta_old.iter().zip(full_step).map(|(t, s)| t + fraction * s).collect();
        let (surrogate, kl) = evaluate(&theta)?;
        if surrogate.is_finite() && kl.is_finite() && kl <= 1.5 * max_kl && surrogate > surrogate_old {
            return Ok(Some(Accepted { fraction, theta, surrogate, kl }));
        }
        fraction *= 0.5;
    }
    Ok(None)
}

/// One TRPO update of `policy` on a batch: normalised observations `[B, obs_dim]`, the
/// sampled actions `[B, act_dim]` and standardised advantages `[B]`.
pub fn trpo_step(
    policy: &GaussianPolicy,
    obs: &Tensor,
    actions: &Tensor,
    advantages: &Tensor,
    cfg: &TrpoConfig,
) -> Result<TrpoStats> {
    let params = Params::new(policy.named_vars());
    let theta_old = params.flatten()?;
    let old = policy.dist(obs)?.detach();
    let old_log_prob = old.log_prob(actions)?;
    let surrogate = |dist: &Dist| -> Result<Tensor> {
        (dist.log_prob(actions)? - &old_log_prob)?.exp()?.mul(advantages)?.mean_all()
    };
    let surrogate_loss = surrogate(&policy.dist(obs)?)?;
    let surrogate_old = surrogate_loss.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()?;
    let g = params.flat_grad(&surrogate_loss.backward()?)?;
    if dot(&g, &g) == 0.0 || !g.iter().all(|x| x.is_finite()) {
        return Ok(TrpoStats { entropy: mean(&old.entropy()?)?, ..Default::default() });
    }

    // The Fisher matrix is estimated on a subsample, as in the authors' code.
    let (fvp_obs, fvp_old) = if cfg.fvp_subsample > 1 {
        let rows = obs.dim(0)?;
        let idx: Vec<u32> = (0..rows as u32).step_by(cfg.fvp_subsample).collect();
        let idx = Tensor::new(idx.as_slice(), obs.device())?;
        (
            obs.index_select(&idx, 0)?,
            Dist {
                mean: old.mean.contiguous()?.index_select(&idx, 0)?,
                log_std: old.log_std.contiguous()?.index_select(&idx, 0)?,
            },
        )
    } else {
        (obs.clone(), old.detach())
    };
    let fisher = FisherOperator::new(policy, &params, &fvp_obs, &fvp_old)?;
    let damped_fvp = |v: &[f64]| -> Result<Vec<f64>> {
        let mut fv = fisher.apply(v)?;
        fv.iter_mut().zip(v).for_each(|(f, x)| *f += cfg.cg_damping * x);
        Ok(fv)
    };
    let step_dir = conjugate_gradient(damped_fvp, &g, cfg.cg_iters, 1e-10)?;
    let shs = 0.5 * dot(&step_dir, &damped_fvp(&step_dir)?);
    if !(shs.is_finite() && shs > 0.0) {
        return Ok(TrpoStats { entropy: mean(&old.entropy()?)?, ..Default::default() });
    }
    let scale = (shs / cfg.max_kl).sqrt();
    let full_step: Vec<f64> = step_dir.iter().map(|s| s / scale).collect();

    let accepted = line_search(&theta_old, &full_step, surrogate_old, cfg.max_kl, cfg.line_search_steps, |theta| {
        params.set_flat(theta)?;
        let dist = policy.dist(obs)?;
        let surrogate = surrogate(&dist)?.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()?;
        let kl = mean(&old.kl(&dist)?)?;
        Ok((surrogate, kl))
    })?;
    match accepted {
        Some(Accepted { fraction, theta, surrogate, kl }) => {
            params.set_flat(&theta)?;
            let entropy = mean(&policy.dist(obs)?.entropy()?)?;
            Ok(TrpoStats { kl, entropy, surrogate_gain: surrogate - surrogate_old, step_fraction: Some(fraction) })
        }
        None => {
            params.set_flat(&theta_old)?;
            Ok(TrpoStats { entropy: mean(&old.entropy()?)?, ..Default::default() })
        }
    }
}

fn mean(t: &Tensor) -> Result<f64> {
    let v = to_f64(t)?;
    Ok(v.iter().sum::<f64>() / v.len().max(1) as f64)
}
