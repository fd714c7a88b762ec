//! Adam (Kingma & Ba) on a flat parameter vector, or stepping a network's variables in their
//! own storage with the same arithmetic; its state is plain vectors, so checkpoints can hold it.

use std::cell::RefCell;

use candle_core::backend::BackendStorage;
use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, InplaceOp1, InplaceOp2, Layout, WithDType};

use super::Params;

#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub m: Vec<f64>,
    pub v: Vec<f64>,
    pub t: u64,
}

/// The constants of step `t`: the rates and the two bias corrections.
#[derive(Debug, Clone, Copy)]
struct Step {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    c1: f64,
    c2: f64,
}

impl Step {
    /// One coordinate: its moments move, and its new value is returned.
    #[inline(always)]
    fn coordinate(self, p: f64, m: &mut f64, v: &mut f64, g: f64) -> f64 {
        *m = self.beta1 * *m + (1.0 - self.beta1) * g;
        *v = self.beta2 * *v + (1.0 - self.beta2) * g * g;
        p - self.lr * (*m / self.c1) / ((*v / self.c2).sqrt() + self.eps)
    }

    /// The coordinates of one parameter tensor, in its own dtype, the arithmetic in f64 (so an
    /// f32 parameter ends where a step on its f64 copy, rounded back, would).
    #[inline(always)]
    fn run<T: WithDType>(self, params: &mut [T], grad: &[T], m: &mut [f64], v: &mut [f64]) {
        for (((p, m), v), g) in params.iter_mut().zip(m).zip(v).zip(grad) {
            *p = T::from_f64(self.coordinate(p.to_f64(), m, v, g.to_f64()));
        }
    }
}

// Compiled per dtype for the widest vector unit: through `simd::widest` the generic loop's
// closure was not inlined into the AVX-512 frame and ran as scalar code (perf: 9% of the SAC
// loop, against 4% for the vectorised f64 loop it replaced).
super::simd::widest_fn! {
    fn run_f64(step: Step, params: &mut [f64], grad: &[f64], m: &mut [f64], v: &mut [f64]) {
        step.run(params, grad, m, v)
    }
}

super::simd::widest_fn! {
    fn run_f32(step: Step, params: &mut [f32], grad: &[f32], m: &mut [f64], v: &mut [f64]) {
        step.run(params, grad, m, v)
    }
}

impl Adam {
    pub fn new(len: usize, lr: f64) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, m: vec![0.0; len], v: vec![0.0; len], t: 0 }
    }

    fn next_step(&mut self) -> Step {
        self.t += 1;
        Step {
            lr: self.lr,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            c1: 1.0 - self.beta1.powi(self.t as i32),
            c2: 1.0 - self.beta2.powi(self.t as i32),
        }
    }

    /// One descent step on `params` along `grad`, in place.
    pub fn descend(&mut self, params: &mut [f64], grad: &[f64]) {
        assert_eq!(params.len(), self.m.len());
        assert_eq!(grad.len(), self.m.len());
        run_f64(self.next_step(), params, grad, &mut self.m, &mut self.v);
    }

    /// One descent step on the variables of `params` along their gradients in `grads`, written
    /// into the variables' own storage: the same numbers as [`Adam::descend`] on
    /// `params.flatten()` and `params.flat_grad(grads)` followed by `params.set_flat`, without
    /// building those f64 copies of the whole network (a tenth of the SAC loop's time).
    pub fn descend_vars(&mut self, params: &Params, grads: &GradStore) -> candle_core::Result<()> {
        assert_eq!(params.len(), self.m.len());
        let step = self.next_step();
        let mut offset = 0;
        for (_, var) in params.vars() {
            let n = var.elem_count();
            let op = InPlaceStep {
                step,
                moments: RefCell::new((&mut self.m[offset..offset + n], &mut self.v[offset..offset + n])),
            };
            match grads.get(var.as_tensor()) {
                Some(g) => var.as_tensor().inplace_op2(&g.contiguous()?, &op)?,
                None => var.as_tensor().inplace_op1(&op)?,
            }
            offset += n;
        }
        Ok(())
    }
}

/// [`Step::run`] on a variable's storage; the moments sit in a `RefCell` because candle hands
/// in-place ops `&self`.
struct InPlaceStep<'a> {
    step: Step,
    moments: RefCell<(&'a mut [f64], &'a mut [f64])>,
}

