//! K tanh MLPs of one shape, evaluated together on shared inputs. SVGD's discriminator
//! particles use this.
//!
//! The parameters live in one `[K, P]` variable, each row a particle flattened in layer order
//! (weight `[out, in]` row-major, then bias), the layout SVGD works in. The forward pass is one
//! fused candle op ([`StackedForward`]) whose backward computes the particles' gradients
//! directly: built from candle's own ops, the same pass spent most of its time allocating,
//! zeroing and adding the per-node gradient buffers of its autodiff graph, not in its matmuls.
//! The op is differentiated once (the discriminator needs no second-order terms), so its
//! backward is plain code, checked against finite differences and against the candle-op
//! composition (`StackedMlp::fused = false`).

use std::ops::{Add, Mul, Sub};
use std::sync::Mutex;

use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor, Var};
use rand::Rng;

use super::matmul::{Kernel, gemm_into, gemm_new};
use super::mlp::Activation;
use super::tanh::tanh_f32;
use super::{DEVICE, Linear, to_f64};

/// A named tensor: name, shape and values.
pub type NamedTensor = (String, Vec<usize>, Vec<f64>);

pub struct StackedMlp {
    /// `[K, P]`: particle k's parameters in row k.
    pub params: Var,
    pub k: usize,
    sizes: Vec<usize>,
    /// Run the forward pass as the fused op (the default) or as candle's own ops (the
    /// reference, for tests and `zoo bench svgd`).
    pub fused: bool,
    /// The non-linearity between layers (the particles' tanh; the SAC nets' ReLU).
    pub activation: Activation,
}

/// What a fused pass differentiates: its parameters (unless they are held fixed), and its
/// inputs (where a gradient must flow through the net to them, as an actor's through its
/// critics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fused {
    pub activation: Activation,
    pub param_grad: bool,
    pub input_grad: bool,
}

impl StackedMlp {
    /// K independently initialised MLPs `inputs → hidden… → outputs` (see [`Linear::new`]).
    pub fn new(
        k: usize,
        inputs: usize,
        hidden: &[usize],
        outputs: usize,
        output_scale: f64,
        dtype: DType,
        rng: &mut impl Rng,
    ) -> Result<Self> {
        let shapes = super::mlp::layer_shapes(inputs, hidden, outputs, output_scale);
        let mut sizes = vec![inputs];
        sizes.extend(shapes.iter().map(|s| s.1));
        // Drawn layer by layer, particle by particle, as K separate MLPs would be.
        let mut rows = vec![Vec::new(); k];
        for (n_in, n_out, scale) in shapes {
            for row in rows.iter_mut() {
                let layer = Linear::new(n_in, n_out, scale, DType::F64, rng)?;
                row.push((to_f64(layer.weight.as_tensor())?, to_f64(layer.bias.as_tensor())?));
            }
        }
        let flat: Vec<f64> =
            rows.into_iter().flat_map(|layers| layers.into_iter().flat_map(|(w, b)| [w, b]).flatten()).collect();
        let p = flat.len() / k;
        let params = Var::from_tensor(&Tensor::from_vec(flat, (k, p), &DEVICE)?.to_dtype(dtype)?)?;
        Ok(Self { params, k, sizes, fused: true, activation: Activation::Tanh })
    }

    /// K ReLU MLPs `inputs → hidden… → outputs` with PyTorch's default initialisation (each
    /// layer's weights and biases uniform in ±1/√inputs, layer by layer, net by net), in f32:
    /// the SAC nets.
    pub fn relu_uniform(k: usize, inputs: usize, hidden: &[usize], outputs: usize, rng: &mut impl Rng) -> Result<Self> {
        let mut sizes = vec![inputs];
        sizes.extend_from_slice(hidden);
        sizes.push(outputs);
        let mut rows = vec![Vec::new(); k];
        for w in sizes.windows(2) {
            for row in rows.iter_mut() {
                let layer = Linear::uniform(w[0], w[1], DType::F64, rng)?;
                row.push((to_f64(layer.weight.as_tensor())?, to_f64(layer.bias.as_tensor())?));
            }
        }
        let flat: Vec<f64> =
            rows.into_iter().flat_map(|layers| layers.into_iter().flat_map(|(w, b)| [w, b]).flatten()).collect();
        let p = flat.len() / k;
        let params = Var::from_tensor(&Tensor::from_vec(flat, (k, p), &DEVICE)?.to_dtype(DType::F32)?)?;
        Ok(Self { params, k, sizes, fused: true, activation: Activation::Relu })
    }

