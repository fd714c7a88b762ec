//! Training an expert by TRPO on the true reward (`zoo expert`), checkpointing as it goes.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use candle_core::DType;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Agent, AgentConfig, Sampler};
use crate::checkpoint::Checkpoint;
use crate::envs::Task;
use crate::run::{RunError, RunLock, checkpoint_path, last_path, progress_bar, stop_requested, truncate_metrics};

pub const METRICS_HEADER: &str = "iteration,env_steps,wall_s,mean_return,episodes,mean_kl,entropy,value_loss";

/// What an expert's training needs of its task's preset.
#[derive(Debug, Clone)]
pub struct ExpertConfig {
    pub agent: AgentConfig,
    pub total_steps: usize,
    /// Env steps per iteration.
    pub batch: usize,
    pub n_envs: usize,
    pub checkpoint_every: usize,
}

pub struct ExpertOptions {
    pub seed: u64,
    pub out: PathBuf,
    pub resume: bool,
    /// Overrides the preset's step budget.
    pub total_steps: Option<usize>,
    pub workers: usize,
    pub progress: bool,
}

/// Saves the agent and the run's position as `ckpt-<iter>` and `last`.
fn save(
    agent: &Agent,
    task: &dyn Task,
    opts: &ExpertOptions,
    iteration: usize,
    env_steps: usize,
    wall: f64,
    rng: &ChaCha8Rng,
) -> Result<()> {
    let mut ckpt = Checkpoint::new(task.spec().id, "expert");
    agent.write_to(&mut ckpt)?;
    ckpt.set_meta("iteration", iteration);
    ckpt.set_meta("env_steps", env_steps);
    ckpt.set_meta("seed", opts.seed);
    ckpt.set_meta("wall_s", wall);
    ckpt.set_meta("rng_word_pos", rng.get_word_pos());
    ckpt.save(&checkpoint_path(&opts.out, iteration))?;
    ckpt.save(&last_path(&opts.out))?;
    Ok(())
}

pub fn train_expert(task: &'static dyn Task, config: &ExpertConfig, opts: &ExpertOptions) -> Result<PathBuf> {
    let spec = task.spec();
    std::fs::create_dir_all(&opts.out).with_context(|| format!("creating {}", opts.out.display()))?;
    let _lock = RunLock::acquire(&opts.out)?;
    let last = last_path(&opts.out);
    let metrics_path = opts.out.join("metrics.csv");
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let (mut agent, mut iteration, mut env_steps, mut wall_before) = if opts.resume && last.exists() {
        let ckpt = Checkpoint::load(&last)?;
        let shown = last.display().to_string();
        let agent = Agent::read_from(&ckpt, spec.obs_dim, spec.act_dim, DType::F32, &shown)?;
        let num =
            |k: &str| -> Result<f64> { Ok(ckpt.meta(k).with_context(|| format!("{shown}: no {k}"))?.parse::<f64>()?) };
        rng.set_word_pos(ckpt.meta("rng_word_pos").unwrap_or("0").parse::<u128>()?);
        (agent, num("iteration")? as usize, num("env_steps")? as usize, num("wall_s")?)
    } else {
        let agent = Agent::new(spec.obs_dim, spec.act_dim, config.agent.clone(), DType::F32, &mut rng)?;
        std::fs::write(&metrics_path, format!("{METRICS_HEADER}\n"))?;
        (agent, 0, 0, 0.0)
    };
    if opts.resume {
        truncate_metrics(&metrics_path, iteration, METRICS_HEADER)?;
    }
    let total = opts.total_steps.unwrap_or(config.total_steps);
    // Episodes restart on resume; a fresh seed per start keeps them from repeating.
    let mut sampler =
        Sampler::new(task, config.n_envs, opts.workers, opts.seed.wrapping_mul(7919).wrapping_add(iteration as u64))?;
    let mut metrics = std::fs::OpenOptions::new().append(true).open(&metrics_path)?;
    let bar = progress_bar(opts.progress, total.div_ceil(config.batch) as u64, iteration as u64);
    let start = Instant::now();
    while env_steps < total {
        let rollout = sampler.collect(&agent.policy_weights()?, &agent.obs_norm, config.batch)?;
        let stats = agent.update(&rollout, &rollout.rewards, &mut rng)?;
        iteration += 1;
        env_steps += rollout.len();
        let wall = wall_before + start.elapsed().as_secs_f64();
        let mean_return = rollout.mean_episode_return().unwrap_or(f64::NAN);
        writeln!(
            metrics,
            "{iteration},{env_steps},{wall:.3},{mean_return:.3},{},{:.6},{:.4},{:.4}",
            rollout.episodes.len(),
            stats.trpo.kl,
            stats.trpo.entropy,
            stats.value_loss
        )?;
        bar.set_message(format!("return {mean_return:.1}"));
        bar.inc(1);
        let stop = stop_requested();
        if iteration % config.checkpoint_every == 0 || env_steps >= total || stop.is_some() {
            metrics.flush()?;
            save(&agent, task, opts, iteration, env_steps, wall, &rng)?;
        }
        if let Some(signal) = stop {
            bar.finish_and_clear();
            return Err(RunError::Stopped { signal, iteration }.into());
        }
    }
    wall_before += start.elapsed().as_secs_f64();
    bar.finish_with_message(format!("done in {wall_before:.0} s"));
    Ok(last)
}