impl InPlaceStep<'_> {
    fn run(
        &self,
        params: &mut CpuStorage,
        layout: &Layout,
        grad: Option<(&CpuStorage, &Layout)>,
    ) -> candle_core::Result<()> {
        fn span(layout: &Layout, what: &str) -> candle_core::Result<(usize, usize)> {
            layout
                .contiguous_offsets()
                .ok_or_else(|| candle_core::Error::Msg(format!("Adam: the {what} is not contiguous")))
        }
        let (p0, p1) = span(layout, "parameter")?;
        let mut moments = self.moments.borrow_mut();
        let (m, v) = &mut *moments;
        // A variable the loss did not reach has a zero gradient: its moments still decay and it
        // still moves.
        match (params, grad) {
            (CpuStorage::F32(p), None) => run_f32(self.step, &mut p[p0..p1], &vec![0.0; p1 - p0], m, v),
            (CpuStorage::F64(p), None) => run_f64(self.step, &mut p[p0..p1], &vec![0.0; p1 - p0], m, v),
            (CpuStorage::F32(p), Some((CpuStorage::F32(g), gl))) => {
                let (g0, g1) = span(gl, "gradient")?;
                run_f32(self.step, &mut p[p0..p1], &g[g0..g1], m, v)
            }
            (CpuStorage::F64(p), Some((CpuStorage::F64(g), gl))) => {
                let (g0, g1) = span(gl, "gradient")?;
                run_f64(self.step, &mut p[p0..p1], &g[g0..g1], m, v)
            }
            (p, g) => {
                let msg =
                    format!("Adam: parameters of {:?} with gradients of {:?}", p.dtype(), g.map(|(g, _)| g.dtype()));
                return Err(candle_core::Error::Msg(msg));
            }
        }
        Ok(())
    }
}

impl InplaceOp1 for InPlaceStep<'_> {
    fn name(&self) -> &'static str {
        "adam-step"
    }

    fn cpu_fwd(&self, params: &mut CpuStorage, layout: &Layout) -> candle_core::Result<()> {
        self.run(params, layout, None)
    }
}

impl InplaceOp2 for InPlaceStep<'_> {
    fn name(&self) -> &'static str {
        "adam-step"
    }

    fn cpu_fwd(
        &self,
        params: &mut CpuStorage,
        layout: &Layout,
        grad: &CpuStorage,
        grad_layout: &Layout,
    ) -> candle_core::Result<()> {
        self.run(params, layout, Some((grad, grad_layout)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::DEVICE;
    use candle_core::{DType, Tensor, Var};

    /// f32 and f64 variables, one of which (`sometimes`) the loss reaches on even steps only.
    fn net(seed: f64) -> Params {
        let var = |n: usize, shape: &[usize], dtype| {
            let x: Vec<f64> = (0..n).map(|i| ((i as f64 + seed) * 0.7).sin()).collect();
            Var::from_tensor(&Tensor::from_slice(&x, shape, &DEVICE).unwrap().to_dtype(dtype).unwrap()).unwrap()
        };
        Params::new(vec![
            ("w".into(), var(12, &[3, 4], DType::F32)),
            ("sometimes".into(), var(5, &[5], DType::F32)),
            ("b".into(), var(4, &[4], DType::F64)),
        ])
    }

    fn loss(params: &Params, x: &Tensor, step: usize) -> candle_core::Result<Tensor> {
        let [w, sometimes, b] = [0, 1, 2].map(|i| params.vars()[i].1.as_tensor());
        let y = x.matmul(w)?.to_dtype(DType::F64)?.broadcast_add(b)?;
        let loss = y.tanh()?.sqr()?.sum_all()?;
        if step.is_multiple_of(2) { loss + sometimes.sqr()?.sum_all()?.to_dtype(DType::F64)? } else { Ok(loss) }
    }

    #[test]
    fn a_step_on_the_variables_equals_the_step_on_their_flat_f64_copy_bit_for_bit() {
        let x = Tensor::from_slice(&[0.3f32, -1.2, 0.8, 2.0, -0.4, 0.1], (2, 3), &DEVICE).unwrap();
        let (fused, flat) = (net(0.5), net(0.5));
        let (mut fused_adam, mut flat_adam) = (Adam::new(21, 0.01), Adam::new(21, 0.01));
        let bits = |p: &Params| p.flatten().unwrap().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        for step in 0..25 {
            fused_adam.descend_vars(&fused, &loss(&fused, &x, step).unwrap().backward().unwrap()).unwrap();
            let grad = flat.flat_grad(&loss(&flat, &x, step).unwrap().backward().unwrap()).unwrap();
            let mut theta = flat.flatten().unwrap();
            flat_adam.descend(&mut theta, &grad);
            flat.set_flat(&theta).unwrap();
            assert_eq!(bits(&fused), bits(&flat), "step {step}");
            assert_eq!(fused_adam, flat_adam, "step {step}");
        }
        // Every variable moved, `sometimes` on its gradient-free steps too (by its momentum).
        let start = bits(&net(0.5));
        for (range, name) in [(0..12, "w"), (12..17, "sometimes"), (17..21, "b")] {
            assert!(range.clone().all(|i| bits(&fused)[i] != start[i]), "{name} did not move");
        }
    }

    #[test]
    fn first_step_moves_each_coordinate_by_lr_against_the_gradient_sign() {
        let mut adam = Adam::new(3, 0.1);
        let mut p = vec![1.0, 1.0, 1.0];
        adam.descend(&mut p, &[2.0, -0.5, 0.0]);
        assert!((p[0] - 0.9).abs() < 1e-7 && (p[1] - 1.1).abs() < 1e-7 && p[2] == 1.0);
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut adam = Adam::new(2, 0.05);
        let mut p = vec![3.0, -2.0];
        for _ in 0..2000 {
            let g = [2.0 * (p[0] - 1.0), 8.0 * (p[1] + 0.5)];
            adam.descend(&mut p, &g);
        }
        assert!((p[0] - 1.0).abs() < 1e-3 && (p[1] + 0.5).abs() < 1e-3, "{p:?}");
    }
}
