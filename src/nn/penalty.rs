//! The gradient penalty of K tanh MLPs with one output on shared rows, E[(‖∇ₓ l(x)‖ − 1)²] for
//! each net, as one candle op whose backward is written out.
//!
//! The penalty's parameter gradient is second order: the derivative of an input gradient. From
//! candle's own ops (`StackedMlp::forward_each`, differentiated twice) it cost 3.3× the rest of
//! an SVGD step, nearly all of it in the autodiff graph's bookkeeping, as the first-order pass
//! did before [`super::stacked`] fused it. Here both orders are plain GEMMs, checked against
//! the candle-op composition and against finite differences (the tests below).
//!
//! Notation, for layer i of L (weights W_i `[s_{i+1}, s_i]`, outputs a_i = tanh(z_i) for the
//! hidden layers, the logit l = z_{L−1}): δ_i = ∂l/∂z_i, with δ_{L−1} = 1, and g_i = δ_i W_i the
//! gradient at layer i's input, δ_{i−1} = g_i ⊙ (1 − a_{i−1}²), so g_0 = ∇ₓ l.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp2, D, Layout, Result, Shape, Tensor, Var};

use super::StackedMlp;
use super::matmul::{Kernel, gemm_new};
use super::stacked::{Float, contiguous, hidden_activations, layer_offsets};

impl StackedMlp {
    /// Each net's E_rows[(‖∇ₓ l(x)‖ − 1)²], `[K]`, on the rows `x` `[B, in]` (one output per
    /// net), differentiable in the parameters: by the written-out op, or, where the nets are not
    /// fused, by candle's own ops differentiated twice (the reference).
    pub fn input_gradient_penalty(&self, x: &Tensor) -> Result<Tensor> {
        if self.fused {
            return fused_penalty(x, self.params.as_tensor(), self.sizes());
        }
        let (b, d) = x.dims2()?;
        let xs = Var::from_tensor(&x.unsqueeze(0)?.broadcast_as((self.k, b, d))?.contiguous()?)?;
        let grads = self.forward_each(xs.as_tensor())?.sum_all()?.backward()?;
        let g = grads.get(xs.as_tensor()).ok_or_else(|| candle_core::Error::Msg("no input gradient".into()))?;
        let norm = (g.sqr()?.sum(D::Minus1)? + 1e-12)?.sqrt()?;
        (norm - 1.0)?.sqr()?.mean(D::Minus1)
    }
}

/// The written-out op for K tanh MLPs of layer sizes `sizes` (one output) with parameters
/// `params` `[K, P]` (laid out as [`StackedMlp`]'s) on the rows `x`.
fn fused_penalty(x: &Tensor, params: &Tensor, sizes: &[usize]) -> Result<Tensor> {
    if sizes.last() != Some(&1) {
        candle_core::bail!("gradient penalty: the nets must have one output, got sizes {sizes:?}");
    }
    let k = params.dims2()?.0;
    let op = InputGradientPenalty { sizes: sizes.to_vec(), k, saved: Mutex::new(None) };
    x.contiguous()?.apply_op2(&params.contiguous()?, op)
}

/// One net's forward pass and input gradient, kept for the backward.
struct Chain<T> {
    /// a_0 … a_{L−2}, `[B, s_{i+1}]`.
    acts: Vec<Vec<T>>,
    /// δ_0 … δ_{L−1}, `[B, s_{i+1}]`.
    deltas: Vec<Vec<T>>,
    /// g_0 … g_{L−1}, `[B, s_i]`.
    grads: Vec<Vec<T>>,
    /// ‖g_0‖ per row.
    norms: Vec<T>,
}

enum Saved {
    F32(Vec<Chain<f32>>),
    F64(Vec<Chain<f64>>),
}

struct InputGradientPenalty {
    sizes: Vec<usize>,
    k: usize,
    saved: Mutex<Option<Saved>>,
}

