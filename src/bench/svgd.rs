//! `zoo bench svgd`: one SVGD step of K discriminator particles on 1000 agent and 1000 expert
//! pairs with the fused particle op, against the same step built from candle's own ops and
//! against K separate one-particle gradient computations, in the same run.

use anyhow::Result;
use candle_core::DType;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::median;

use super::time;
use crate::imitation::discriminator::{DiscConfig, Discriminator, Pairs};

#[derive(Debug, Clone, Serialize)]
pub struct SvgdBench {
    pub bench: &'static str,
    pub particles: usize,
    pub pairs: usize,
    /// One SVGD step with the K particles as one batched computation (the fused op).
    pub batched_step_s: f64,
    /// The same step with the particles' forward and backward built from candle's own ops.
    pub unfused_step_s: f64,
    pub ratio_unfused_to_fused: f64,
    /// The gradients of the K particles computed one particle at a time (kernel step excluded).
    pub separate_grads_s: f64,
    pub ratio_separate_to_batched: f64,
    pub steps_per_s: f64,
}

pub fn bench_svgd(obs_dim: usize, act_dim: usize, particles: usize, pairs: usize, repeats: usize) -> Result<SvgdBench> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let config = DiscConfig { particles, ..DiscConfig::default() };
    let mut batched = Discriminator::new(obs_dim, act_dim, config.clone(), DType::F32, &mut rng)?;
    let mut unfused = Discriminator::new(obs_dim, act_dim, config.clone(), DType::F32, &mut rng)?;
    unfused.nets.fused = false;
    let singles: Vec<Discriminator> = (0..particles)
        .map(|_| {
            Discriminator::new(obs_dim, act_dim, DiscConfig { particles: 1, ..config.clone() }, DType::F32, &mut rng)
        })
        .collect::<candle_core::Result<_>>()?;
    let obs: Vec<f64> = (0..pairs * obs_dim).map(|i| (i as f64 * 0.37).sin()).collect();
    let act: Vec<f64> = (0..pairs * act_dim).map(|i| (i as f64 * 0.11).cos()).collect();
    let segments = vec![(0..pairs).collect::<Vec<_>>()];
    let p = Pairs::new(&obs, &act, &segments);
    let (mut b, mut u, mut s) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeats + 1 {
        let (r, t) = time(|| batched.svgd_step(&p, &p));
        r?;
        b.push(t);
        let (r, t) = time(|| unfused.svgd_step(&p, &p));
        r?;
        u.push(t);
        let (r, t) = time(|| {
            singles.iter().map(|d| d.grad_log_posterior(&p, &p).map(|_| ())).collect::<candle_core::Result<Vec<_>>>()
        });
        r?;
        s.push(t);
    }
    // The first round warms caches and the allocator.
    let (batched_step_s, separate_grads_s) = (median(b[1..].to_vec()), median(s[1..].to_vec()));
    let unfused_step_s = median(u[1..].to_vec());
    Ok(SvgdBench {
        bench: "svgd",
        particles,
        pairs,
        batched_step_s,
        unfused_step_s,
        ratio_unfused_to_fused: unfused_step_s / batched_step_s,
        separate_grads_s,
        ratio_separate_to_batched: separate_grads_s / batched_step_s,
        steps_per_s: 1.0 / batched_step_s,
    })
}
