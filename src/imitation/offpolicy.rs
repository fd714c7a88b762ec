//! Off-policy BGAIL: a SAC generator trained from a replay buffer on the predictive reward of
//! the same K discriminator particles as on-policy BGAIL, moved by the same SVGD steps on
//! minibatches (the agent's from the replay buffer, the expert's from the demonstrations).
//! K = 1 is a DAC-like GAIL (`gail-sac`); K = 5 is `bgail-sac`. The same loop, with the env's
//! reward and no particles, is `zoo expert --algo sac`.
//!
//! Each env step:
//! 1. act: uniformly at random until `learning_starts`, then a sample of the actor;
//! 2. store the transition. With absorbing states (Kostrikov et al. 2019, DAC), observations
//!    carry an indicator, and a termination leads to an absorbing state s_a = (0, …, 0, 1) that
//!    loops to itself: (s, a) → s_a, then (s_a, 0) → s_a, both bootstrapped, s_a's value taken at
//!    the zero action (`rl::sac::AbsorbingRows`). Its reward is the
//!    discriminator's, learned like any other, so neither falling nor surviving is rewarded by
//!    the sign of the reward alone (DAC's reward bias). A time-limit truncation bootstraps from
//!    the observation it stopped at, as any step;
//! 3. every `disc_every` steps, one SVGD step of the particles on `disc_batch` replay pairs
//!    against as many expert pairs (Algorithm 1, lines 6–11, on minibatches);
//! 4. `updates_per_step` SAC updates, each on a replay minibatch whose rewards the particles
//!    give afresh (eq. 22's predictive cost, or its logit form, below).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use candle_core::DType;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::demos::Demonstrations;
use super::discriminator::{DiscConfig, DiscStats, Discriminator, Pairs};
use super::trainer::{Algo, CURVE_EPISODES};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::envs::{Env, EnvSnapshot, MujocoEnv, Step, Task};
use crate::rl::replay::{ReplayBuffer, Transition};
use crate::rl::sac::{Sac, SacBatch, SacConfig, SacStats, to_env};
use crate::run::{Record, RunDir, Training, drive, last_path};

/// The reward the generator is trained on, from the particles' logits l_k (σ(l) is the
/// probability that a pair is the expert's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum RewardForm {
    /// The paper's: the negated predictive cost, −(1/K) Σ_k log D_k = (1/K) Σ_k softplus(l_k).
    /// Always positive: without absorbing states it rewards surviving.
    Cost,
    /// DAC's and AIRL's log D − log(1 − D), in the expert's probability: (1/K) Σ_k l_k.
    Logit,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffPolicyConfig {
    pub algo: Algo,
    pub sac: SacConfig,
    /// The particles (unused when `true_reward`).
    pub disc: DiscConfig,
    pub reward: RewardForm,
    /// Absorbing states at terminations (the imitator's); without them a termination stops
    /// bootstrapping (the true-reward learner's).
    pub absorbing: bool,
    /// Train on the env's reward with no particles: the SAC expert.
    pub true_reward: bool,
    pub total_steps: usize,
    /// Env steps per metrics row.
    pub steps_per_iteration: usize,
    /// Env steps between the deterministic evaluations of the learning curve.
    pub eval_every: usize,
    /// Iterations between kept checkpoints (`ckpt-<i>`); `last.safetensors` is written with
    /// each.
    pub checkpoint_every: usize,
    /// One SVGD step every this many env steps.
    pub disc_every: usize,
    /// Agent (and expert) pairs per SVGD step.
    pub disc_batch: usize,
}

pub const METRICS_HEADER: &str = "iteration,env_steps,wall_s,mean_return,disc_loss,critic_loss,actor_loss,alpha,\
entropy,cost_disagreement,episodes,expert_accuracy,agent_accuracy,eval_return";

/// The expert's pairs as the particles see them: [observation ⊕ indicator, action], with an
/// absorbing pair after each demonstrated episode that terminated.
struct ExpertPairs {
    obs: Vec<f64>,
    actions: Vec<f64>,
}

