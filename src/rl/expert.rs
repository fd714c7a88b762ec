//! Training an expert by TRPO on the true reward (`zoo expert`), checkpointing as it goes. It
//! runs in [`crate::run::drive`], the loop the imitation trainer runs in, so the two share one
//! lock order, one stop and one resume: a resumed expert ends bit-identical to an uninterrupted
//! one, its envs and random streams included.

use std::path::PathBuf;

use anyhow::{Context, Result};
use candle_core::DType;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Agent, AgentConfig, Rollout, Sampler, UpdateStats};
use crate::checkpoint::Checkpoint;
use crate::envs::Task;
use crate::run::{Record, RunDir, Training, drive, last_path};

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
    /// The run's seed; on resume, refused if it is not the run's (0 where not given).
    pub seed: Option<u64>,
    pub out: PathBuf,
    pub resume: bool,
    /// Delete a run already in `out` and start again.
    pub overwrite: bool,
    /// Overrides the preset's step budget.
    pub total_steps: Option<usize>,
    pub workers: usize,
    pub progress: bool,
}

/// An expert's training between iterations.
pub struct ExpertRun {
    task: &'static dyn Task,
    config: ExpertConfig,
    agent: Agent,
    sampler: Sampler,
    /// Draws for the policy step (value-fitting minibatches).
    rng: ChaCha8Rng,
    seed: u64,
    /// Env steps to train for.
    total_steps: usize,
    iteration: usize,
    env_steps: usize,
    wall_s: f64,
}

/// The sampler's seed. (Checkpoints written before the sampler's state was kept restarted their
/// episodes on resume, from this seed moved on by the iteration.)
fn sampler_seed(seed: u64, iteration: usize) -> u64 {
    seed.wrapping_mul(7919).wrapping_add(iteration as u64)
}

impl ExpertRun {
    pub fn new(
        task: &'static dyn Task,
        config: ExpertConfig,
        seed: u64,
        total_steps: usize,
        workers: usize,
    ) -> Result<Self> {
        let spec = task.spec();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let agent = Agent::new(spec.obs_dim, spec.act_dim, config.agent.clone(), DType::F32, &mut rng)?;
        let sampler = Sampler::new(task, config.n_envs, workers, sampler_seed(seed, 0))?;
        Ok(Self { task, config, agent, sampler, rng, seed, total_steps, iteration: 0, env_steps: 0, wall_s: 0.0 })
    }

    /// Continues from a checkpoint written by [`Training::checkpoint`].
    pub fn resume(
        task: &'static dyn Task,
        config: ExpertConfig,
        ckpt: &Checkpoint,
        shown: &str,
        total_steps: usize,
        workers: usize,
    ) -> Result<Self> {
        let spec = task.spec();
        anyhow::ensure!(
            ckpt.meta("env") == Some(spec.id),
            "{shown} is a checkpoint of {}, not of {}",
            ckpt.meta("env").unwrap_or("no env"),
            spec.id
        );
        let num =
            |k: &str| -> Result<f64> { Ok(ckpt.meta(k).with_context(|| format!("{shown}: no {k}"))?.parse::<f64>()?) };
        let seed: u64 = ckpt.meta("seed").with_context(|| format!("{shown}: no seed"))?.parse()?;
        let mut run = Self::new(task, config, seed, total_steps, workers)?;
        run.agent = Agent::read_from(ckpt, spec.obs_dim, spec.act_dim, DType::F32, shown)?;
        run.rng.set_word_pos(ckpt.meta("rng_word_pos").unwrap_or("0").parse::<u128>()?);
        run.iteration = num("iteration")? as usize;
        run.env_steps = num("env_steps")? as usize;
        run.wall_s = num("wall_s")?;
        if ckpt.meta("sampler_rng_word_pos").is_some() {
            run.sampler.read_state(ckpt, shown)?;
        } else {
            run.sampler = Sampler::new(task, run.config.n_envs, workers, sampler_seed(seed, run.iteration))?;
        }
        Ok(run)
    }
}

