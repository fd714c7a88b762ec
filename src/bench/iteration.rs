//! `zoo bench iteration`: one whole BGAIL iteration (K = 5, 1000 Hopper steps, 5 SVGD steps, one
//! TRPO step), against the bare physics time of the same steps measured in the same run.

use anyhow::Result;
use serde::Serialize;

use super::median;

use crate::envs::Task;
use crate::imitation::Demonstrations;
use crate::imitation::trainer::{Algo, Trainer};

#[derive(Debug, Clone, Serialize)]
pub struct IterationBench {
    pub bench: &'static str,
    pub env: &'static str,
    pub algo: &'static str,
    pub particles: usize,
    pub iteration_s: f64,
    pub rollout_s: f64,
    pub cost_s: f64,
    pub policy_s: f64,
    pub discriminator_s: f64,
    pub physics_s: f64,
    pub ratio_to_physics: f64,
}

pub fn bench_iteration(
    task: &'static dyn Task,
    demos: &Demonstrations,
    algo: Algo,
    workers: usize,
    repeats: usize,
) -> Result<IterationBench> {
    let spec = task.spec();
    let config = crate::preset::preset(spec.id).imitation_config(algo);
    let particles = config.disc.particles;
    let mut trainer = Trainer::new(task, demos, config, 0, workers)?;
    // Warm-up iterations: normalisers, caches and thread pools settle.
    for _ in 0..3 {
        trainer.iterate()?;
    }
    let (mut totals, mut phases, mut physics) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeats {
        let clock = std::time::Instant::now();
        let stats = trainer.iterate()?;
        totals.push(clock.elapsed().as_secs_f64());
        phases.push(stats.times);
        let rollout = trainer.last_rollout().expect("an iteration keeps its rollout");
        physics.push(super::env::bare_physics_seconds(task, rollout)?);
    }
    let pick = |f: fn(&crate::imitation::trainer::PhaseTimes) -> f64| median(phases.iter().map(f).collect());
    let iteration_s = median(totals);
    let physics_s = median(physics);
    Ok(IterationBench {
        bench: "iteration",
        env: spec.id,
        algo: algo.name(),
        particles,
        iteration_s,
        rollout_s: pick(|t| t.rollout),
        cost_s: pick(|t| t.cost),
        policy_s: pick(|t| t.policy),
        discriminator_s: pick(|t| t.discriminator),
        physics_s,
        ratio_to_physics: iteration_s / physics_s,
    })
}