impl ExpertPairs {
    fn new(demos: &Demonstrations, absorbing: bool) -> Self {
        let (od, ad) = (demos.obs_dim, demos.act_dim);
        let (mut obs, mut actions) = (Vec::new(), Vec::new());
        for (e, range) in demos.trajectories().into_iter().enumerate() {
            for i in range {
                obs.extend(augment(&demos.obs[i * od..(i + 1) * od], absorbing));
                actions.extend_from_slice(&demos.actions[i * ad..(i + 1) * ad]);
            }
            let terminated = demos.episode_terminated.as_ref().is_some_and(|t| t[e]);
            if absorbing && terminated {
                obs.extend(absorbing_state(od));
                actions.extend(std::iter::repeat_n(0.0, ad));
            }
        }
        Self { obs, actions }
    }

    fn len(&self, width: usize) -> usize {
        self.obs.len() / width
    }
}

/// An observation with its absorbing indicator (0) appended, where absorbing states are used.
pub(super) fn augment(obs: &[f64], absorbing: bool) -> Vec<f64> {
    let mut v = obs.to_vec();
    if absorbing {
        v.push(0.0);
    }
    v
}

/// The absorbing state: zeros, indicator 1.
fn absorbing_state(obs_dim: usize) -> Vec<f64> {
    let mut v = vec![0.0; obs_dim + 1];
    v[obs_dim] = 1.0;
    v
}

/// The action of a step before `learning_starts`: uniform in the squashed space.
pub(super) fn warm_up_action(act_dim: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..act_dim).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// The acting RNG of a run of `seed` (the warm-up's actions, then the actor's noise).
pub(super) fn act_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ 0xac70_0000_0000_0000)
}

/// Pushes what one env step adds to the buffer: its transition, and with absorbing states a
/// termination's two (into the absorbing state, and its loop).
pub(super) fn store_step(
    buffer: &mut ReplayBuffer,
    absorbing: bool,
    obs: &[f64],
    action: &[f64],
    step: &Step,
    next: &[f64],
) -> Result<()> {
    if step.terminated && absorbing {
        let state = absorbing_state(obs.len() - 1);
        let zero = vec![0.0; action.len()];
        buffer.push(&Transition { obs, action, reward: step.reward, next_obs: &state, terminal: false })?;
        buffer.push(&Transition { obs: &state, action: &zero, reward: 0.0, next_obs: &state, terminal: false })
    } else {
        buffer.push(&Transition { obs, action, reward: step.reward, next_obs: next, terminal: step.terminated })
    }
}

/// What an iteration measured.
#[derive(Debug, Clone, Copy, Default)]
pub struct OffPolicyStats {
    pub mean_return: f64,
    pub episodes: usize,
    pub sac: SacStats,
    pub disc: DiscStats,
    pub cost_disagreement: f64,
}

pub struct OffPolicyTrainer {
    pub task: &'static dyn Task,
    pub config: OffPolicyConfig,
    pub sac: Sac,
    pub disc: Option<Discriminator>,
    env: MujocoEnv,
    episode_return: f64,
    episode_length: usize,
    buffer: ReplayBuffer,
    expert: Option<ExpertPairs>,
    /// Exploration: the random actions before learning starts, then the actor's noise.
    act_rng: ChaCha8Rng,
    /// SAC's minibatches and noise.
    pub sac_rng: ChaCha8Rng,
    /// The discriminator's minibatches.
    disc_rng: ChaCha8Rng,
    pub iteration: usize,
    pub env_steps: usize,
    pub wall_s: f64,
    seed: u64,
    low: Vec<f64>,
    high: Vec<f64>,
    demos_sha256: Option<String>,
    /// Where the demonstrations came from (recorded in checkpoints, so that a resume finds them).
    pub demos_source: Option<(PathBuf, Option<usize>)>,
    /// When set, every env step's MuJoCo state and env action are recorded here (for the
    /// physics reference of `zoo bench offpolicy`).
    pub trace: Option<Vec<(Vec<f64>, Vec<f64>)>>,
}

/// The replay buffer's file in a run folder.
pub fn replay_path(dir: &std::path::Path) -> PathBuf {
    dir.join("replay.bin")
}

