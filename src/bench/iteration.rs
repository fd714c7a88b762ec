//! `zoo bench iteration`: whole imitation iterations (BGAIL by default: K = 5, the preset's
//! batch, 5 SVGD steps, one TRPO step), against the bare physics time of the same steps
//! measured in the same run, with the overlap of Algorithm 1 on and, as the reference, off.
//!
//! Wall time on this machine's cores is one figure; CPU time is the other. A grid runs one
//! process per core, so what a run costs there is its CPU-seconds, not its wall seconds.

use anyhow::Result;
use serde::Serialize;

use super::env::RolloutPhysics;
use super::median;

/// Measurements of the physics reference after each timed iteration.
const PHYSICS_REPEATS: usize = 3;

use crate::envs::Task;
use crate::imitation::Demonstrations;
use crate::imitation::trainer::{Algo, Lookahead, PhaseTimes, Trainer};

#[derive(Debug, Clone, Serialize)]
pub struct IterationBench {
    pub bench: &'static str,
    pub env: &'static str,
    pub algo: &'static str,
    pub particles: usize,
    /// Agent pairs (env steps) per iteration.
    pub batch: usize,
    pub workers: usize,
    /// Wall seconds of one iteration, with the SVGD steps beside the policy step and the next
    /// rollout.
    pub iteration_s: f64,
    /// The same iterations run serially (no rollout collected ahead): the reference.
    pub serial_iteration_s: f64,
    pub rollout_s: f64,
    pub cost_s: f64,
    pub policy_s: f64,
    pub lookahead_s: f64,
    pub discriminator_s: f64,
    /// CPU-seconds (all threads) per 1000 env steps, with the overlap.
    pub cpu_s_per_1000_steps: f64,
    /// The bare physics of an iteration's steps (`mj_step` × frame skip from each state its
    /// rollout stepped from, on one core's CPU clock): the median over the timed iterations.
    pub physics_s: f64,
    /// How far the reference's samples in this run fell below and above `physics_s`, as
    /// fractions of it (`[-0.02, 0.03]`: from 2% under to 3% over).
    pub physics_spread: [f64; 2],
    /// Samples of the reference per iteration.
    pub physics_repeats: usize,
    /// The iteration against single-core physics.
    pub ratio_to_physics: f64,
    /// The iteration against the physics spread over the env workers (physics_s / workers).
    pub ratio_to_parallel_physics: f64,
    /// Its CPU time (all threads) against the single-core physics of the same iterations.
    pub cpu_ratio_to_physics: f64,
}

/// CPU-seconds this process has used, over all its threads.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut usage);
        usage
    };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

pub fn bench_iteration(
    task: &'static dyn Task,
    demos: &Demonstrations,
    algo: Algo,
    batch: Option<usize>,
    workers: usize,
    repeats: usize,
) -> Result<IterationBench> {
    let spec = task.spec();
    let mut config = crate::preset::preset(spec.id).imitation_config(algo);
    if let Some(b) = batch {
        anyhow::ensure!(b >= 1, "--batch must be at least 1");
        config.batch = b;
    }
    config.iterations = usize::MAX;
    let particles = config.disc.particles;
    let mut trainer = Trainer::new(task, demos, config, 0, workers)?;
    // Warm-up iterations: normalisers, caches and thread pools settle.
    for _ in 0..3 {
        trainer.iterate()?;
    }
    let (mut totals, mut phases, mut steps) = (Vec::new(), Vec::new(), 0);
    // The reference: the bare physics of each timed iteration's own steps, from the states its
    // rollout stepped from, measured on this thread's CPU clock right after the iteration (so
    // both see the machine as it was), PHYSICS_REPEATS times.
    let (mut physics, mut physics_samples) = (Vec::new(), Vec::new());
    let mut cpu_s = 0.0;
    for _ in 0..repeats {
        let before = trainer.next_rollout_start();
        let (clock, cpu_start) = (std::time::Instant::now(), cpu_seconds());
        let stats = trainer.iterate()?;
        cpu_s += cpu_seconds() - cpu_start;
        totals.push(clock.elapsed().as_secs_f64());
        phases.push(stats.times);
        let rollout = trainer.last_rollout().expect("an iteration keeps its rollout");
        steps += rollout.len();
        let replayed = RolloutPhysics::replay(task, &before, rollout)?;
        let samples = (0..PHYSICS_REPEATS).map(|_| replayed.bare_seconds()).collect::<Result<Vec<_>, _>>()?;
        physics.push(median(samples.clone()));
        physics_samples.extend(samples);
    }
    // Serially: the first iteration uses the rollout collected ahead; the rest collect their own.
    trainer.lookahead = Lookahead::Never;
    trainer.iterate()?;
    let mut serial = Vec::new();
    for _ in 0..repeats {
        let clock = std::time::Instant::now();
        trainer.iterate()?;
        serial.push(clock.elapsed().as_secs_f64());
    }
    let pick = |f: fn(&PhaseTimes) -> f64| median(phases.iter().map(f).collect());
    let iteration_s = median(totals);
    let physics_total: f64 = physics.iter().sum();
    let physics_s = median(physics.clone());
    let spread = |f: fn(f64, f64) -> f64, start| physics_samples.iter().copied().fold(start, f) / physics_s - 1.0;
    let (physics_low, physics_high) = (spread(f64::min, f64::INFINITY), spread(f64::max, 0.0));
    let batch = trainer.last_rollout().expect("an iteration keeps its rollout").len();
    Ok(IterationBench {
        bench: "iteration",
        env: spec.id,
        algo: algo.name(),
        particles,
        batch,
        workers,
        iteration_s,
        serial_iteration_s: median(serial),
        rollout_s: pick(|t| t.rollout),
        cost_s: pick(|t| t.cost),
        policy_s: pick(|t| t.policy),
        lookahead_s: pick(|t| t.lookahead),
        discriminator_s: pick(|t| t.discriminator),
        cpu_s_per_1000_steps: cpu_s / steps as f64 * 1000.0,
        physics_s,
        ratio_to_physics: iteration_s / physics_s,
        ratio_to_parallel_physics: iteration_s / (physics_s / workers.max(1) as f64),
        cpu_ratio_to_physics: cpu_s / physics_total,
        physics_spread: [physics_low, physics_high],
        physics_repeats: PHYSICS_REPEATS,
    })
}
