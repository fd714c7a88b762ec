//! The GAIL / BGAIL trainer: Algorithm 1 of the paper.
//!
//! Each iteration:
//! 1. sample trajectories with the current policy (line 3);
//! 2. update the policy by TRPO on the predictive cost (1/K) Σ_k log D_k (line 4, eq. 22);
//! 3. move the discriminator particles towards their posterior by `updates` SVGD steps on the
//!    gradient of eq. 19 or its surrogate eq. 17 (lines 6–11).
//!
//! K = 1 is GAIL: the kernel is constant and SVGD reduces to gradient ascent. Checkpoints hold
//! everything the loop carries (networks, normalisers, optimiser states, generator positions
//! and every env's state), so a resumed run ends bit-identical to an uninterrupted one.
//!
//! The SVGD steps of iteration i need only rollout i and the particles that scored it; rollout
//! i + 1 needs only the policy after update i (Algorithm 1 orders them, but neither needs the
//! other: docs/algorithms.md). So the SVGD steps run on their own
//! thread beside the policy step *and* the next iteration's rollout, which the main thread
//! collects ahead as soon as the policy is updated. Each part draws from its own random stream,
//! so the overlap changes no result (tested bit for bit).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Result, bail};
use candle_core::DType;
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::demos::Demonstrations;
use super::discriminator::{DiscConfig, DiscStats, Discriminator, Likelihood, Pairs};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::envs::Task;
use crate::rl::rollout::SamplerState;
use crate::rl::{Agent, AgentConfig, Rollout, Sampler};
use crate::run::{Record, RunDir, drive, last_path};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// Bayesian GAIL: K discriminator particles by SVGD, policy on the predictive cost.
    Bgail,
    /// "Tuned" GAIL: BGAIL's settings with K = 1.
    Gail,
    /// GAIL as first released: constant log-std, one discriminator step, expert pairs
    /// sub-sampled every 20 steps, 50 000 pairs per iteration.
    GailVanilla,
    /// Behaviour cloning: maximum likelihood of the expert's actions.
    Bc,
    /// Off-policy BGAIL: a SAC generator on the predictive reward of K particles.
    BgailSac,
    /// Off-policy GAIL (DAC-like): the same with K = 1.
    GailSac,
    /// SAC on the env's reward (`zoo expert --algo sac`), which the off-policy loop also runs.
    #[value(skip)]
    ExpertSac,
}

