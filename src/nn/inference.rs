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
    /// Each layer's weight transposed, `[in × out]`: the forward pass walks the inputs in order
    /// and updates every output at once, so the outputs fill SIMD lanes while each one's sum
    /// keeps the order of a plain dot product.
    columns: Vec<Vec<f64>>,
}

impl MlpWeights {
    /// Layers `(weight [out × in], bias [out])` of an MLP with layer sizes `sizes`.
    pub fn new(layers: Vec<(Vec<f64>, Vec<f64>)>, sizes: Vec<usize>) -> Self {
        let columns = layers
            .iter()
            .zip(sizes.windows(2))
            .map(|((w, _), io)| {
                let (n_in, n_out) = (io[0], io[1]);
                (0..n_in * n_out).map(|j| w[(j % n_out) * n_in + j / n_out]).collect()
            })
            .collect();
        Self { layers, sizes, columns }
    }

    pub fn from_mlp(mlp: &Mlp) -> Result<Self> {
        let mut sizes = vec![mlp.inputs()];
        let mut layers = Vec::with_capacity(mlp.layers.len());
        for l in &mlp.layers {
            layers.push((to_f64(l.weight.as_tensor())?, to_f64(l.bias.as_tensor())?));
            sizes.push(l.outputs());
        }
        Ok(Self::new(layers, sizes))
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
        for (i, ((_, b), wt)) in self.layers.iter().zip(&self.columns).enumerate() {
            let n_out = self.sizes[i + 1];
            // -0.0 is the neutral start of Rust's float `sum`, which this used to be.
            let mut out = vec![-0.0; rows * n_out];
            affine_rows(&h, wt, b, &mut out);
            if i < last {
                out.iter_mut().for_each(|s| *s = s.tanh());
            }
            h = out;
        }
        h
    }
}

super::simd::widest_fn! {
    /// `out += x · W + b` row by row, with `W` given as columns `[in × out]`: each output's sum
    /// runs over the inputs in order, and the outputs of a row fill the vector lanes.
    fn affine_rows(x: &[f64], columns: &[f64], bias: &[f64], out: &mut [f64]) {
        let (n_in, n_out) = (columns.len() / bias.len(), bias.len());
        for (x, y) in x.chunks(n_in).zip(out.chunks_mut(n_out)) {
            for (&xk, column) in x.iter().zip(columns.chunks(n_out)) {
                y.iter_mut().zip(column).for_each(|(s, &w)| *s += w * xk);
            }
            y.iter_mut().zip(bias).for_each(|(s, &c)| *s += c);
        }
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