    /// Every net on the same rows, `[K, B, out]`, differentiated as `how` says, with the
    /// parameters `params` (this net's, or, held fixed, a copy's).
    pub fn forward_as(&self, x: &Tensor, params: &Tensor, param_grad: bool, input_grad: bool) -> Result<Tensor> {
        let how = Fused { activation: self.activation, param_grad, input_grad };
        fused_forward_as(x, params, &self.sizes, how)
    }

    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    pub fn dtype(&self) -> DType {
        self.params.dtype()
    }

    /// Scalars per particle.
    pub fn particle_len(&self) -> usize {
        *layer_offsets(&self.sizes).last().unwrap()
    }

    /// Every particle applied to the same rows `x` `[B, in]`; returns `[K, B, out]`.
    pub fn forward_shared(&self, x: &Tensor) -> Result<Tensor> {
        if !self.fused {
            return self.forward_shared_unfused(x);
        }
        fused_forward(x, self.params.as_tensor(), &self.sizes)
    }

    /// The same function built from candle's own ops, as zoo computed it before the fused op:
    /// the reference the fused op is checked and benchmarked against.
    fn forward_shared_unfused(&self, x: &Tensor) -> Result<Tensor> {
        let (b, _) = x.dims2()?;
        self.forward_each(&x.unsqueeze(0)?.broadcast_as((self.k, b, self.sizes[0]))?.contiguous()?)
    }

    /// Each particle on rows of its own, `x` `[K, B, in]` → `[K, B, out]`, from candle's own ops
    /// (tanh only), so that it can be differentiated twice: a gradient penalty needs the
    /// gradient of each particle's input gradient.
    pub fn forward_each(&self, x: &Tensor) -> Result<Tensor> {
        assert_eq!(self.activation, Activation::Tanh, "the candle-op path is the particles' (tanh)");
        let mut h = x.clone();
        let mut offset = 0;
        let layers = self.sizes.len() - 1;
        for (i, w) in self.sizes.windows(2).enumerate() {
            let (n_in, n_out) = (w[0], w[1]);
            let weight = self.params.narrow(1, offset, n_in * n_out)?.reshape((self.k, n_out, n_in))?;
            let bias = self.params.narrow(1, offset + n_in * n_out, n_out)?.reshape((self.k, 1, n_out))?;
            offset += n_in * n_out + n_out;
            h = super::mlp::add_bias(&h.matmul(&weight.transpose(1, 2)?)?, &bias)?;
            if i + 1 < layers {
                h = super::tanh::tanh(&h)?;
            }
        }
        Ok(h)
    }

    /// Parameters per particle, as K flat vectors.
    pub fn particles(&self) -> Result<Vec<Vec<f64>>> {
        let p = self.particle_len();
        Ok(to_f64(self.params.as_tensor())?.chunks(p).map(<[f64]>::to_vec).collect())
    }

    /// The gradient of every particle's parameters, laid out as [`Self::particles`].
    pub fn particle_grads(&self, grads: &GradStore) -> Result<Vec<Vec<f64>>> {
        let p = self.particle_len();
        let data = match grads.get(self.params.as_tensor()) {
            Some(g) => to_f64(g)?,
            None => vec![0.0; self.k * p],
        };
        Ok(data.chunks(p).map(<[f64]>::to_vec).collect())
    }

