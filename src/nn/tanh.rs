//! tanh as one custom candle op. candle's built-in tanh calls libm per element (about 20 ns
//! each here, several times the matmul before it); in f32 this evaluates a rational minimax
//! approximation that the compiler vectorises. f64 keeps libm's exact tanh, so the F64 checks
//! against finite differences stay exact. The backward pass, g·(1 − tanh²), is one
//! fused op whose own backward is made of candle ops, so it can itself be differentiated
//! (double backprop for the FVP).

use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Result, Shape, Tensor};

struct Tanh;

/// Beyond this |x|, tanh(x) rounds to ±1 in f32.
const CLAMP: f32 = 7.905_311;

/// The rational minimax approximation x·P(x²)/Q(x²) used by Eigen's fast float tanh;
/// absolute error below 5e-7 (a few f32 ulps of 1) on the whole line.
#[inline]
pub fn tanh_f32(x: f32) -> f32 {
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = ((((((A13 * x2 + A11) * x2 + A9) * x2 + A7) * x2 + A5) * x2 + A3) * x2 + A1) * x;
    let q = ((B6 * x2 + B4) * x2 + B2) * x2 + B0;
    p / q
}

impl CustomOp1 for Tanh {
    fn name(&self) -> &'static str {
        "zoo-tanh"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (start, end) = layout
            .contiguous_offsets()
            .ok_or_else(|| candle_core::Error::Msg("zoo-tanh needs a contiguous tensor".into()))?;
        let out = match storage {
            CpuStorage::F32(v) => CpuStorage::F32(v[start..end].iter().map(|&x| tanh_f32(x)).collect()),
            CpuStorage::F64(v) => CpuStorage::F64(v[start..end].iter().map(|x| x.tanh()).collect()),
            _ => return Err(candle_core::Error::Msg("zoo-tanh supports f32 and f64 tensors only".into())),
        };
        Ok((out, layout.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad_res.contiguous()?.apply_op2(&res.contiguous()?, TanhGrad)?))
    }
}

/// g·(1 − y²) for upstream gradient g and output y, in one pass over memory. Its own backward
/// (needed by double backprop) is built from candle ops: ∂/∂g = 1 − y², ∂/∂y = −2·y·g.
struct TanhGrad;

impl CustomOp2 for TanhGrad {
    fn name(&self) -> &'static str {
        "zoo-tanh-grad"
    }

    fn cpu_fwd(&self, g: &CpuStorage, gl: &Layout, y: &CpuStorage, yl: &Layout) -> Result<(CpuStorage, Shape)> {
        let err = || candle_core::Error::Msg("zoo-tanh-grad needs contiguous tensors of one dtype".into());
        let (gs, ge) = gl.contiguous_offsets().ok_or_else(err)?;
        let (ys, ye) = yl.contiguous_offsets().ok_or_else(err)?;
        let out = match (g, y) {
            (CpuStorage::F32(g), CpuStorage::F32(y)) => {
                CpuStorage::F32(g[gs..ge].iter().zip(&y[ys..ye]).map(|(g, y)| g * (1.0 - y * y)).collect())
            }
            (CpuStorage::F64(g), CpuStorage::F64(y)) => {
                CpuStorage::F64(g[gs..ge].iter().zip(&y[ys..ye]).map(|(g, y)| g * (1.0 - y * y)).collect())
            }
            _ => return Err(err()),
        };
        Ok((out, gl.shape().clone()))
    }

    fn bwd(
        &self,
        g: &Tensor,
        y: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let d_g = grad_res.mul(&(y.sqr()?.neg()? + 1.0)?)?;
        let d_y = (grad_res.mul(y)?.mul(g)? * -2.0)?;
        Ok((Some(d_g), Some(d_y)))
    }
}

/// Elementwise tanh (see the module docs).
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Tanh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_approximation_is_within_5e_7_of_tanh() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((tanh_f32(x) as f64 - (x as f64).tanh()).abs());
        }
        for x in [20.0f32, -20.0, 1e30, -1e30, 0.0] {
            worst = worst.max((tanh_f32(x) as f64 - (x as f64).tanh()).abs());
        }
        assert!(worst < 5e-7, "max error {worst}");
    }

    #[test]
    fn gradient_matches_the_analytic_form() {
        let x = candle_core::Var::new(&[0.3f64, -1.2, 2.0], &candle_core::Device::Cpu).unwrap();
        let y = tanh(x.as_tensor()).unwrap();
        let g = y.sum_all().unwrap().backward().unwrap();
        let dy: Vec<f64> = g.get(x.as_tensor()).unwrap().to_vec1().unwrap();
        for (d, v) in dy.iter().zip([0.3f64, -1.2, 2.0]) {
            assert!((d - (1.0 - v.tanh().powi(2))).abs() < 1e-15);
        }
    }
}
