//! `zoo bench iteration`: whole imitation iterations (BGAIL by default: K = 5, the preset's
//! batch, 5 SVGD steps, one TRPO step), against the bare physics time of the same steps
//! measured in the same run, with the overlap of Algorithm 1 on and, as the reference, off.
//!
//! Wall time on this machine's cores is one figure; CPU time is the other. A grid runs one
//! process per core, so what a run costs there is its CPU-seconds, not its wall seconds.

use anyhow::Result;
use serde::Serialize;

use super::median;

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
    /// A bare `mj_step` loop over the same steps, on one core.
    pub physics_s: f64,
    /// The iteration against single-core physics.
    pub ratio_to_physics: f64,
    /// The iteration against the physics spread over the env workers (physics_s / workers).
    pub ratio_to_parallel_physics: f64,
    /// Its CPU time against single-core physics.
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
    let (mut totals, mut phases, mut physics, mut steps) = (Vec::new(), Vec::new(), Vec::new(), 0);
    let cpu_start = cpu_seconds();
    for _ in 0..repeats {
        let clock = std::time::Instant::now();
        let stats = trainer.iterate()?;
        totals.push(clock.elapsed().as_secs_f64());
        phases.push(stats.times);
        steps += trainer.last_rollout().expect("an iteration keeps its rollout").len();
    }
    let cpu_s = cpu_seconds() - cpu_start;
    // Serially: the first iteration uses the rollout collected ahead; the rest collect their own.
    trainer.lookahead = Lookahead::Never;
    trainer.iterate()?;
    let mut serial = Vec::new();
    for _ in 0..repeats {
        let clock = std::time::Instant::now();
        trainer.iterate()?;
        serial.push(clock.elapsed().as_secs_f64());
        let rollout = trainer.last_rollout().expect("an iteration keeps its rollout");
        physics.push(super::env::bare_physics_seconds(task, rollout)?);
    }
    let pick = |f: fn(&PhaseTimes) -> f64| median(phases.iter().map(f).collect());
    let iteration_s = median(totals);
    let physics_s = median(physics);
    let batch = trainer.last_rollout().expect("an iteration keeps its rollout").len();
    let cpu_per_iteration = cpu_s / repeats as f64;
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
        cpu_ratio_to_physics: cpu_per_iteration / physics_s,
    })
}