impl Algo {
    pub fn name(self) -> &'static str {
        match self {
            Algo::Bgail => "bgail",
            Algo::Gail => "gail",
            Algo::GailVanilla => "gail-vanilla",
            Algo::Bc => "bc",
            Algo::BgailSac => "bgail-sac",
            Algo::GailSac => "gail-sac",
            Algo::ExpertSac => "expert-sac",
        }
    }

    /// Whether the generator is SAC, trained off-policy from a replay buffer.
    pub fn is_off_policy(self) -> bool {
        matches!(self, Algo::BgailSac | Algo::GailSac | Algo::ExpertSac)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImitationConfig {
    pub algo: Algo,
    pub agent: AgentConfig,
    pub disc: DiscConfig,
    /// Agent pairs per iteration.
    pub batch: usize,
    pub n_envs: usize,
    pub iterations: usize,
    /// Keep every n-th expert pair (vanilla GAIL uses 20).
    pub expert_subsample: usize,
    pub checkpoint_every: usize,
    /// Train the policy on the env's true reward instead of the predictive cost (the
    /// discriminator still trains beside it). A diagnostic: what these generator settings
    /// reach with the best possible cost, an upper bound for imitating with them.
    #[serde(default)]
    pub true_reward: bool,
    /// The experiment the run belongs to (absent in configs written before Table 1's protocol
    /// existed: Figure 2's).
    #[serde(default)]
    pub protocol: crate::preset::Protocol,
}

pub const METRICS_HEADER: &str = "iteration,env_steps,wall_s,mean_return,disc_loss,mean_kl,entropy,cost_disagreement,\
episodes,expert_accuracy,agent_accuracy,eval_return";

/// Deterministic episodes run at each checkpoint for the `eval_return` column (a learning curve
/// free of the exploration noise in `mean_return`).
pub const CURVE_EPISODES: usize = 5;

pub struct TrainOptions {
    pub seed: u64,
    pub out: PathBuf,
    pub resume: bool,
    /// Delete a run already in `out` and start again (without it, such a run is refused
    /// unless `resume`).
    pub overwrite: bool,
    /// Where the demonstrations came from, and how many of their trajectories are used: recorded
    /// in the checkpoints, so that a resume finds them again.
    pub demos_source: Option<(PathBuf, Option<usize>)>,
    pub workers: usize,
    pub progress: bool,
    /// Stop after this iteration even if the run is longer (for tests of resuming).
    pub stop_after: Option<usize>,
    /// On resume, lengthen the run to this many iterations, so a finished run goes on.
    pub extend_to: Option<usize>,
}

/// Expert pairs as the discriminator sees them, with their trajectories.
struct ExpertData {
    obs: Vec<f64>,
    actions: Vec<f64>,
    trajectories: Vec<Vec<usize>>,
    /// Mean length of the demonstrated episodes, in env steps: the length eq. 19 weighs the
    /// agent's pieces of episodes to.
    mean_length: f64,
}

impl ExpertData {
    fn new(demos: &Demonstrations, subsample: usize) -> Self {
        let (mut obs, mut actions, mut trajectories) = (Vec::new(), Vec::new(), Vec::new());
        for range in demos.trajectories() {
            let mut traj = Vec::new();
            for i in range.step_by(subsample.max(1)) {
                traj.push(obs.len() / demos.obs_dim);
                obs.extend_from_slice(&demos.obs[i * demos.obs_dim..(i + 1) * demos.obs_dim]);
                actions.extend_from_slice(&demos.actions[i * demos.act_dim..(i + 1) * demos.act_dim]);
            }
            trajectories.push(traj);
        }
        let episodes = demos.trajectories();
        let mean_length = episodes.iter().map(|r| r.len()).sum::<usize>() as f64 / episodes.len().max(1) as f64;
        Self { obs, actions, trajectories, mean_length }
    }

    /// About `n` expert pairs for one discriminator step: uniformly drawn pairs for the
    /// surrogate likelihood, or whole trajectories (drawn without replacement until `n` pairs
    /// are reached) for eq. 19, which needs trajectory sums. Returns (obs, actions, segments).
    fn draw(
        &self,
        n: usize,
        likelihood: Likelihood,
        obs_dim: usize,
        act_dim: usize,
        rng: &mut impl Rng,
    ) -> (Vec<f64>, Vec<f64>, Vec<Vec<usize>>) {
        let picked: Vec<Vec<usize>> = match likelihood {
            Likelihood::Surrogate => {
                let all: Vec<usize> = self.trajectories.iter().flatten().copied().collect();
                vec![sample(rng, all.len(), n.min(all.len())).into_iter().map(|i| all[i]).collect()]
            }
            Likelihood::LogSumExp => {
                let order = sample(rng, self.trajectories.len(), self.trajectories.len());
                let mut chosen = Vec::new();
                let mut total = 0;
                for t in order {
                    if total >= n {
                        break;
                    }
                    total += self.trajectories[t].len();
                    chosen.push(self.trajectories[t].clone());
                }
                chosen
            }
        };
        let (mut obs, mut actions, mut segments) = (Vec::new(), Vec::new(), Vec::new());
        for traj in picked {
            let start = obs.len() / obs_dim;
            segments.push((start..start + traj.len()).collect());
            for i in traj {
                obs.extend_from_slice(&self.obs[i * obs_dim..(i + 1) * obs_dim]);
                actions.extend_from_slice(&self.actions[i * act_dim..(i + 1) * act_dim]);
            }
        }
        (obs, actions, segments)
    }
}

/// Wall seconds of each phase of an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseTimes {
    /// Collecting this iteration's rollout, where it was not collected ahead (0 when it was).
    pub rollout: f64,
    pub cost: f64,
    /// The policy step, with the SVGD steps running beside it.
    pub policy: f64,
    /// Collecting the next iteration's rollout ahead, after the policy step, with the SVGD
    /// steps still running beside it.
    pub lookahead: f64,
    /// The SVGD steps on their own thread.
    pub discriminator: f64,
}