impl InputGradientPenalty {
    /// Every net's penalty and the chains its backward needs.
    fn forward<T: Float>(&self, x: &[T], params: &[T]) -> (Vec<T>, Vec<Chain<T>>) {
        let sizes = &self.sizes;
        let (b, layers, p) = (x.len() / sizes[0], sizes.len() - 1, params.len() / self.k);
        let offsets = layer_offsets(sizes);
        let mut penalties = Vec::with_capacity(self.k);
        let mut chains = Vec::with_capacity(self.k);
        // The hidden layers' outputs (the logit itself never enters the penalty).
        let hidden = hidden_activations(sizes, self.k, x, params);
        for (theta, acts) in params.chunks(p).zip(hidden) {
            let weight = |i: usize| &theta[offsets[i]..offsets[i] + sizes[i] * sizes[i + 1]];
            // Down the net from δ_{L−1} = 1: g_i = δ_i W_i, δ_{i−1} = g_i ⊙ (1 − a_{i−1}²).
            let mut deltas = vec![Vec::new(); layers];
            let mut grads = vec![Vec::new(); layers];
            deltas[layers - 1] = vec![T::ONE; b];
            for i in (0..layers).rev() {
                let (n_in, n_out) = (sizes[i], sizes[i + 1]);
                let g = gemm_new(Kernel::Auto, (b, n_in, n_out), &deltas[i], (n_out, 1), weight(i), (n_in, 1));
                if i > 0 {
                    deltas[i - 1] = g.iter().zip(&acts[i - 1]).map(|(&g, &a)| g * (T::ONE - a * a)).collect();
                }
                grads[i] = g;
            }
            // The candle-op reference adds 1e-12 under the root too: ‖0‖ has no gradient.
            let eps = T::from_f64(1e-12);
            let norms: Vec<T> =
                grads[0].chunks(sizes[0]).map(|g| (g.iter().fold(T::ZERO, |s, &v| s + v * v) + eps).sqrt()).collect();
            let sum: f64 = norms.iter().map(|&n| (n.to_f64() - 1.0).powi(2)).sum();
            penalties.push(T::from_f64(sum / b as f64));
            chains.push(Chain { acts, deltas, grads, norms });
        }
        (penalties, chains)
    }

    /// Σ_k grad_out[k] · ∂penalty_k/∂θ_k, `[K·P]`: back up the input-gradient chain to every
    /// W_i and a_i it read, then down the forward pass from those a_i.
    fn backward<T: Float>(&self, x: &[T], params: &[T], chains: &[Chain<T>], grad_out: &[T]) -> Vec<T> {
        let sizes = &self.sizes;
        let (b, layers, p) = (x.len() / sizes[0], sizes.len() - 1, params.len() / self.k);
        let offsets = layer_offsets(sizes);
        let mut out = vec![T::ZERO; params.len()];
        for (k, (theta, chain)) in params.chunks(p).zip(chains).enumerate() {
            let g_theta = &mut out[k * p..(k + 1) * p];
            let weight = |i: usize| &theta[offsets[i]..offsets[i] + sizes[i] * sizes[i + 1]];
            let add_weight_grad = |g_theta: &mut [T], i: usize, dw: &[T]| {
                g_theta[offsets[i]..offsets[i] + dw.len()].iter_mut().zip(dw).for_each(|(s, &d)| *s = *s + d);
            };
            // ∂P/∂g_0 per row: (2/B)(‖g‖ − 1) g/‖g‖, scaled by the penalty's incoming gradient.
            let scale = grad_out[k].to_f64() * 2.0 / b as f64;
            let mut g_bar: Vec<T> = chain.grads[0]
                .chunks(sizes[0])
                .zip(&chain.norms)
                .flat_map(|(g, &n)| {
                    let c = T::from_f64(scale * (n.to_f64() - 1.0) / n.to_f64());
                    g.iter().map(move |&v| c * v)
                })
                .collect();
            // Up the input-gradient chain: g_i = δ_i W_i gives W̄_i += δ_iᵀ ḡ_i and δ̄_i = ḡ_i W_iᵀ;
            // δ_i = g_{i+1} ⊙ (1 − a_i²) gives ḡ_{i+1} = δ̄_i ⊙ (1 − a_i²) and
            // ā_i = −2 δ̄_i ⊙ g_{i+1} ⊙ a_i.
            let mut a_bar: Vec<Vec<T>> = Vec::with_capacity(layers - 1);
            for i in 0..layers {
                let (n_in, n_out) = (sizes[i], sizes[i + 1]);
                let dw = gemm_new(Kernel::Auto, (n_out, n_in, b), &chain.deltas[i], (1, n_out), &g_bar, (n_in, 1));
                add_weight_grad(g_theta, i, &dw);
                if i + 1 == layers {
                    break;
                }
                let d_bar = gemm_new(Kernel::Auto, (b, n_out, n_in), &g_bar, (n_in, 1), weight(i), (1, n_in));
                let (a, g_next) = (&chain.acts[i], &chain.grads[i + 1]);
                g_bar = d_bar.iter().zip(a).map(|(&d, &a)| d * (T::ONE - a * a)).collect();
                a_bar.push(
                    d_bar.iter().zip(g_next).zip(a).map(|((&d, &g), &a)| T::from_f64(-2.0) * d * g * a).collect(),
                );
            }
            // Down the forward pass from the ā_i (the logit layer's own output is not used).
            for j in (0..layers - 1).rev() {
                let (n_in, n_out) = (sizes[j], sizes[j + 1]);
                let a = &chain.acts[j];
                let z_bar: Vec<T> = a_bar[j].iter().zip(a).map(|(&d, &a)| d * (T::ONE - a * a)).collect();
                let input: &[T] = if j == 0 { x } else { &chain.acts[j - 1] };
                let dw = gemm_new(Kernel::Auto, (n_out, n_in, b), &z_bar, (1, n_out), input, (n_in, 1));
                add_weight_grad(g_theta, j, &dw);
                let db = &mut g_theta[offsets[j] + n_in * n_out..offsets[j + 1]];
                for row in z_bar.chunks(n_out) {
                    db.iter_mut().zip(row).for_each(|(s, &d)| *s = *s + d);
                }
                if j > 0 {
                    let below = gemm_new(Kernel::Auto, (b, n_in, n_out), &z_bar, (n_out, 1), weight(j), (n_in, 1));
                    a_bar[j - 1].iter_mut().zip(&below).for_each(|(s, &d)| *s = *s + d);
                }
            }
        }
        out
    }

