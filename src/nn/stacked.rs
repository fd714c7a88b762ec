//! K tanh MLPs of one shape, evaluated as one batched computation: each layer's weights are
//! stacked into `[K, out, in]`, so a forward pass over all K is a handful of batched matmuls.
//! SVGD's discriminator particles use this.

use candle_core::backprop::GradStore;
use candle_core::{DType, Result, Tensor, Var};
use rand::Rng;

use super::{DEVICE, Linear, to_f64};

/// A named tensor: name, shape and values.
pub type NamedTensor = (String, Vec<usize>, Vec<f64>);

pub struct StackedMlp {
    /// Per layer: weight `[K, out, in]` and bias `[K, 1, out]`.
    pub layers: Vec<(Var, Var)>,
    pub k: usize,
    sizes: Vec<usize>,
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
        let mut layers = Vec::new();
        for (n_in, n_out, scale) in shapes {
            let particles =
                (0..k).map(|_| Linear::new(n_in, n_out, scale, DType::F64, rng)).collect::<Result<Vec<_>>>()?;
            let weights = particles.iter().map(|l| l.weight.as_tensor().clone()).collect::<Vec<_>>();
            let biases = particles.iter().map(|l| l.bias.as_tensor().unsqueeze(0)).collect::<Result<Vec<_>>>()?;
            layers.push((
                Var::from_tensor(&Tensor::stack(&weights, 0)?.to_dtype(dtype)?)?,
                Var::from_tensor(&Tensor::stack(&biases, 0)?.to_dtype(dtype)?)?,
            ));
            sizes.push(n_out);
        }
        Ok(Self { layers, k, sizes })
    }

    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    pub fn dtype(&self) -> DType {
        self.layers[0].0.dtype()
    }

    /// Every particle applied to the same rows `x` `[B, in]`; returns `[K, B, out]`.
    pub fn forward_shared(&self, x: &Tensor) -> Result<Tensor> {
        let (b, d) = x.dims2()?;
        self.forward(&x.unsqueeze(0)?.broadcast_as((self.k, b, d))?.contiguous()?)
    }

    /// Particle k applied to `x[k]`: `[K, B, in]` → `[K, B, out]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = super::mlp::add_bias(&h.matmul(&w.as_tensor().transpose(1, 2)?)?, b.as_tensor())?;
            if i + 1 < self.layers.len() {
                h = super::tanh::tanh(&h)?;
            }
        }
        Ok(h)
    }

    /// Parameters per particle, in layer order (weight then bias), as K flat vectors.
    pub fn particles(&self) -> Result<Vec<Vec<f64>>> {
        let mut out = vec![Vec::new(); self.k];
        for (w, b) in &self.layers {
            for t in [w, b] {
                let data = to_f64(t.as_tensor())?;
                let per = data.len() / self.k;
                for (k, chunk) in data.chunks(per).enumerate() {
                    out[k].extend_from_slice(chunk);
                }
            }
        }
        Ok(out)
    }

    /// The gradient of every particle's parameters, laid out as [`Self::particles`].
    pub fn particle_grads(&self, grads: &GradStore) -> Result<Vec<Vec<f64>>> {
        let mut out = vec![Vec::new(); self.k];
        for (w, b) in &self.layers {
            for t in [w, b] {
                let data = match grads.get(t.as_tensor()) {
                    Some(g) => to_f64(g)?,
                    None => vec![0.0; t.elem_count()],
                };
                let per = data.len() / self.k;
                for (k, chunk) in data.chunks(per).enumerate() {
                    out[k].extend_from_slice(chunk);
                }
            }
        }
        Ok(out)
    }

    /// Sets every particle's parameters from K flat vectors.
    pub fn set_particles(&self, particles: &[Vec<f64>]) -> Result<()> {
        assert_eq!(particles.len(), self.k);
        let mut offset = 0;
        for (w, b) in &self.layers {
            for t in [w, b] {
                let per = t.elem_count() / self.k;
                let data: Vec<f64> = particles.iter().flat_map(|p| p[offset..offset + per].iter().copied()).collect();
                t.set(&Tensor::from_vec(data, t.shape(), &DEVICE)?.to_dtype(t.dtype())?)?;
                offset += per;
            }
        }
        Ok(())
    }

    /// Scalars per particle.
    pub fn particle_len(&self) -> usize {
        self.layers.iter().map(|(w, b)| (w.elem_count() + b.elem_count()) / self.k).sum()
    }

    /// Per-particle tensors named `<k>.l<i>.weight` / `<k>.l<i>.bias`, shapes `[out, in]` / `[out]`.
    pub fn named_particle_tensors(&self) -> Result<Vec<NamedTensor>> {
        let mut out = Vec::new();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let (wd, bd) = (to_f64(w.as_tensor())?, to_f64(b.as_tensor())?);
            let (n_out, n_in) = (self.sizes[i + 1], self.sizes[i]);
            for k in 0..self.k {
                out.push((
                    format!("{k}.l{i}.weight"),
                    vec![n_out, n_in],
                    wd[k * n_out * n_in..(k + 1) * n_out * n_in].to_vec(),
                ));
                out.push((format!("{k}.l{i}.bias"), vec![n_out], bd[k * n_out..(k + 1) * n_out].to_vec()));
            }
        }
        Ok(out)
    }
}
