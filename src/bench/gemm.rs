//! `zoo bench gemm`: the stacked MLP's GEMMs at one SVGD step's shapes (one particle, agent plus
//! expert pairs) or one SAC critic's on a minibatch, our f32 kernel against the `gemm` crate on
//! the same operands, in the same run.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{median, time};
use crate::nn::matmul::{Kernel, gemm_new, strided_len};

#[derive(Debug, Clone, Serialize)]
pub struct GemmShape {
    /// Which product of the layer: the forward pass, the weight gradient or the input gradient.
    pub what: String,
    pub m: usize,
    pub n: usize,
    pub k: usize,
    /// The kernel `gemm_new` picks on this CPU and shape.
    pub kernel: &'static str,
    pub ours_s: f64,
    pub crate_s: f64,
    pub ours_gflops: f64,
    pub crate_gflops: f64,
    pub speedup: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct GemmBench {
    pub bench: &'static str,
    pub rows: usize,
    pub shapes: Vec<GemmShape>,
    /// All shapes together, as one SVGD step of one particle runs them.
    pub ours_total_s: f64,
    pub crate_total_s: f64,
    pub speedup: f64,
}

/// The products of an MLP `sizes` on `rows` rows, as `StackedForward` runs them.
pub fn bench_gemm(sizes: &[usize], rows: usize, repeats: usize) -> GemmBench {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut shapes = Vec::new();
    for (i, w) in sizes.windows(2).enumerate() {
        let (n_in, n_o) = (w[0], w[1]);
        let mut products = vec![
            (format!("layer {i} forward"), (rows, n_o, n_in), (n_in, 1), (1, n_in)),
            (format!("layer {i} weight grad"), (n_o, n_in, rows), (1, n_o), (n_in, 1)),
        ];
        if i > 0 {
            products.push((format!("layer {i} input grad"), (rows, n_in, n_o), (n_o, 1), (n_in, 1)));
        }
        for (what, (m, n, k), ls, rs) in products {
            let lhs: Vec<f32> = (0..strided_len(ls, m, k)).map(|_| rng.random_range(-1.0..1.0)).collect();
            let rhs: Vec<f32> = (0..strided_len(rs, k, n)).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut ours, mut theirs) = (Vec::new(), Vec::new());
            for _ in 0..repeats + 1 {
                ours.push(time(|| gemm_new(Kernel::Auto, (m, n, k), &lhs, ls, &rhs, rs)).1);
                theirs.push(time(|| gemm_new(Kernel::GemmCrate, (m, n, k), &lhs, ls, &rhs, rs)).1);
            }
            let (ours_s, crate_s) = (median(ours[1..].to_vec()), median(theirs[1..].to_vec()));
            let flops = 2.0 * (m * n * k) as f64;
            shapes.push(GemmShape {
                what,
                m,
                n,
                k,
                kernel: Kernel::Auto.resolve::<f32>((m, n, k)).name(),
                ours_s,
                crate_s,
                ours_gflops: flops / ours_s / 1e9,
                crate_gflops: flops / crate_s / 1e9,
                speedup: crate_s / ours_s,
            });
        }
    }
    let ours_total_s = shapes.iter().map(|s| s.ours_s).sum::<f64>();
    let crate_total_s = shapes.iter().map(|s| s.crate_s).sum::<f64>();
    GemmBench { bench: "gemm", rows, shapes, ours_total_s, crate_total_s, speedup: crate_total_s / ours_total_s }
}
