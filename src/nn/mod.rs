//! Networks: tanh MLPs, the Gaussian policy, the value net, the running observation normaliser,
//! flat parameter vectors, and a plain-Rust forward pass for fast inference.
//!
//! Nothing here knows about MuJoCo. Networks are built from candle `Var`s that they own, listed
//! in a fixed order under dotted names (`l0.weight`, …), which checkpoints and flat parameter
//! vectors rely on.

pub mod adam;
pub mod inference;
pub mod matmul;
pub mod mlp;
pub mod normalizer;
pub mod params;
pub mod penalty;
pub mod policy;
pub mod simd;
pub mod stacked;
pub mod tanh;

pub use adam::Adam;
pub use mlp::{Linear, Mlp};
pub use normalizer::{RunningNorm, StdFloor};
pub use params::Params;
pub use policy::{GaussianPolicy, LogStd};
pub use stacked::StackedMlp;

use candle_core::{DType, Device, Tensor};

/// All our networks live on the CPU.
pub const DEVICE: Device = Device::Cpu;

/// A row-major `[rows × cols]` tensor from f64 data, in `dtype`.
pub fn matrix(data: &[f64], rows: usize, cols: usize, dtype: DType) -> candle_core::Result<Tensor> {
    Tensor::from_slice(data, (rows, cols), &DEVICE)?.to_dtype(dtype)
}

/// A 1-D tensor from f64 data, in `dtype`.
pub fn vector(data: &[f64], dtype: DType) -> candle_core::Result<Tensor> {
    Tensor::from_slice(data, data.len(), &DEVICE)?.to_dtype(dtype)
}

/// A tensor's values as f64, flattened.
pub fn to_f64(t: &Tensor) -> candle_core::Result<Vec<f64>> {
    t.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()
}

/// Second-order autodiff (a gradient of a gradient) works in candle only if the thread saw
/// `CANDLE_GRAD_DO_NOT_DETACH=1` at its first backward pass; without it the inner gradient is
/// detached and a double-backward product is silently wrong. This probes d²/dx² of (x²)² at
/// x = 1 once per thread (12; a detached inner gradient gives 4) and reports the problem instead.
pub fn check_second_order_autodiff() -> Result<(), String> {
    thread_local! {
        static WORKS: bool = probe_second_order().unwrap_or(false);
    }
    if WORKS.with(|w| *w) {
        Ok(())
    } else {
        Err("second-order autodiff is off in this thread: candle detaches gradients unless \
             CANDLE_GRAD_DO_NOT_DETACH=1 is set before the thread's first backward pass \
             (the zoo binary sets it at start-up; set it yourself when using the library)"
            .into())
    }
}

fn probe_second_order() -> candle_core::Result<bool> {
    let x = candle_core::Var::new(&[1.0f64], &DEVICE)?;
    let y = x.as_tensor().sqr()?.sqr()?.sum_all()?;
    let dy = y.backward()?.get(x.as_tensor()).cloned().unwrap_or(x.zeros_like()?);
    let d2y = dy.sum_all()?.backward()?;
    let second = d2y.get(x.as_tensor()).map(|g| g.sum_all()?.to_scalar::<f64>()).transpose()?;
    Ok(second.is_some_and(|v| (v - 12.0).abs() < 1e-9))
}