impl Training for ExpertRun {
    type Stats = (Rollout, UpdateStats);
    const METRICS_HEADER: &'static str = METRICS_HEADER;

    fn iteration(&self) -> usize {
        self.iteration
    }

    fn planned_iterations(&self) -> usize {
        self.total_steps.div_ceil(self.config.batch)
    }

    fn finished(&self) -> bool {
        self.env_steps >= self.total_steps
    }

    fn checkpoint_due(&self) -> bool {
        self.iteration.is_multiple_of(self.config.checkpoint_every)
    }

    fn wall_s(&self) -> f64 {
        self.wall_s
    }

    fn set_wall_s(&mut self, wall_s: f64) {
        self.wall_s = wall_s;
    }

    fn iterate(&mut self) -> Result<Self::Stats> {
        let rollout = self.sampler.collect(&self.agent.policy_weights()?, &self.agent.obs_norm, self.config.batch)?;
        let stats = self.agent.update(&rollout, &rollout.rewards, &mut self.rng)?;
        self.iteration += 1;
        self.env_steps += rollout.len();
        Ok((rollout, stats))
    }

    fn record(&mut self, (rollout, stats): &Self::Stats, _checkpointing: bool) -> Result<Record> {
        let mean_return = rollout.mean_episode_return().unwrap_or(f64::NAN);
        let row = format!(
            "{},{},{:.3},{mean_return:.3},{},{:.6},{:.4},{:.4}",
            self.iteration,
            self.env_steps,
            self.wall_s,
            rollout.episodes.len(),
            stats.trpo.kl,
            stats.trpo.entropy,
            stats.value_loss
        );
        Ok(Record { row, message: format!("return {mean_return:.1}"), checkpoint_meta: Vec::new() })
    }

    fn checkpoint(&self) -> Result<Checkpoint> {
        let mut ckpt = Checkpoint::new(self.task.spec().id, "expert");
        self.agent.write_to(&mut ckpt)?;
        self.sampler.state().write_to(&mut ckpt);
        ckpt.set_meta("iteration", self.iteration);
        ckpt.set_meta("env_steps", self.env_steps);
        ckpt.set_meta("seed", self.seed);
        ckpt.set_meta("wall_s", self.wall_s);
        ckpt.set_meta("rng_word_pos", self.rng.get_word_pos());
        Ok(ckpt)
    }

    fn config_text(&self) -> String {
        format!(
            "{}\ntotal_steps = {}, batch = {}, n_envs = {}, checkpoint_every = {}",
            serde_json::to_string_pretty(&self.config.agent).unwrap_or_default(),
            self.total_steps,
            self.config.batch,
            self.config.n_envs,
            self.config.checkpoint_every
        )
    }
}

/// Trains (or resumes) an expert into `opts.out`, as [`crate::imitation::trainer::train`] does
/// an imitator.
pub fn train_expert(task: &'static dyn Task, config: &ExpertConfig, opts: &ExpertOptions) -> Result<PathBuf> {
    let dir = RunDir::open(&opts.out, opts.resume, opts.overwrite)?;
    let last = last_path(&dir.path);
    let total = opts.total_steps.unwrap_or(config.total_steps);
    let built = if dir.resuming {
        Checkpoint::load(&last).map_err(anyhow::Error::from).and_then(|ckpt| {
            let run = ExpertRun::resume(task, config.clone(), &ckpt, &last.display().to_string(), total, opts.workers)?;
            if let Some(seed) = opts.seed.filter(|s| *s != run.seed) {
                anyhow::bail!(
                    "--seed {seed} contradicts the run in {}, which is seed {}; a resumed run keeps its own settings: \
                     drop --seed, or start a new run (another --out, or --overwrite to delete this one)",
                    dir.path.display(),
                    run.seed
                );
            }
            Ok(run)
        })
    } else {
        ExpertRun::new(task, config.clone(), opts.seed.unwrap_or(0), total, opts.workers)
    };
    let mut run = match built {
        Ok(run) => run,
        Err(e) => {
            dir.abandon();
            return Err(e);
        }
    };
    drive(&mut run, &dir, opts.progress, None)?;
    Ok(last)
}