    /// Sets every particle's parameters from K flat vectors.
    pub fn set_particles(&self, particles: &[Vec<f64>]) -> Result<()> {
        assert_eq!(particles.len(), self.k);
        let p = self.particle_len();
        assert!(particles.iter().all(|row| row.len() == p));
        let flat: Vec<f64> = particles.concat();
        self.params.set(&Tensor::from_vec(flat, (self.k, p), &DEVICE)?.to_dtype(self.dtype())?)
    }

    /// Per-particle tensors named `<k>.l<i>.weight` / `<k>.l<i>.bias`, shapes `[out, in]` / `[out]`,
    /// layer by layer.
    pub fn named_particle_tensors(&self) -> Result<Vec<NamedTensor>> {
        let particles = self.particles()?;
        let mut out = Vec::new();
        let mut offset = 0;
        for (i, w) in self.sizes.windows(2).enumerate() {
            let (n_in, n_out) = (w[0], w[1]);
            for (k, row) in particles.iter().enumerate() {
                out.push((format!("{k}.l{i}.weight"), vec![n_out, n_in], row[offset..offset + n_in * n_out].to_vec()));
                out.push((format!("{k}.l{i}.bias"), vec![n_out], row[offset + n_in * n_out..][..n_out].to_vec()));
            }
            offset += n_in * n_out + n_out;
        }
        Ok(out)
    }
}

/// K tanh MLPs of layer sizes `sizes` applied to the same rows: `x` `[B, in]` and `params`
/// `[K, P]` (each row one MLP, flattened weight `[out, in]` then bias, layer by layer) give
/// `[K, B, out]`, differentiable in `params`. The value net's fitting uses it with K = 1.
pub fn fused_forward(x: &Tensor, params: &Tensor, sizes: &[usize]) -> Result<Tensor> {
    fused_forward_as(x, params, sizes, Fused { activation: Activation::Tanh, param_grad: true, input_grad: false })
}

/// [`fused_forward`] with the activation and the gradients it computes chosen.
pub fn fused_forward_as(x: &Tensor, params: &Tensor, sizes: &[usize], how: Fused) -> Result<Tensor> {
    let k = params.dims2()?.0;
    let op = StackedForward { how, ..StackedForward::new(sizes.to_vec(), k) };
    x.contiguous()?.apply_op2(&params.contiguous()?, op)
}

/// The floating-point types the fused op runs in: tanh is the fast f32 one in f32 (as in
/// [`super::tanh`]) and libm's in f64.
pub trait Float:
    Copy + Send + Sync + 'static + PartialOrd + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    fn tanh(self) -> Self;
    fn sqrt(self) -> Self;
    fn relu(self) -> Self {
        if self > Self::ZERO { self } else { Self::ZERO }
    }
    /// Rounded as candle's `to_dtype` rounds.
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
}