impl OffPolicyTrainer {
    /// A fresh run; `demos` are needed unless the config trains on the true reward. With
    /// `replay`, the buffer is appended to that file (for resuming).
    pub fn new(
        task: &'static dyn Task,
        demos: Option<&Demonstrations>,
        config: OffPolicyConfig,
        seed: u64,
        replay: Option<&std::path::Path>,
    ) -> Result<Self> {
        let spec = task.spec();
        let width = spec.obs_dim + usize::from(config.absorbing);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sac = Sac::new(width, spec.act_dim, config.sac.clone(), &mut rng)?;
        let (disc, expert, demos_sha256) = if config.true_reward {
            (None, None, None)
        } else {
            let demos = demos.context("off-policy imitation needs demonstrations")?;
            if demos.env != spec.id {
                bail!("the demonstrations are of {}, but training is on {}", demos.env, spec.id);
            }
            let disc = Discriminator::new(width, spec.act_dim, config.disc.clone(), DType::F32, &mut rng)?;
            (Some(disc), Some(ExpertPairs::new(demos, config.absorbing)), Some(demos.content_sha256()))
        };
        let mut env = MujocoEnv::new(task)?;
        env.reset(Some(seed));
        let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
        let buffer = match replay {
            Some(path) => ReplayBuffer::with_file(width, spec.act_dim, config.sac.buffer, path)?,
            None => ReplayBuffer::new(width, spec.act_dim, config.sac.buffer),
        };
        Ok(Self {
            task,
            sac,
            disc,
            env,
            episode_return: 0.0,
            episode_length: 0,
            buffer,
            expert,
            act_rng: act_rng(seed),
            sac_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5ac0_0000_0000_0000),
            disc_rng: ChaCha8Rng::seed_from_u64(seed ^ 0xd15c_0000_0000_0000),
            iteration: 0,
            env_steps: 0,
            wall_s: 0.0,
            seed,
            low,
            high,
            demos_sha256,
            demos_source: None,
            trace: None,
            config,
        })
    }

    fn width(&self) -> usize {
        self.task.spec().obs_dim + usize::from(self.config.absorbing)
    }

    /// One env step and the updates that follow it; returns the return of an episode it ended.
    pub fn step(&mut self, stats: &mut OffPolicyStats) -> Result<Option<f64>> {
        let spec = self.task.spec();
        let obs = augment(self.env.obs(), self.config.absorbing);
        let action: Vec<f64> = if self.env_steps < self.config.sac.learning_starts {
            warm_up_action(spec.act_dim, &mut self.act_rng)
        } else {
            self.sac.act_sampled(&obs, &mut self.act_rng)?
        };
        let env_action = to_env(&action, &self.low, &self.high);
        if let Some(trace) = &mut self.trace {
            trace.push((self.env.snapshot().mujoco_state, env_action.clone()));
        }
        let step = self.env.step(&env_action)?;
        self.episode_return += step.reward;
        self.episode_length += 1;
        self.env_steps += 1;
        // Before any reset: the observation the step led to (the last of an episode that ended).
        let next = augment(self.env.obs(), self.config.absorbing);
        store_step(&mut self.buffer, self.config.absorbing, &obs, &action, &step, &next)?;
        let finished = if step.done() {
            let ret = self.episode_return;
            self.episode_return = 0.0;
            self.episode_length = 0;
            self.env.reset(None);
            Some(ret)
        } else {
            None
        };
        if self.env_steps >= self.config.sac.learning_starts {
            if self.disc.is_some() && self.env_steps.is_multiple_of(self.config.disc_every) {
                stats.disc = self.discriminator_step()?;
            }
            for _ in 0..self.config.sac.updates_per_step {
                let (batch, disagreement) = self.sac_batch()?;
                stats.sac = self.sac.update(&batch, &mut self.sac_rng)?;
                stats.cost_disagreement = disagreement;
            }
        }
        Ok(finished)
    }

    /// Env-space actions of squashed ones (what the particles compare with the expert's).
    fn env_actions(&self, squashed: &[f32]) -> Vec<f64> {
        let a: Vec<f64> = squashed.iter().map(|&v| f64::from(v)).collect();
        a.chunks(self.low.len()).flat_map(|row| to_env(row, &self.low, &self.high)).collect()
    }

    /// One SVGD step of the particles: replay pairs against expert pairs, both `disc_batch`.
    pub fn discriminator_step(&mut self) -> Result<DiscStats> {
        let (width, ad, n) = (self.width(), self.task.spec().act_dim, self.config.disc_batch);
        let drawn = self.buffer.sample(n, &mut self.disc_rng);
        let agent_obs: Vec<f64> = drawn.obs.iter().map(|&v| f64::from(v)).collect();
        let agent_actions = self.env_actions(&drawn.actions);
        let expert = self.expert.as_ref().expect("imitation has expert pairs");
        let (mut eo, mut ea) = (Vec::with_capacity(n * width), Vec::with_capacity(n * ad));
        for _ in 0..n {
            let i = self.disc_rng.random_range(0..expert.len(width));
            eo.extend_from_slice(&expert.obs[i * width..(i + 1) * width]);
            ea.extend_from_slice(&expert.actions[i * ad..(i + 1) * ad]);
        }
        let disc = self.disc.as_mut().expect("imitation has particles");
        disc.update_norm(&agent_obs, &agent_actions);
        disc.update_norm(&eo, &ea);
        let segments = [(0..n).collect::<Vec<_>>()];
        Ok(disc.svgd_step(&Pairs::new(&agent_obs, &agent_actions, &segments), &Pairs::new(&eo, &ea, &segments))?)
    }

    /// A replay minibatch with its rewards: the env's, or the particles' given afresh, with the
    /// mean spread of the particles' rewards.
    pub fn sac_batch(&mut self) -> Result<(SacBatch, f64)> {
        let drawn = self.buffer.sample(self.config.sac.batch, &mut self.sac_rng);
        let (rewards, disagreement) = match &self.disc {
            None => (drawn.rewards.clone(), 0.0),
            Some(disc) => {
                let obs: Vec<f64> = drawn.obs.iter().map(|&v| f64::from(v)).collect();
                let actions = self.env_actions(&drawn.actions);
                let r = predictive_reward(disc, &obs, &actions, self.config.reward)?;
                (r.0.iter().map(|&v| v as f32).collect(), r.1)
            }
        };
        let gamma = self.config.sac.gamma as f32;
        let discounts: Vec<f32> = drawn.terminal.iter().map(|t| gamma * (1.0 - t)).collect();
        let batch = SacBatch::new(&drawn.obs, &drawn.actions, &rewards, &drawn.next_obs, &discounts, drawn.rows)?;
        if !self.config.absorbing {
            return Ok((batch, disagreement));
        }
        // The indicator is each observation's last column.
        let width = self.width();
        let live = |obs: &[f32]| -> Vec<f32> { obs.chunks(width).map(|row| 1.0 - row[width - 1]).collect() };
        Ok((batch.with_absorbing(&live(&drawn.obs), &live(&drawn.next_obs))?, disagreement))
    }

    /// Mean true return of the deterministic (squashed-mean) actor over `episodes` fixed-seed
    /// episodes.
    pub fn evaluate(&self, episodes: usize) -> Result<f64> {
        let actor = crate::rl::sac::SquashedActor::from_sac(&self.sac, &self.low, &self.high, self.config.absorbing)?;
        let r = crate::eval::evaluate(self.task, &actor, episodes, 1_000_000, false, 1).map_err(anyhow::Error::msg)?;
        Ok(r.mean)
    }

    pub fn checkpoint(&self) -> Result<Checkpoint> {
        let mut ckpt = Checkpoint::new(self.task.spec().id, self.config.algo.name());
        self.sac.write_to(&mut ckpt)?;
        if let Some(disc) = &self.disc {
            disc.write_to(&mut ckpt)?;
        }
        let snap = self.env.snapshot();
        ckpt.insert_vec("env.mujoco_state", snap.mujoco_state.clone());
        ckpt.insert_vec("env.obs", snap.obs.clone());
        ckpt.insert_vec(
            "env.carry",
            vec![
                snap.position[0],
                snap.position[1],
                snap.elapsed as f64,
                self.episode_return,
                self.episode_length as f64,
            ],
        );
        ckpt.set_meta("env.rng", format!("{}:{}", hex(&snap.rng_seed), snap.rng_word_pos));
        ckpt.set_meta("config", serde_json::to_string(&self.config)?);
        ckpt.set_meta("particles", self.disc.as_ref().map_or(0, |d| d.k()));
        ckpt.set_meta("iteration", self.iteration);
        ckpt.set_meta("env_steps", self.env_steps);
        ckpt.set_meta("seed", self.seed);
        ckpt.set_meta("wall_s", self.wall_s);
        ckpt.set_meta("replay_pushed", self.buffer.pushed());
        // What a reader needs to turn the squashed action into the env's (docs/http.md).
        ckpt.set_meta("action_low", serde_json::to_string(&self.low)?);
        ckpt.set_meta("action_high", serde_json::to_string(&self.high)?);
        for (name, rng) in [("act_rng", &self.act_rng), ("sac_rng", &self.sac_rng), ("disc_rng", &self.disc_rng)] {
            ckpt.set_meta(&format!("{name}_word_pos"), rng.get_word_pos());
        }
        if let Some(sha) = &self.demos_sha256 {
            ckpt.set_meta("demos_sha256", sha);
        }
        if let Some((path, trajectories)) = &self.demos_source {
            ckpt.set_meta("demos", path.display());
            if let Some(n) = trajectories {
                ckpt.set_meta("demos_trajectories", n);
            }
        }
        Ok(ckpt)
    }

    /// Continues a run from its checkpoint and its replay file, cut back to what the checkpoint
    /// recorded.
    pub fn resume(
        ckpt: &Checkpoint,
        path: &str,
        demos: Option<&Demonstrations>,
        replay: &std::path::Path,
    ) -> Result<Self> {
        let mismatch = |reason: String| CheckpointError::Mismatch { path: path.into(), reason };
        let meta = |k: &str| ckpt.meta(k).ok_or_else(|| mismatch(format!("no {k} in its metadata")));
        let config: OffPolicyConfig =
            serde_json::from_str(meta("config")?).map_err(|e| mismatch(format!("config: {e}")))?;
        let task = crate::envs::task_by_name(meta("env")?)?;
        let seed: u64 = meta("seed")?.parse()?;
        let mut t = Self::new(task, demos, config, seed, None)?;
        if let (Some(recorded), Some(given)) = (ckpt.meta("demos_sha256"), &t.demos_sha256)
            && recorded != given
        {
            bail!("{path} was trained on other demonstrations (sha256 {recorded}) than these ({given})");
        }
        let (spec, width) = (task.spec(), t.width());
        t.sac = Sac::read_from(ckpt, width, spec.act_dim, path, true)?;
        if t.disc.is_some() {
            t.disc = Some(Discriminator::read_from(
                ckpt,
                path,
                t.config.disc.clone(),
                (width, spec.act_dim),
                DType::F32,
                true,
            )?);
        }
        let carry = ckpt.tensor("env.carry", 5, path)?;
        let (seed_hex, word_pos) = meta("env.rng")?.split_once(':').ok_or_else(|| mismatch("bad env rng".into()))?;
        let state = ckpt.tensors.get("env.mujoco_state").ok_or_else(|| mismatch("no env state".into()))?;
        t.env.restore(&EnvSnapshot {
            mujoco_state: state.data.clone(),
            obs: ckpt.tensor("env.obs", spec.obs_dim, path)?.to_vec(),
            position: [carry[0], carry[1]],
            elapsed: carry[2] as usize,
            rng_seed: unhex(seed_hex).ok_or_else(|| mismatch("bad env rng seed".into()))?,
            rng_word_pos: word_pos.parse()?,
        })?;
        t.episode_return = carry[3];
        t.episode_length = carry[4] as usize;
        for (name, rng) in [("act_rng", &mut t.act_rng), ("sac_rng", &mut t.sac_rng), ("disc_rng", &mut t.disc_rng)] {
            rng.set_word_pos(meta(&format!("{name}_word_pos"))?.parse()?);
        }
        t.iteration = meta("iteration")?.parse()?;
        t.env_steps = meta("env_steps")?.parse()?;
        t.wall_s = meta("wall_s")?.parse()?;
        t.demos_source = ckpt
            .meta("demos")
            .map(|d| (PathBuf::from(d), ckpt.meta("demos_trajectories").and_then(|n| n.parse().ok())));
        let pushed: u64 = meta("replay_pushed")?.parse()?;
        t.buffer = ReplayBuffer::resume(width, spec.act_dim, t.config.sac.buffer, replay, pushed)?;
        Ok(t)
    }
}