/// What one iteration measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IterationStats {
    pub times: PhaseTimes,
    pub mean_return: f64,
    pub episodes: usize,
    pub disc: DiscStats,
    pub kl: f64,
    pub entropy: f64,
    pub cost_disagreement: f64,
}

/// The state of a training run between iterations.
pub struct Trainer {
    pub task: &'static dyn Task,
    pub config: ImitationConfig,
    pub agent: Agent,
    pub disc: Discriminator,
    sampler: Sampler,
    /// Draws for the policy step (value-fitting minibatches).
    rng: ChaCha8Rng,
    /// Draws for the discriminator steps (expert pairs); separate so that the two steps can
    /// run at once and still be reproducible.
    disc_rng: ChaCha8Rng,
    expert: ExpertData,
    pub iteration: usize,
    pub env_steps: usize,
    pub wall_s: f64,
    seed: u64,
    last_rollout: Option<Rollout>,
    /// When to collect the next rollout beside the SVGD steps. Every choice gives the same
    /// results; only the time differs.
    pub lookahead: Lookahead,
    /// Whether the latest SVGD steps outlasted the policy step.
    svgd_outlasts_policy: bool,
    /// The next iteration's rollout, collected ahead, with the sampler's state from before it
    /// (which a checkpoint records, so that a resumed run collects the same rollout again).
    ahead: Option<(Rollout, SamplerState)>,
    /// sha256 of the demonstrations' content: a resume refuses other ones.
    demos_sha256: String,
    /// Where they came from (recorded in checkpoints, so that a resume finds them).
    pub demos_source: Option<(PathBuf, Option<usize>)>,
}

/// When the trainer collects the next rollout ahead, beside the SVGD steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lookahead {
    /// Serially, at the start of each iteration, on every env worker.
    Never,
    Always,
    /// When the latest SVGD steps outlasted the policy step (the default). Only then does it pay:
    /// the main thread would otherwise wait for them. When they finish first, the next rollout
    /// is better collected on every env worker at the start of the next iteration.
    WhenSvgdIsLonger,
}

/// Clears its flag when dropped, however the scope that holds it ends.
struct ClearOnDrop<'a>(&'a AtomicBool);

impl Drop for ClearOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(false, Ordering::Release);
    }
}

impl Trainer {
    pub fn new(
        task: &'static dyn Task,
        demos: &Demonstrations,
        config: ImitationConfig,
        seed: u64,
        workers: usize,
    ) -> Result<Self> {
        let spec = task.spec();
        if demos.env != spec.id {
            bail!(
                "the demonstrations are of {}, but training is on {}; pass --demos for {}",
                demos.env,
                spec.id,
                spec.id
            );
        }
        if demos.is_empty() {
            bail!("the demonstrations hold no pairs");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let agent = Agent::new(spec.obs_dim, spec.act_dim, config.agent.clone(), DType::F32, &mut rng)?;
        let disc = Discriminator::new(spec.obs_dim, spec.act_dim, config.disc.clone(), DType::F32, &mut rng)?;
        let sampler = Sampler::new(task, config.n_envs, workers, seed)?;
        let expert = ExpertData::new(demos, config.expert_subsample);
        let disc_rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd15c_0000_0000_0000);
        let svgd_outlasts_policy = config.disc.particles > 1;
        Ok(Self {
            disc_rng,
            task,
            config,
            agent,
            disc,
            sampler,
            rng,
            expert,
            iteration: 0,
            env_steps: 0,
            wall_s: 0.0,
            seed,
            last_rollout: None,
            lookahead: Lookahead::WhenSvgdIsLonger,
            svgd_outlasts_policy,
            ahead: None,
            demos_sha256: demos.content_sha256(),
            demos_source: None,
        })
    }

