//! `zoo bench …`: throughput figures, each with the reference it is measured against in the
//! same run (these machines are shared and noisy, so only same-run ratios mean much).

pub mod env;
pub mod gemm;
pub mod iteration;
pub mod offpolicy;
pub mod serve;
pub mod svgd;
pub mod trpo;

use std::time::Instant;

/// Seconds `f` takes.
pub fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let start = Instant::now();
    let out = f();
    (out, start.elapsed().as_secs_f64())
}

/// The median of some timings (the middle one of an odd count, the upper middle of an even one).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).expect("timings are finite"));
    v[v.len() / 2]
}