    /// [`Self::backward`] on tensors: the parameters' gradient, shaped as they are.
    fn grad_tensor<T: Float + candle_core::WithDType>(
        &self,
        x: &Tensor,
        params: &Tensor,
        chains: &[Chain<T>],
        grad_res: &Tensor,
    ) -> Result<Tensor> {
        let (x, theta) = (x.flatten_all()?.to_vec1::<T>()?, params.flatten_all()?.to_vec1::<T>()?);
        let grad = self.backward(&x, &theta, chains, &grad_res.to_vec1::<T>()?);
        Tensor::from_vec(grad, params.shape(), params.device())
    }
}

impl CustomOp2 for InputGradientPenalty {
    fn name(&self) -> &'static str {
        "zoo-input-gradient-penalty"
    }

    fn cpu_fwd(&self, x: &CpuStorage, xl: &Layout, p: &CpuStorage, pl: &Layout) -> Result<(CpuStorage, Shape)> {
        let (out, saved) = match (x, p) {
            (CpuStorage::F32(x), CpuStorage::F32(p)) => {
                let (out, chains) = self
                    .forward(contiguous(x, xl, "gradient penalty: x")?, contiguous(p, pl, "gradient penalty: params")?);
                (CpuStorage::F32(out), Saved::F32(chains))
            }
            (CpuStorage::F64(x), CpuStorage::F64(p)) => {
                let (out, chains) = self
                    .forward(contiguous(x, xl, "gradient penalty: x")?, contiguous(p, pl, "gradient penalty: params")?);
                (CpuStorage::F64(out), Saved::F64(chains))
            }
            _ => candle_core::bail!("gradient penalty: f32 or f64 inputs and parameters of one dtype"),
        };
        *self.saved.lock().expect("chains lock") = Some(saved);
        Ok((out, Shape::from(self.k)))
    }

    fn bwd(
        &self,
        x: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let saved = self.saved.lock().expect("chains lock");
        let saved = saved
            .as_ref()
            .ok_or_else(|| candle_core::Error::Msg("gradient penalty: backward before forward".into()))?;
        let grad = match saved {
            Saved::F32(chains) => self.grad_tensor(x, params, chains, grad_res)?,
            Saved::F64(chains) => self.grad_tensor(x, params, chains, grad_res)?,
        };
        // The rows are data: they get no gradient.
        Ok((None, Some(grad)))
    }
}