    /// One iteration of Algorithm 1.
    pub fn iterate(&mut self) -> Result<IterationStats> {
        let spec = self.task.spec();
        let clock = Instant::now();
        let mut times = PhaseTimes::default();
        let rollout: Rollout = match self.ahead.take() {
            Some((rollout, _)) => rollout,
            None => self.sampler.collect(&self.agent.policy_weights()?, &self.agent.obs_norm, self.config.batch)?,
        };
        times.rollout = clock.elapsed().as_secs_f64();

        // Line 4: the policy step on the predictive cost of the current particles.
        let cost = self.disc.predictive_cost(&rollout.obs, &rollout.applied_actions)?;
        times.cost = clock.elapsed().as_secs_f64() - times.rollout;

        // Lines 6–11: SVGD steps of the particles on this iteration's agent pairs. They need
        // only the rollout and the particles that scored it, so they run beside the policy step
        // and the next rollout.
        let n = rollout.len();
        let segments = rollout.segments();
        let look_ahead = self.iteration + 1 < self.config.iterations
            && match self.lookahead {
                Lookahead::Never => false,
                Lookahead::Always => true,
                Lookahead::WhenSvgdIsLonger => self.svgd_outlasts_policy,
            };
        let (agent, rng, sampler) = (&mut self.agent, &mut self.rng, &mut self.sampler);
        let (disc, disc_rng, expert, config) = (&mut self.disc, &mut self.disc_rng, &self.expert, &self.config);
        // Set while the SVGD thread runs, so that the next rollout leaves it its core until then.
        let svgd_busy = Arc::new(AtomicBool::new(true));
        let (update, ahead, disc_result) = std::thread::scope(|scope| {
            let svgd = scope.spawn(|| -> Result<(DiscStats, f64)> {
                let _done = ClearOnDrop(&svgd_busy);
                let start = Instant::now();
                let agent_pairs = Pairs {
                    obs: &rollout.obs,
                    actions: &rollout.applied_actions,
                    segments: &segments,
                    piece_length: Some(expert.mean_length),
                };
                let mut stats = DiscStats::default();
                for step in 0..config.disc.updates {
                    let (eo, ea, es) = expert.draw(n, config.disc.likelihood, spec.obs_dim, spec.act_dim, disc_rng);
                    if step == 0 {
                        disc.update_norm(&rollout.obs, &rollout.applied_actions);
                        disc.update_norm(&eo, &ea);
                    }
                    stats = disc.svgd_step(&agent_pairs, &Pairs::new(&eo, &ea, &es))?;
                }
                Ok((stats, start.elapsed().as_secs_f64()))
            });
            let reward = if config.true_reward { rollout.rewards.clone() } else { cost.reward() };
            let policy_start = Instant::now();
            let update = agent.update(&rollout, &reward, rng);
            let policy_s = policy_start.elapsed().as_secs_f64();
            // Line 3 of the next iteration, with the updated policy.
            let ahead = match (&update, look_ahead) {
                (Ok(_), true) => Some((|| -> Result<(Rollout, SamplerState)> {
                    let before = sampler.state();
                    // While the SVGD thread has a core, the envs step on this one alone.
                    sampler.vec_env.solo_while(Some(svgd_busy.clone()));
                    let next = sampler.collect(&agent.policy_weights()?, &agent.obs_norm, config.batch);
                    sampler.vec_env.solo_while(None);
                    Ok((next?, before))
                })()),
                _ => None,
            };
            let lookahead_s = policy_start.elapsed().as_secs_f64() - policy_s;
            ((update, policy_s, lookahead_s), ahead, svgd.join().expect("the SVGD thread panicked"))
        });
        let (update, policy_s, lookahead_s) = update;
        let update = update?;
        self.ahead = ahead.transpose()?;
        let (disc, disc_s) = disc_result?;
        times.policy = policy_s;
        times.lookahead = lookahead_s;
        times.discriminator = disc_s;
        self.svgd_outlasts_policy = disc_s > policy_s;
        self.iteration += 1;
        self.env_steps += n;
        let stats = IterationStats {
            times,
            mean_return: rollout.mean_episode_return().unwrap_or(f64::NAN),
            episodes: rollout.episodes.len(),
            disc,
            kl: update.trpo.kl,
            entropy: update.trpo.entropy,
            cost_disagreement: cost.mean_std(),
        };
        self.last_rollout = Some(rollout);
        Ok(stats)
    }