impl Float for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn tanh(self) -> Self {
        tanh_f32(self)
    }
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Float for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn tanh(self) -> Self {
        f64::tanh(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
}

/// One tanh MLP of layer sizes `sizes` (flat `params`, laid out as a particle) on rows `x`,
/// outside candle: its outputs, and a function from their gradient to the parameters'. The
/// arithmetic is the fused op's, so a step built on it is bit-identical to one through candle.
pub fn mlp_forward<T: Float>(sizes: &[usize], x: &[T], params: &[T]) -> (Vec<T>, impl FnOnce(&[T]) -> Vec<T>) {
    let op = StackedForward::new(sizes.to_vec(), 1);
    let (out, hidden) = op.forward(x, params);
    (out, move |grad_out: &[T]| op.backward(x, params, &hidden, grad_out).0)
}

/// Where each layer's weight starts inside a particle, and (last) the particle's length.
pub(super) fn layer_offsets(sizes: &[usize]) -> Vec<usize> {
    let mut offsets = vec![0];
    for w in sizes.windows(2) {
        offsets.push(offsets.last().unwrap() + w[0] * w[1] + w[1]);
    }
    offsets
}

/// The hidden layers' outputs (after the activation) of K tanh MLPs on shared rows, per
/// particle, by the fused op's own forward pass.
pub(super) fn hidden_activations<T: Float>(sizes: &[usize], k: usize, x: &[T], params: &[T]) -> Vec<Vec<Vec<T>>> {
    StackedForward::new(sizes.to_vec(), k).forward(x, params).1
}

/// Each layer's activations of every particle, kept from the forward pass for the backward.
enum Activations {
    F32(Vec<Vec<Vec<f32>>>),
    F64(Vec<Vec<Vec<f64>>>),
}

/// `(x [B, in], params [K, P]) → [K, B, out]`: every particle's MLP on the shared rows.
struct StackedForward {
    sizes: Vec<usize>,
    k: usize,
    how: Fused,
    /// Per particle, the outputs of the hidden layers (after the activation).
    saved: Mutex<Option<Activations>>,
}

impl StackedForward {
    fn new(sizes: Vec<usize>, k: usize) -> Self {
        let how = Fused { activation: Activation::Tanh, param_grad: true, input_grad: false };
        Self { sizes, k, how, saved: Mutex::new(None) }
    }

    /// The forward pass; returns the outputs `[K·B·out]` and each particle's hidden activations.
    fn forward<T: Float>(&self, x: &[T], params: &[T]) -> (Vec<T>, Vec<Vec<Vec<T>>>) {
        let b = x.len() / self.sizes[0];
        let p = params.len() / self.k;
        let layers = self.sizes.len() - 1;
        let n_out = self.sizes[layers];
        let mut out = Vec::with_capacity(self.k * b * n_out);
        let mut saved = Vec::with_capacity(self.k);
        for k in 0..self.k {
            let theta = &params[k * p..(k + 1) * p];
            let mut hidden: Vec<Vec<T>> = Vec::with_capacity(layers - 1);
            let mut offset = 0;
            for (i, w) in self.sizes.windows(2).enumerate() {
                let (n_in, n_o) = (w[0], w[1]);
                let (weight, bias) = (&theta[offset..offset + n_in * n_o], &theta[offset + n_in * n_o..][..n_o]);
                offset += n_in * n_o + n_o;
                let input: &[T] = if i == 0 { x } else { &hidden[i - 1] };
                // z = input · weightᵀ, then + bias (the order candle's ops add them in).
                let mut z = gemm_new(Kernel::Auto, (b, n_o, n_in), input, (n_in, 1), weight, (1, n_in));
                if i + 1 < layers {
                    match self.how.activation {
                        Activation::Tanh => super::simd::widest(|| {
                            for row in z.chunks_mut(n_o) {
                                row.iter_mut().zip(bias).for_each(|(v, &c)| *v = (*v + c).tanh());
                            }
                        }),
                        Activation::Relu => super::simd::widest(|| {
                            for row in z.chunks_mut(n_o) {
                                row.iter_mut().zip(bias).for_each(|(v, &c)| *v = (*v + c).relu());
                            }
                        }),
                    }
                    hidden.push(z);
                } else {
                    super::simd::widest(|| {
                        out.extend(z.chunks(n_o).flat_map(|row| row.iter().zip(bias).map(|(&v, &c)| v + c)))
                    });
                }
            }
            saved.push(hidden);
        }
        (out, saved)
    }

    /// The gradient of Σ grad_out ⊙ output with respect to every particle's parameters, `[K·P]`
    /// (zeros where `param_grad` is off), and with respect to the shared inputs `[B, in]`
    /// (summed over the particles) where `input_grad` is on.
    fn backward<T: Float>(
        &self,
        x: &[T],
        params: &[T],
        hidden: &[Vec<Vec<T>>],
        grad_out: &[T],
    ) -> (Vec<T>, Option<Vec<T>>) {
        let b = x.len() / self.sizes[0];
        let p = params.len() / self.k;
        let layers = self.sizes.len() - 1;
        let mut grads = vec![T::ZERO; if self.how.param_grad { self.k * p } else { 0 }];
        let mut grad_x: Option<Vec<T>> = self.how.input_grad.then(|| vec![T::ZERO; x.len()]);
        let offsets = layer_offsets(&self.sizes);
        let mut scratch = Vec::new();
        for k in 0..self.k {
            let theta = &params[k * p..(k + 1) * p];
            let g: &mut [T] = if self.how.param_grad {
                &mut grads[k * p..(k + 1) * p]
            } else {
                scratch.resize(p, T::ZERO);
                &mut scratch
            };
            let n_last = self.sizes[layers];
            // δ of the current layer's pre-activation, [B, out].
            let mut delta: Vec<T> = grad_out[k * b * n_last..(k + 1) * b * n_last].to_vec();
            for i in (0..layers).rev() {
                let (n_in, n_o) = (self.sizes[i], self.sizes[i + 1]);
                let input: &[T] = if i == 0 { x } else { &hidden[k][i - 1] };
                if self.how.param_grad {
                    let (gw, rest) = g[offsets[i]..offsets[i + 1]].split_at_mut(n_in * n_o);
                    // ∂W = δᵀ · input ([out, in]); ∂b = Σ_rows δ.
                    gemm_into((n_o, n_in, b), gw, &delta, (1, n_o), input, (n_in, 1));
                    super::simd::widest(|| {
                        for row in delta.chunks(n_o) {
                            rest.iter_mut().zip(row).for_each(|(s, &d)| *s = *s + d);
                        }
                    });
                }
                let weight = &theta[offsets[i]..offsets[i] + n_in * n_o];
                if i == 0 {
                    // ∂x = δ · W, summed over the particles that share x.
                    if let Some(gx) = &mut grad_x {
                        let dx = gemm_new(Kernel::Auto, (b, n_in, n_o), &delta, (n_o, 1), weight, (n_in, 1));
                        gx.iter_mut().zip(&dx).for_each(|(s, &d)| *s = *s + d);
                    }
                    break;
                }
                // δ_prev = (δ · W) ⊙ f'(h), with h the previous layer's output: 1 − h² for tanh,
                // 1 where h > 0 for ReLU.
                let mut prev = gemm_new(Kernel::Auto, (b, n_in, n_o), &delta, (n_o, 1), weight, (n_in, 1));
                match self.how.activation {
                    Activation::Tanh => super::simd::widest(|| {
                        prev.iter_mut().zip(input).for_each(|(d, &h)| *d = *d * (T::ONE - h * h))
                    }),
                    Activation::Relu => super::simd::widest(|| {
                        prev.iter_mut().zip(input).for_each(|(d, &h)| *d = if h > T::ZERO { *d } else { T::ZERO })
                    }),
                }
                delta = prev;
            }
        }
        (grads, grad_x)
    }
}

/// The values a contiguous layout covers.
pub(super) fn contiguous<'a, T>(data: &'a [T], layout: &Layout, what: &str) -> Result<&'a [T]> {
    let (start, end) =
        layout.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg(format!("{what} must be contiguous")))?;
    Ok(&data[start..end])
}