#[cfg(test)]
mod tests {
    use candle_core::DType;
    use rand::SeedableRng;

    use super::*;
    use crate::nn::{StackedMlp, to_f64};

    /// Three tanh nets 4 → 6 → 5 → 1 on 7 rows, in f64, with per-net weights w on the penalties.
    fn fixture() -> (StackedMlp, Tensor, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let nets = StackedMlp::new(3, 4, &[6, 5], 1, 2f64.sqrt(), DType::F64, &mut rng).unwrap();
        let x: Vec<f64> = (0..7 * 4).map(|i| ((i * 11 % 13) as f64 - 6.0) / 4.0).collect();
        let x = Tensor::from_vec(x, (7, 4), &crate::nn::DEVICE).unwrap();
        (nets, x, vec![0.7, -1.3, 2.1])
    }

    #[test]
    fn penalty_and_its_gradient_match_the_candle_op_composition() {
        let (mut nets, x, w) = fixture();
        let weights = Tensor::from_vec(w, 3, &crate::nn::DEVICE).unwrap();
        let ours = nets.input_gradient_penalty(&x).unwrap();
        nets.fused = false;
        let theirs = nets.input_gradient_penalty(&x).unwrap();
        let (ours_v, theirs_v) = (to_f64(&ours).unwrap(), to_f64(&theirs).unwrap());
        for (a, b) in ours_v.iter().zip(&theirs_v) {
            assert!((a - b).abs() < 1e-12 * b.abs().max(1.0), "penalty {a} vs the reference's {b}");
        }
        assert!(theirs_v.iter().all(|&v| v > 1e-3), "a penalty this small tests nothing: {theirs_v:?}");
        let grad = |t: &Tensor| {
            let g = (t * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            to_f64(g.get(nets.params.as_tensor()).unwrap()).unwrap()
        };
        let (g_ours, g_theirs) = (grad(&ours), grad(&theirs));
        let scale = g_theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (i, (a, b)) in g_ours.iter().zip(&g_theirs).enumerate() {
            assert!((a - b).abs() < 1e-10 * scale, "parameter {i}: {a} vs the reference's {b}");
        }
        // The logit layer's bias moves no input gradient; every other parameter is reached.
        let p = nets.particle_len();
        let nonzero = g_theirs.chunks(p).map(|g| g.iter().filter(|v| v.abs() > 0.0).count());
        assert!(nonzero.into_iter().all(|n| n == p - 1));
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let (nets, x, w) = fixture();
        let weights = Tensor::from_vec(w.clone(), 3, &crate::nn::DEVICE).unwrap();
        let theta = to_f64(nets.params.as_tensor()).unwrap();
        let p = nets.particle_len();
        let penalty_at = |theta: &[f64]| -> f64 {
            let params = Tensor::from_vec(theta.to_vec(), (3, p), &crate::nn::DEVICE).unwrap();
            let v = to_f64(&fused_penalty(&x, &params, nets.sizes()).unwrap()).unwrap();
            v.iter().zip(&w).map(|(v, w)| v * w).sum()
        };
        let ours = nets.input_gradient_penalty(&x).unwrap();
        let g = (ours * &weights).unwrap().sum_all().unwrap().backward().unwrap();
        let g = to_f64(g.get(nets.params.as_tensor()).unwrap()).unwrap();
        let h = 1e-6;
        for i in 0..theta.len() {
            let (mut up, mut down) = (theta.clone(), theta.clone());
            up[i] += h;
            down[i] -= h;
            let fd = (penalty_at(&up) - penalty_at(&down)) / (2.0 * h);
            assert!((fd - g[i]).abs() < 1e-6 * fd.abs().max(1.0), "parameter {i}: {} vs {fd}", g[i]);
        }
    }

    #[test]
    fn nets_with_more_than_one_output_are_refused() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let nets = StackedMlp::new(2, 3, &[4], 2, 1.0, DType::F64, &mut rng).unwrap();
        let x = Tensor::zeros((2, 3), DType::F64, &crate::nn::DEVICE).unwrap();
        let err = nets.input_gradient_penalty(&x).unwrap_err();
        assert!(err.to_string().contains("one output"), "{err}");
    }
}