    /// Mean true return of the deterministic policy over `episodes` episodes, from fixed seeds
    /// (so that every evaluation of a run sees the same starts).
    pub fn evaluate(&self, episodes: usize) -> Result<f64> {
        let actor =
            crate::eval::PolicyActor { policy: self.agent.policy_weights()?, norm: self.agent.obs_norm.clone() };
        let r = crate::eval::evaluate(self.task, &actor, episodes, 1_000_000, false, 1).map_err(anyhow::Error::msg)?;
        Ok(r.mean)
    }

    /// Where the sampler stands before the rollout the next iteration uses (a rollout collected
    /// ahead, if one is pending, started there).
    pub fn next_rollout_start(&self) -> SamplerState {
        match &self.ahead {
            Some((_, before)) => before.clone(),
            None => self.sampler.state(),
        }
    }

    /// The rollout of the latest iteration.
    pub fn last_rollout(&self) -> Option<&Rollout> {
        self.last_rollout.as_ref()
    }

    /// Everything needed to continue exactly where this run stands.
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        let mut ckpt = Checkpoint::new(self.task.spec().id, self.config.algo.name());
        self.agent.write_to(&mut ckpt)?;
        self.disc.write_to(&mut ckpt)?;
        // The sampler as it stood after this iteration: before a rollout collected ahead.
        match &self.ahead {
            Some((_, before)) => before.write_to(&mut ckpt),
            None => self.sampler.state().write_to(&mut ckpt),
        }
        ckpt.set_meta("config", serde_json::to_string(&self.config)?);
        ckpt.set_meta("particles", self.config.disc.particles);
        ckpt.set_meta("iteration", self.iteration);
        ckpt.set_meta("env_steps", self.env_steps);
        ckpt.set_meta("seed", self.seed);
        ckpt.set_meta("wall_s", self.wall_s);
        ckpt.set_meta("rng_word_pos", self.rng.get_word_pos());
        ckpt.set_meta("disc_rng_word_pos", self.disc_rng.get_word_pos());
        ckpt.set_meta("demos_sha256", &self.demos_sha256);
        if let Some((path, trajectories)) = &self.demos_source {
            ckpt.set_meta("demos", path.display());
            if let Some(n) = trajectories {
                ckpt.set_meta("demos_trajectories", n);
            }
        }
        Ok(ckpt)
    }

    /// Continues a run from its checkpoint; the demonstrations must be the ones it used.
    pub fn resume(ckpt: &Checkpoint, path: &str, demos: &Demonstrations, workers: usize) -> Result<Self> {
        let mismatch = |reason: String| CheckpointError::Mismatch { path: path.into(), reason };
        let meta = |k: &str| ckpt.meta(k).ok_or_else(|| mismatch(format!("no {k} in its metadata")));
        let config: ImitationConfig =
            serde_json::from_str(meta("config")?).map_err(|e| mismatch(format!("config: {e}")))?;
        let task = crate::envs::task_by_name(meta("env")?)?;
        let seed: u64 = meta("seed")?.parse()?;
        let mut t = Self::new(task, demos, config, seed, workers)?;
        let spec = task.spec();
        t.agent = Agent::read_from(ckpt, spec.obs_dim, spec.act_dim, DType::F32, path)?;

        t.disc = Discriminator::read_from(
            ckpt,
            path,
            t.config.disc.clone(),
            (spec.obs_dim, spec.act_dim),
            DType::F32,
            true,
        )?;

        if let Some(trained_on) = ckpt.meta("demos_sha256")
            && trained_on != t.demos_sha256
        {
            bail!(
                "{path} was trained on other demonstrations (sha256 {trained_on}) than these ({}); pass the --demos \
                 and --trajectories it was trained with{}",
                t.demos_sha256,
                ckpt.meta("demos").map(|d| format!(" (it records --demos {d})")).unwrap_or_default()
            );
        }
        t.sampler.read_state(ckpt, path)?;
        t.demos_source = ckpt
            .meta("demos")
            .map(|d| (PathBuf::from(d), ckpt.meta("demos_trajectories").and_then(|n| n.parse().ok())));
        t.rng.set_word_pos(meta("rng_word_pos")?.parse()?);
        t.disc_rng.set_word_pos(meta("disc_rng_word_pos")?.parse()?);
        t.iteration = meta("iteration")?.parse()?;
        t.env_steps = meta("env_steps")?.parse()?;
        t.wall_s = meta("wall_s")?.parse()?;
        Ok(t)
    }
}

