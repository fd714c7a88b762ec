//! `zoo bench trpo`: the wall time of TRPO updates and of a whole 1000-step iteration, against
//! the bare physics time of the same steps, measured in the same run.

use anyhow::Result;
use candle_core::DType;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::median;

use super::time;
use crate::envs::Task;
use crate::nn::matrix;
use crate::rl::{Agent, AgentConfig, Rollout, Sampler, trpo_step};

#[derive(Debug, Clone, Serialize)]
pub struct TrpoBench {
    pub bench: &'static str,
    pub env: &'static str,
    /// One TRPO step (surrogate gradient, CG on FVPs, line search), batch 1000 and 5000.
    pub trpo_step_1000_s: f64,
    pub trpo_step_5000_s: f64,
    /// The whole policy update (values, GAE, TRPO step, value fitting), batch 1000 and 5000.
    pub update_1000_s: f64,
    pub update_5000_s: f64,
    /// Rollout of 1000 steps plus the update on them.
    pub iteration_s: f64,
    pub rollout_s: f64,
    /// A bare mj_step loop over the same 1000 steps, one thread.
    pub physics_s: f64,
    pub ratio_to_physics: f64,
    pub n_envs: usize,
    pub workers: usize,
}

pub fn bench_trpo(task: &'static dyn Task, n_envs: usize, workers: usize, repeats: usize) -> Result<TrpoBench> {
    let spec = task.spec();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let config = AgentConfig::default();
    let mut agent = Agent::new(spec.obs_dim, spec.act_dim, config, DType::F32, &mut rng)?;
    let mut sampler = Sampler::new(task, n_envs, workers, 0)?;
    // Warm the normaliser and value net so the update sees realistic data.
    let warm = sampler.collect(&agent.policy_weights()?, &agent.obs_norm, 5000)?;
    agent.update(&warm, &warm.rewards, &mut rng)?;

    let mut trpo_times = [Vec::new(), Vec::new()];
    let mut update_times = [Vec::new(), Vec::new()];
    for (slot, batch) in [1000usize, 5000].into_iter().enumerate() {
        for _ in 0..repeats {
            let rollout = sampler.collect(&agent.policy_weights()?, &agent.obs_norm, batch)?;
            let (obs, actions, adv) = trpo_inputs(&agent, &rollout)?;
            let (r, t) = time(|| trpo_step(&agent.policy, &obs, &actions, &adv, &agent.config.trpo));
            r?;
            trpo_times[slot].push(t);
            let (r, t) = time(|| agent.update(&rollout, &rollout.rewards, &mut rng));
            r?;
            update_times[slot].push(t);
        }
    }

    let mut iterations = Vec::new();
    let mut rollouts = Vec::new();
    let mut physics = Vec::new();
    for _ in 0..repeats {
        let weights = agent.policy_weights()?;
        let (rollout, rollout_s) = time(|| sampler.collect(&weights, &agent.obs_norm, 1000));
        let rollout = rollout?;
        let (r, update_s) = time(|| agent.update(&rollout, &rollout.rewards, &mut rng));
        r?;
        iterations.push(rollout_s + update_s);
        rollouts.push(rollout_s);
        physics.push(super::env::bare_physics_seconds(task, &rollout)?);
    }
    let iteration_s = median(iterations);
    let physics_s = median(physics);
    Ok(TrpoBench {
        bench: "trpo",
        env: spec.id,
        trpo_step_1000_s: median(trpo_times[0].clone()),
        trpo_step_5000_s: median(trpo_times[1].clone()),
        update_1000_s: median(update_times[0].clone()),
        update_5000_s: median(update_times[1].clone()),
        iteration_s,
        rollout_s: median(rollouts),
        physics_s,
        ratio_to_physics: iteration_s / physics_s,
        n_envs,
        workers,
    })
}

/// Normalised observations, actions and standardised advantages (from the rewards alone, a
/// stand-in with realistic spread) for a bare TRPO step.
fn trpo_inputs(
    agent: &Agent,
    rollout: &Rollout,
) -> Result<(candle_core::Tensor, candle_core::Tensor, candle_core::Tensor)> {
    let n = rollout.len();
    let obs = matrix(&agent.obs_norm.normalize(&rollout.obs), n, rollout.obs_dim, agent.dtype)?;
    let actions = matrix(&rollout.actions, n, rollout.act_dim, agent.dtype)?;
    let mean = rollout.rewards.iter().sum::<f64>() / n as f64;
    let std = (rollout.rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n as f64).sqrt().max(1e-8);
    let adv: Vec<f64> = rollout.rewards.iter().map(|r| (r - mean) / std).collect();
    Ok((obs, actions, crate::nn::vector(&adv, agent.dtype)?))
}