/// The generator's reward for raw (observation ⊕ indicator, env action) pairs, and the mean
/// spread of the particles' rewards.
pub fn predictive_reward(
    disc: &Discriminator,
    obs: &[f64],
    actions: &[f64],
    form: RewardForm,
) -> Result<(Vec<f64>, f64)> {
    let k = disc.k();
    // Row-major [pairs × K].
    let per_particle: Vec<f64> = match form {
        RewardForm::Cost => disc.predictive_cost(obs, actions)?.particles.iter().map(|ld| -ld).collect(),
        RewardForm::Logit => disc.particle_logits(obs, actions)?,
    };
    let (mut rewards, mut spread) = (Vec::with_capacity(per_particle.len() / k), 0.0);
    for row in per_particle.chunks(k) {
        let mean = row.iter().sum::<f64>() / k as f64;
        spread += (row.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / k as f64).sqrt();
        rewards.push(mean);
    }
    let n = rewards.len().max(1) as f64;
    Ok((rewards, spread / n))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<[u8; 32]> {
    let mut out = [0u8; 32];
    if s.len() != 64 {
        return None;
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

impl Training for OffPolicyTrainer {
    type Stats = OffPolicyStats;
    const METRICS_HEADER: &'static str = METRICS_HEADER;

    fn iteration(&self) -> usize {
        self.iteration
    }

    fn planned_iterations(&self) -> usize {
        self.config.total_steps.div_ceil(self.config.steps_per_iteration)
    }

    fn finished(&self) -> bool {
        self.env_steps >= self.config.total_steps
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

    fn iterate(&mut self) -> Result<OffPolicyStats> {
        let mut stats = OffPolicyStats::default();
        let mut returns = Vec::new();
        let end = (self.env_steps + self.config.steps_per_iteration).min(self.config.total_steps);
        while self.env_steps < end {
            if let Some(r) = self.step(&mut stats)? {
                returns.push(r);
            }
        }
        self.iteration += 1;
        stats.episodes = returns.len();
        stats.mean_return =
            if returns.is_empty() { f64::NAN } else { returns.iter().sum::<f64>() / returns.len() as f64 };
        Ok(stats)
    }

    fn record(&mut self, s: &OffPolicyStats, checkpointing: bool) -> Result<Record> {
        let evaluating = checkpointing || self.env_steps.is_multiple_of(self.config.eval_every);
        let eval_return = if evaluating { self.evaluate(CURVE_EPISODES)? } else { f64::NAN };
        let row = format!(
            "{},{},{:.3},{:.3},{:.5},{:.5},{:.5},{:.6},{:.4},{:.5},{},{:.4},{:.4},{:.3}",
            self.iteration,
            self.env_steps,
            self.wall_s,
            s.mean_return,
            s.disc.loss,
            s.sac.critic_loss,
            s.sac.actor_loss,
            s.sac.alpha,
            s.sac.entropy,
            s.cost_disagreement,
            s.episodes,
            s.disc.expert_accuracy,
            s.disc.agent_accuracy,
            eval_return
        );
        let checkpoint_meta = if evaluating { vec![("eval_return", eval_return.to_string())] } else { vec![] };
        Ok(Record { row, message: format!("return {:.1}", s.mean_return), checkpoint_meta })
    }

    fn before_checkpoint(&mut self) -> Result<()> {
        self.buffer.flush()
    }

    fn checkpoint(&self) -> Result<Checkpoint> {
        OffPolicyTrainer::checkpoint(self)
    }

    fn config_text(&self) -> String {
        serde_json::to_string_pretty(&self.config).unwrap_or_default()
    }
}

/// Runs (or resumes) an off-policy training in `dir`: `metrics.csv`, checkpoints and the
/// replay buffer's file. A resumed run keeps its checkpoint's config, but for `total_steps`,
/// which `config` may lengthen.
#[allow(clippy::too_many_arguments)]
pub fn train_offpolicy(
    dir: RunDir,
    task: &'static dyn Task,
    demos: Option<&Demonstrations>,
    config: OffPolicyConfig,
    seed: u64,
    demos_source: Option<(PathBuf, Option<usize>)>,
    progress: bool,
    stop_after: Option<usize>,
) -> Result<PathBuf> {
    let last = last_path(&dir.path);
    let replay = replay_path(&dir.path);
    let built = if dir.resuming {
        let total = config.total_steps;
        // A run carried here without its replay file has it as a pack (`zoo buffer pack`).
        let unpacked = if !replay.exists() && super::replay_pack::pack_path(&dir.path).exists() {
            super::replay_pack::unpack(&dir.path).map(|_| ())
        } else {
            Ok(())
        };
        unpacked.and_then(|()| Checkpoint::load(&last).map_err(anyhow::Error::from)).and_then(|ckpt| {
            let mut t = OffPolicyTrainer::resume(&ckpt, &last.display().to_string(), demos, &replay)?;
            t.config.total_steps = total.max(t.env_steps);
            Ok(t)
        })
    } else {
        OffPolicyTrainer::new(task, demos, config, seed, Some(&replay))
    };
    let mut trainer = match built {
        Ok(t) => t,
        Err(e) => {
            dir.abandon();
            return Err(e);
        }
    };
    if demos_source.is_some() {
        trainer.demos_source = demos_source;
    }
    drive(&mut trainer, &dir, progress, stop_after)?;
    Ok(last)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small config: random actions throughout (learning never starts), so each step is one
    /// transition of the env's own dynamics.
    fn random_walk(task: &str, absorbing: bool, true_reward: bool) -> OffPolicyTrainer {
        let task = crate::envs::task_by_name(task).unwrap();
        let mut config = crate::preset::preset(task.spec().id).offpolicy_config(Algo::GailSac);
        config.sac.learning_starts = usize::MAX;
        config.sac.buffer = 5000;
        config.absorbing = absorbing;
        config.true_reward = true_reward;
        let demos = Demonstrations::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(format!("checkpoints/experts/{}-demos.safetensors", task.spec().name)),
        )
        .unwrap();
        OffPolicyTrainer::new(task, (!true_reward).then_some(&demos), config, 3, None).unwrap()
    }

    fn records(t: &OffPolicyTrainer) -> Vec<crate::rl::replay::Drawn> {
        t.buffer.held()
    }

    /// A fall leads to the absorbing state, which loops to itself; neither stops bootstrapping.
    /// Without absorbing states (the true-reward learner) the fall is a terminal transition to
    /// the last observation.
    #[test]
    fn a_termination_leads_to_an_absorbing_state_that_loops() {
        let mut t = random_walk("hopper", true, false);
        let mut stats = OffPolicyStats::default();
        let mut ended = None;
        for step in 0..200 {
            if t.step(&mut stats).unwrap().is_some() {
                ended = Some(step + 1);
                break;
            }
        }
        let steps = ended.expect("random actions make Hopper fall within 200 steps");
        // One transition a step, and one more for the absorbing state's loop.
        assert_eq!(t.buffer.pushed(), steps as u64 + 1);
        let rows = records(&t);
        let od = t.task.spec().obs_dim;
        let absorbing: Vec<f32> = absorbing_state(od).iter().map(|&v| v as f32).collect();
        let into: Vec<_> = rows.iter().filter(|r| r.next_obs == absorbing && r.obs != absorbing).collect();
        let looped: Vec<_> = rows.iter().filter(|r| r.obs == absorbing).collect();
        assert_eq!((into.len(), looped.len()), (1, 1));
        assert_eq!(into[0].terminal, [0.0]);
        assert_eq!(
            (looped[0].next_obs.clone(), looped[0].terminal.clone(), looped[0].actions.clone()),
            (absorbing.clone(), vec![0.0], vec![0.0; 3])
        );
        // Every other observation carries indicator 0.
        assert!(rows.iter().filter(|r| r.obs != absorbing).all(|r| r.obs[od] == 0.0));

        let mut plain = random_walk("hopper", false, true);
        for _ in 0..steps {
            plain.step(&mut stats).unwrap();
        }
        assert_eq!(plain.buffer.pushed(), steps as u64);
        let rows = records(&plain);
        assert_eq!(rows.iter().filter(|r| r.terminal == [1.0]).count(), 1, "the fall stops bootstrapping");
    }

    /// A time limit is not a termination: the truncated step bootstraps from the observation it
    /// stopped at, with no absorbing state.
    #[test]
    fn a_truncation_bootstraps_from_its_last_observation() {
        // HalfCheetah never terminates: its episodes end at the 1000-step limit.
        let mut t = random_walk("halfcheetah", true, false);
        let mut stats = OffPolicyStats::default();
        let mut last_obs = Vec::new();
        for step in 0..1000 {
            let before = t.env.obs().to_vec();
            let ended = t.step(&mut stats).unwrap();
            if step < 999 {
                assert!(ended.is_none());
            } else {
                assert!(ended.is_some(), "the 1000th step truncates the episode");
                last_obs = before;
            }
        }
        assert_eq!(t.buffer.pushed(), 1000, "no absorbing transitions");
        let rows = records(&t);
        let od = t.task.spec().obs_dim;
        assert!(rows.iter().all(|r| r.terminal == [0.0] && r.next_obs[od] == 0.0 && r.obs[od] == 0.0));
        let last: Vec<f32> = augment(&last_obs, true).iter().map(|&v| v as f32).collect();
        let truncated = rows.iter().find(|r| r.obs == last).expect("the last step was stored");
        assert_ne!(truncated.next_obs, truncated.obs);
        // The env reset after it: the next step starts a new episode.
        assert_eq!(t.env.elapsed_steps(), 0);
    }
}
