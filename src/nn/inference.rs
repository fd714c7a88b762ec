//! Plain-Rust forward passes of trained networks, for rollouts and serving, where candle's
//! per-call overhead would dominate a tiny net at small batch.

use candle_core::Result;

use super::policy::LogStd;
use super::{GaussianPolicy, Mlp, to_f64};

/// A copy of an [`Mlp`]'s weights (f64, row-major `[out × in]`).
#[derive(Debug, Clone, PartialEq)]
pub struct MlpWeights {
    pub layers: Vec<(Vec<f64>, Vec<f64>)>,
    pub sizes: Vec<usize>,
}

impl MlpWeights {
    pub fn from_mlp(mlp: &Mlp) -> Result<Self> {
        let mut sizes = vec![mlp.inputs()];
        let mut layers = Vec::with_capacity(mlp.layers.len());
        for l in &mlp.layers {
            layers.push((to_f64(l.weight.as_tensor())?, to_f64(l.bias.as_tensor())?));
            sizes.push(l.outputs());
        }
        Ok(Self { layers, sizes })
    }

    pub fn inputs(&self) -> usize {
        self.sizes[0]
    }

    pub fn outputs(&self) -> usize {
        *self.sizes.last().unwrap()
    }

    /// Forward pass of `rows` inputs (row-major); returns `rows × outputs` values.
    pub fn forward(&self, input: &[f64]) -> Vec<f64> {
        let rows = input.len() / self.inputs();
        let mut h = input.to_vec();
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let (n_in, n_out) = (self.sizes[i], self.sizes[i + 1]);
            let mut out = vec![0.0; rows * n_out];
            for r in 0..rows {
                let x = &h[r * n_in..(r + 1) * n_in];
                for (o, y) in out[r * n_out..(r + 1) * n_out].iter_mut().enumerate() {
                    let wrow = &w[o * n_in..(o + 1) * n_in];
                    let s: f64 = wrow.iter().zip(x).map(|(a, b)| a * b).sum();
                    *y = if i < last { (s + b[o]).tanh() } else { s + b[o] };
                }
            }
            h = out;
        }
        h
    }
}

/// A snapshot of a [`GaussianPolicy`] for fast acting.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyWeights {
    pub net: MlpWeights,
    /// `Some` for a constant log σ; `None` when the net outputs it.
    pub log_std: Option<Vec<f64>>,
    pub act_dim: usize,
}

impl PolicyWeights {
    pub fn from_policy(policy: &GaussianPolicy) -> Result<Self> {
        let log_std = match &policy.log_std {
            LogStd::StateDependent => None,
            LogStd::Constant(v) => Some(to_f64(v.as_tensor())?),
        };
        Ok(Self { net: MlpWeights::from_mlp(&policy.net)?, log_std, act_dim: policy.act_dim() })
    }

    /// Mean and log σ for each row of normalised observations, each `rows × act_dim`.
    pub fn dist(&self, obs: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let out = self.net.forward(obs);
        let a = self.act_dim;
        match &self.log_std {
            Some(log_std) => {
                let rows = out.len() / a;
                (out, log_std.iter().copied().cycle().take(rows * a).collect())
            }
            None => {
                let (mut mean, mut log_std) = (Vec::with_capacity(out.len() / 2), Vec::with_capacity(out.len() / 2));
                for row in out.chunks(2 * a) {
                    mean.extend_from_slice(&row[..a]);
                    log_std.extend_from_slice(&row[a..]);
                }
                (mean, log_std)
            }
        }
    }
}