impl crate::run::Training for Trainer {
    type Stats = IterationStats;
    const METRICS_HEADER: &'static str = METRICS_HEADER;

    fn iteration(&self) -> usize {
        self.iteration
    }

    fn planned_iterations(&self) -> usize {
        self.config.iterations
    }

    fn finished(&self) -> bool {
        self.iteration >= self.config.iterations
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

    fn iterate(&mut self) -> Result<IterationStats> {
        Trainer::iterate(self)
    }

    fn record(&mut self, s: &IterationStats, checkpointing: bool) -> Result<Record> {
        let eval_return = if checkpointing { self.evaluate(CURVE_EPISODES)? } else { f64::NAN };
        let row = format!(
            "{},{},{:.3},{:.3},{:.5},{:.6},{:.4},{:.5},{},{:.4},{:.4},{:.3}",
            self.iteration,
            self.env_steps,
            self.wall_s,
            s.mean_return,
            s.disc.loss,
            s.kl,
            s.entropy,
            s.cost_disagreement,
            s.episodes,
            s.disc.expert_accuracy,
            s.disc.agent_accuracy,
            eval_return
        );
        let checkpoint_meta = if checkpointing { vec![("eval_return", eval_return.to_string())] } else { vec![] };
        Ok(Record { row, message: format!("return {:.1}", s.mean_return), checkpoint_meta })
    }

    fn checkpoint(&self) -> Result<Checkpoint> {
        Trainer::checkpoint(self)
    }

    fn config_text(&self) -> String {
        serde_json::to_string_pretty(&self.config).unwrap_or_default()
    }
}

/// Runs (or resumes) a training into `opts.out`: `metrics.csv`, `ckpt-<iter>.safetensors` and
/// `last.safetensors`. The folder is locked for the run's life ([`RunDir`]); a stop signal
/// ends it after the current iteration with its checkpoint written ([`crate::run::RunError::Stopped`]).
pub fn train(
    task: &'static dyn Task,
    demos: &Demonstrations,
    config: ImitationConfig,
    opts: &TrainOptions,
) -> Result<PathBuf> {
    let dir = RunDir::open(&opts.out, opts.resume, opts.overwrite)?;
    train_in(dir, task, demos, config, opts)
}

/// [`train`] in a run folder already opened (the command line opens it before it loads the
/// demonstrations, so that a second writer is refused at once).
pub fn train_in(
    dir: RunDir,
    task: &'static dyn Task,
    demos: &Demonstrations,
    config: ImitationConfig,
    opts: &TrainOptions,
) -> Result<PathBuf> {
    let last = last_path(&dir.path);
    let built = if dir.resuming {
        Checkpoint::load(&last).map_err(anyhow::Error::from).and_then(|ckpt| {
            let mut t = Trainer::resume(&ckpt, &last.display().to_string(), demos, opts.workers)?;
            if let Some(n) = opts.extend_to {
                if n < t.iteration {
                    bail!(
                        "{} is at iteration {}; it cannot be shortened to {n} (pass --iters {} or more)",
                        last.display(),
                        t.iteration,
                        t.iteration
                    );
                }
                t.config.iterations = n;
            }
            Ok(t)
        })
    } else {
        Trainer::new(task, demos, config, opts.seed, opts.workers)
    };
    let mut trainer = match built {
        Ok(t) => t,
        Err(e) => {
            dir.abandon();
            return Err(e);
        }
    };
    if opts.demos_source.is_some() {
        trainer.demos_source = opts.demos_source.clone();
    }
    drive(&mut trainer, &dir, opts.progress, opts.stop_after)?;
    Ok(last)
}
