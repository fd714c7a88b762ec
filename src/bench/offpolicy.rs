//! `zoo bench offpolicy`: the off-policy loop (SAC on the particles' predictive reward) on a
//! task: one SAC gradient step and one SVGD step on their own, and whole env steps of the loop
//! (each with its updates), in wall and CPU time, against the bare physics of the same steps;
//! and the critics' optimiser step in place against its former round trip through f64 copies.

use anyhow::Result;
use serde::Serialize;

use super::env::{RolloutPhysics, thread_cpu_seconds};
use super::{median, time};
use crate::envs::Task;
use crate::imitation::Demonstrations;
use crate::imitation::offpolicy::{OffPolicyStats, OffPolicyTrainer};
use crate::imitation::trainer::Algo;

#[derive(Debug, Clone, Serialize)]
pub struct OffPolicyBench {
    pub bench: &'static str,
    pub env: &'static str,
    pub algo: &'static str,
    pub particles: usize,
    /// One SAC gradient step (critics, actor, temperature, targets) on a 256-row minibatch, with
    /// the particles' rewards for it, in ms.
    pub update_ms: f64,
    /// One SVGD step of the particles on 256 replay pairs against 256 expert pairs, in ms.
    pub disc_step_ms: f64,
    /// The same step with the gradient penalty (the preset's or the one asked for), timed
    /// alternately with the plain one.
    pub penalised_disc_step_ms: Option<f64>,
    pub gradient_penalty: Option<f64>,
    /// SAC gradient steps after each env step of the loop (the preset's): an anchor comparing
    /// loops per env step must take as many.
    pub updates_per_step: usize,
    /// Env steps per second of the whole loop (each step followed by its updates).
    pub loop_steps_per_s: f64,
    /// CPU seconds of the loop per 1000 env steps (one thread: the loop has no other).
    pub cpu_s_per_1000_steps: f64,
    /// The bare physics of the same 1000 steps (`mj_step` × frame skip from each state they
    /// stepped from), on the thread's CPU clock.
    pub physics_s_per_1000_steps: f64,
    pub cpu_ratio_to_physics: f64,
    /// The critics' Adam step alone (one of the SAC gradient step's two), written into the
    /// variables' storage as training does, in ms.
    pub critic_adam_ms: f64,
    /// The same step through f64 copies of the whole vector (flatten, flat gradient, step,
    /// set back: the path before the in-place step), alternated with it on the same gradients.
    pub critic_adam_flat_ms: f64,
}

pub fn bench_offpolicy(
    task: &'static dyn Task,
    demos: &Demonstrations,
    algo: Algo,
    steps: usize,
    gradient_penalty: Option<f64>,
) -> Result<OffPolicyBench> {
    let spec = task.spec();
    let mut config = crate::preset::preset(spec.id).offpolicy_config(algo);
    config.sac.learning_starts = 1000;
    config.total_steps = usize::MAX;
    let particles = config.disc.particles;
    let updates_per_step = config.sac.updates_per_step;
    // The preset's penalty, unless the caller names one (0: none).
    let penalty = match gradient_penalty {
        Some(lambda) => crate::imitation::discriminator::gradient_penalty_from_flag(lambda)?,
        None => config.disc.gradient_penalty,
    };
    let mut trainer = OffPolicyTrainer::new(task, Some(demos), config, 0, None)?;
    let mut stats = OffPolicyStats::default();
    // Random steps to fill the buffer, then a few hundred updated ones to settle.
    for _ in 0..1300 {
        trainer.step(&mut stats)?;
    }
    let mut update_times = Vec::new();
    for _ in 0..100 {
        let start = std::time::Instant::now();
        let (batch, _) = trainer.sac_batch()?;
        let mut rng = trainer.sac_rng.clone();
        trainer.sac.update(&batch, &mut rng)?;
        trainer.sac_rng = rng;
        update_times.push(start.elapsed().as_secs_f64());
    }
    let (mut disc_times, mut penalised_times) = (Vec::new(), Vec::new());
    let set_penalty = |trainer: &mut OffPolicyTrainer, lambda: Option<f64>| {
        if let Some(disc) = trainer.disc.as_mut() {
            disc.config.gradient_penalty = lambda;
        }
    };
    if particles > 0 {
        for _ in 0..100 {
            set_penalty(&mut trainer, None);
            let (r, s) = time(|| trainer.discriminator_step());
            r?;
            disc_times.push(s);
            if penalty.is_some() {
                set_penalty(&mut trainer, penalty);
                let (r, s) = time(|| trainer.discriminator_step());
                r?;
                penalised_times.push(s);
            }
        }
    }
    // The loop below runs as training would, with the penalty.
    set_penalty(&mut trainer, penalty);
    trainer.trace = Some(Vec::new());
    let (wall_start, cpu_start) = (std::time::Instant::now(), thread_cpu_seconds());
    for _ in 0..steps {
        trainer.step(&mut stats)?;
    }
    let (wall, cpu) = (wall_start.elapsed().as_secs_f64(), thread_cpu_seconds() - cpu_start);
    let trace = trainer.trace.take().unwrap_or_default();
    let physics = RolloutPhysics::from_trace(task, &trace);
    let physics_s = median((0..3).map(|_| physics.bare_seconds()).collect::<Result<Vec<_>, _>>()?);
    // After the loop, whose state the extra steps would change: the two Adam paths (bit-identical
    // in what they compute) alternated on one minibatch's critic gradients.
    let (batch, _) = trainer.sac_batch()?;
    let noise = crate::rl::sac::normal_noise(batch.len(), task.spec().act_dim, &mut trainer.sac_rng)?;
    let (critic_loss, _) = trainer.sac.critic_loss(&batch, &trainer.sac.critic_target(&batch, &noise)?)?;
    let grads = critic_loss.backward()?;
    let params = trainer.sac.critic_vars();
    let mut adam = trainer.sac.critic_adam.clone();
    let (mut in_place_times, mut flat_times) = (Vec::new(), Vec::new());
    for _ in 0..100 {
        let (r, s) = time(|| adam.descend_vars(&params, &grads));
        r?;
        in_place_times.push(s);
        let (r, s) = time(|| -> candle_core::Result<()> {
            let grad = params.flat_grad(&grads)?;
            let mut theta = params.flatten()?;
            adam.descend(&mut theta, &grad);
            params.set_flat(&theta)
        });
        r?;
        flat_times.push(s);
    }
    let per_1000 = 1000.0 / steps as f64;
    Ok(OffPolicyBench {
        bench: "offpolicy",
        env: spec.id,
        algo: algo.name(),
        particles,
        update_ms: 1e3 * median(update_times),
        disc_step_ms: if disc_times.is_empty() { 0.0 } else { 1e3 * median(disc_times) },
        penalised_disc_step_ms: (!penalised_times.is_empty()).then(|| 1e3 * median(penalised_times)),
        gradient_penalty: penalty,
        updates_per_step,
        loop_steps_per_s: steps as f64 / wall,
        cpu_s_per_1000_steps: cpu * per_1000,
        physics_s_per_1000_steps: physics_s * per_1000,
        cpu_ratio_to_physics: cpu / physics_s,
        critic_adam_ms: 1e3 * median(in_place_times),
        critic_adam_flat_ms: 1e3 * median(flat_times),
    })
}
