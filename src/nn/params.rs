//! A network's parameters as one flat vector: conjugate gradient, the line search and SVGD
//! work on these.

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};

use super::{DEVICE, to_f64};

/// Named `Var`s in a fixed order, viewed as one flat f64 vector.
#[derive(Clone)]
pub struct Params {
    vars: Vec<(String, Var)>,
}

impl Params {
    pub fn new(vars: Vec<(String, Var)>) -> Self {
        Self { vars }
    }

    pub fn vars(&self) -> &[(String, Var)] {
        &self.vars
    }

    /// Total number of scalars.
    pub fn len(&self) -> usize {
        self.vars.iter().map(|(_, v)| v.elem_count()).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn flatten(&self) -> Result<Vec<f64>> {
        let mut flat = Vec::with_capacity(self.len());
        for (_, v) in &self.vars {
            flat.extend(to_f64(v.as_tensor())?);
        }
        Ok(flat)
    }

    /// Splits a flat vector into tensors shaped (and typed) like the parameters.
    pub fn unflatten(&self, flat: &[f64]) -> Result<Vec<Tensor>> {
        assert_eq!(flat.len(), self.len(), "flat vector length does not match the parameters");
        let mut offset = 0;
        self.vars
            .iter()
            .map(|(_, v)| {
                let n = v.elem_count();
                let t = Tensor::from_slice(&flat[offset..offset + n], v.shape(), &DEVICE)?.to_dtype(v.dtype());
                offset += n;
                t
            })
            .collect()
    }

    pub fn set_flat(&self, flat: &[f64]) -> Result<()> {
        for ((_, v), t) in self.vars.iter().zip(self.unflatten(flat)?) {
            v.set(&t)?;
        }
        Ok(())
    }

    /// The gradient of every parameter as one flat vector (zero where a parameter got none).
    pub fn flat_grad(&self, grads: &GradStore) -> Result<Vec<f64>> {
        let mut flat = Vec::with_capacity(self.len());
        for (_, v) in &self.vars {
            match grads.get(v.as_tensor()) {
                Some(g) => flat.extend(to_f64(g)?),
                None => flat.extend(std::iter::repeat_n(0.0, v.elem_count())),
            }
        }
        Ok(flat)
    }

    /// Σ_i ⟨grad_i, v_i⟩ as a scalar tensor that keeps the graph of `grads` (for
    /// double backprop), with `v` split like the parameters.
    pub fn dot_grads(&self, grads: &GradStore, v: &[f64]) -> Result<Tensor> {
        let mut total: Option<Tensor> = None;
        for ((_, var), vi) in self.vars.iter().zip(self.unflatten(v)?) {
            if let Some(g) = grads.get(var.as_tensor()) {
                let term = (g * vi)?.sum_all()?;
                total = Some(match total {
                    Some(t) => (t + term)?,
                    None => term,
                });
            }
        }
        match total {
            Some(t) => Ok(t),
            None => Tensor::new(0.0, &DEVICE),
        }
    }
}

/// ⟨a, b⟩.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