impl CustomOp2 for StackedForward {
    fn name(&self) -> &'static str {
        "zoo-stacked-mlp"
    }

    fn cpu_fwd(&self, x: &CpuStorage, xl: &Layout, p: &CpuStorage, pl: &Layout) -> Result<(CpuStorage, Shape)> {
        let b = xl.shape().dims()[0];
        let shape = Shape::from((self.k, b, *self.sizes.last().expect("an MLP has layers")));
        let (out, saved) = match (x, p) {
            (CpuStorage::F32(x), CpuStorage::F32(p)) => {
                let (out, h) =
                    self.forward(contiguous(x, xl, "stacked MLP: x")?, contiguous(p, pl, "stacked MLP: params")?);
                (CpuStorage::F32(out), Activations::F32(h))
            }
            (CpuStorage::F64(x), CpuStorage::F64(p)) => {
                let (out, h) =
                    self.forward(contiguous(x, xl, "stacked MLP: x")?, contiguous(p, pl, "stacked MLP: params")?);
                (CpuStorage::F64(out), Activations::F64(h))
            }
            _ => candle_core::bail!("stacked MLP: f32 or f64 inputs and parameters of one dtype"),
        };
        *self.saved.lock().expect("activations lock") = Some(saved);
        Ok((out, shape))
    }

    fn bwd(
        &self,
        x: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let saved = self.saved.lock().expect("activations lock");
        let saved =
            saved.as_ref().ok_or_else(|| candle_core::Error::Msg("stacked MLP: backward before forward".into()))?;
        let (grad, grad_x) = match saved {
            Activations::F32(h) => {
                let (g, gx) = self.backward(
                    &x.flatten_all()?.to_vec1::<f32>()?,
                    &params.flatten_all()?.to_vec1::<f32>()?,
                    h,
                    &grad_res.flatten_all()?.to_vec1::<f32>()?,
                );
                (
                    Tensor::from_vec(g, (if self.how.param_grad { params.elem_count() } else { 0 },), params.device())?,
                    gx.map(|gx| Tensor::from_vec(gx, x.shape(), x.device())).transpose()?,
                )
            }
            Activations::F64(h) => {
                let (g, gx) = self.backward(
                    &x.flatten_all()?.to_vec1::<f64>()?,
                    &params.flatten_all()?.to_vec1::<f64>()?,
                    h,
                    &grad_res.flatten_all()?.to_vec1::<f64>()?,
                );
                (
                    Tensor::from_vec(g, (if self.how.param_grad { params.elem_count() } else { 0 },), params.device())?,
                    gx.map(|gx| Tensor::from_vec(gx, x.shape(), x.device())).transpose()?,
                )
            }
        };
        // Inputs that are data get no gradient; parameters held fixed get none either.
        let grad = if self.how.param_grad { Some(grad.reshape(params.shape())?) } else { None };
        Ok((grad_x, grad))
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    /// The fused ReLU pass of two nets on shared rows: its gradients with respect to the
    /// parameters and to the inputs against central differences of Σ w ⊙ output, in f64.
    #[test]
    fn relu_nets_gradients_match_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let net = StackedMlp::relu_uniform(2, 3, &[5, 4], 2, &mut rng).unwrap();
        let params = net.params.as_tensor().to_dtype(DType::F64).unwrap();
        let (b, p) = (4, net.particle_len());
        let x: Vec<f64> = (0..b * 3).map(|i| ((i * 7 % 11) as f64 - 5.0) / 3.0).collect();
        let w: Vec<f64> = (0..2 * b * 2).map(|i| ((i * 5 % 9) as f64 - 4.0) / 2.0).collect();
        let how = Fused { activation: Activation::Relu, param_grad: true, input_grad: true };
        let objective = |x: &[f64], theta: &[f64]| -> f64 {
            let op = StackedForward { how, ..StackedForward::new(net.sizes.clone(), 2) };
            let (out, _) = op.forward(x, theta);
            out.iter().zip(&w).map(|(o, w)| o * w).sum()
        };
        let theta = to_f64(&params).unwrap();
        let op = StackedForward { how, ..StackedForward::new(net.sizes.clone(), 2) };
        let (_, hidden) = op.forward(&x, &theta);
        let (g_theta, g_x) = op.backward(&x, &theta, &hidden, &w);
        let g_x = g_x.expect("the input gradient was asked for");
        let h = 1e-6;
        for i in 0..2 * p {
            let (mut up, mut down) = (theta.clone(), theta.clone());
            up[i] += h;
            down[i] -= h;
            let fd = (objective(&x, &up) - objective(&x, &down)) / (2.0 * h);
            assert!((fd - g_theta[i]).abs() < 1e-6, "parameter {i}: {} vs {fd}", g_theta[i]);
        }
        for i in 0..x.len() {
            let (mut up, mut down) = (x.clone(), x.clone());
            up[i] += h;
            down[i] -= h;
            let fd = (objective(&up, &theta) - objective(&down, &theta)) / (2.0 * h);
            assert!((fd - g_x[i]).abs() < 1e-6, "input {i}: {} vs {fd}", g_x[i]);
        }
        assert_eq!(p, (3 * 5 + 5) + (5 * 4 + 4) + (4 * 2 + 2));
    }
}
