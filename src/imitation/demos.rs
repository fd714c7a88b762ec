//! Expert demonstrations: state-action pairs grouped into trajectories.
//!
//! Stored as a safetensors file with tensors `obs` `[N, obs_dim]`, `actions` `[N, act_dim]`,
//! `episode_lengths` `[E]` and `episode_returns` `[E]`, and metadata `format` = `zoo-demos`,
//! `env`, `source` and `seed`. Files recorded since Minari export exists also hold
//! `episode_terminated` `[E]`, `rewards` `[N]` and `final_obs` `[E, obs_dim]`; for older ones
//! [`Demonstrations::replay`] recovers them from the env.

use std::path::Path;

use anyhow::{Context, Result, bail, ensure};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::Checkpoint;
use crate::envs::{Env, MujocoEnv, Task};
use crate::eval::Actor;

#[derive(Debug, Clone, PartialEq)]
pub struct Demonstrations {
    pub env: String,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Raw observations, row-major.
    pub obs: Vec<f64>,
    /// The actions the expert took (clipped to the bounds, as the env got them).
    pub actions: Vec<f64>,
    pub episode_lengths: Vec<usize>,
    pub episode_returns: Vec<f64>,
    /// Whether each episode ended by termination (a fall) rather than truncation (the time
    /// limit), where the source says (files written before this was kept do not).
    pub episode_terminated: Option<Vec<bool>>,
    /// Per-step rewards and final observations, where the source kept them (a Minari dataset
    /// needs them; training does not).
    pub transitions: Option<Transitions>,
}

/// What a trajectory dataset such as Minari's records beyond the pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    /// The env's reward for each pair, `[N]`.
    pub rewards: Vec<f64>,
    /// Each episode's observation after its last action, `[E, obs_dim]`.
    pub final_obs: Vec<f64>,
}

pub const FORMAT: &str = "zoo-demos";

impl Demonstrations {
    /// No trajectories yet, of task `spec`, ready to be filled episode by episode.
    pub fn empty(spec: &crate::envs::TaskSpec) -> Self {
        Self {
            env: spec.id.to_string(),
            obs_dim: spec.obs_dim,
            act_dim: spec.act_dim,
            obs: Vec::new(),
            actions: Vec::new(),
            episode_lengths: Vec::new(),
            episode_returns: Vec::new(),
            episode_terminated: Some(Vec::new()),
            transitions: Some(Transitions { rewards: Vec::new(), final_obs: Vec::new() }),
        }
    }

    pub fn len(&self) -> usize {
        self.episode_lengths.iter().sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn mean_return(&self) -> f64 {
        self.episode_returns.iter().sum::<f64>() / self.episode_returns.len().max(1) as f64
    }

    /// sha256 over what a demonstrations file holds: the env id, then every trajectory's length
    /// and return and every pair, as little-endian f64 (lengths as u64). Recipes check rebuilt
    /// files by it, and a resumed training checks it was given the demonstrations it began with.
    pub fn content_sha256(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        h.update(self.env.as_bytes());
        for (&len, &ret) in self.episode_lengths.iter().zip(&self.episode_returns) {
            h.update((len as u64).to_le_bytes());
            h.update(ret.to_le_bytes());
        }
        for v in self.obs.iter().chain(&self.actions) {
            h.update(v.to_le_bytes());
        }
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The first `n` trajectories.
    pub fn first_trajectories(&self, n: usize) -> Result<Self> {
        if n == 0 || n > self.episode_lengths.len() {
            bail!("asked for {n} trajectories; the demonstrations hold {}", self.episode_lengths.len());
        }
        let pairs: usize = self.episode_lengths[..n].iter().sum();
        Ok(Self {
            obs: self.obs[..pairs * self.obs_dim].to_vec(),
            actions: self.actions[..pairs * self.act_dim].to_vec(),
            episode_lengths: self.episode_lengths[..n].to_vec(),
            episode_returns: self.episode_returns[..n].to_vec(),
            episode_terminated: self.episode_terminated.as_ref().map(|t| t[..n].to_vec()),
            transitions: self.transitions.as_ref().map(|t| Transitions {
                rewards: t.rewards[..pairs].to_vec(),
                final_obs: t.final_obs[..n * self.obs_dim].to_vec(),
            }),
            ..self.clone()
        })
    }

    /// Index ranges of each trajectory.
    pub fn trajectories(&self) -> Vec<std::ops::Range<usize>> {
        let mut start = 0;
        self.episode_lengths
            .iter()
            .map(|&len| {
                let r = start..start + len;
                start += len;
                r
            })
            .collect()
    }

    /// Records `episodes` episodes of `actor`; the j-th attempt starts from `reset(seed + j)`.
    ///
    /// With `complete_only`, an episode that ends by termination (a fall) is dropped and the
    /// next seed is tried, so every kept trajectory runs to the time limit. Sampled (stochastic)
    /// demonstrations are how Ho & Ermon recorded theirs; an expert that is brittle under its
    /// own noise then needs this filter to demonstrate the task rather than its failures.
    pub fn record(
        task: &'static dyn Task,
        actor: &dyn Actor,
        episodes: usize,
        seed: u64,
        stochastic: bool,
        complete_only: bool,
    ) -> Result<Self> {
        let mut env = MujocoEnv::new(task)?;
        let spec = task.spec();
        let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
        let mut demos = Demonstrations::empty(spec);
        let max_attempts = if complete_only { 20 * episodes } else { episodes };
        let mut attempts = 0;
        while demos.episode_lengths.len() < episodes {
            if attempts == max_attempts {
                bail!(
                    "only {} of {max_attempts} episodes of this policy ran to the time limit; {episodes} were asked \
                     for (drop --complete-only, or record from a more robust expert)",
                    demos.episode_lengths.len()
                );
            }
            let episode_seed = seed + attempts as u64;
            attempts += 1;
            let mut rng = ChaCha8Rng::seed_from_u64(episode_seed ^ 0xd3_0000_0000);
            env.reset(Some(episode_seed));
            let (mut obs_rows, mut action_rows, mut rewards) = (Vec::new(), Vec::new(), Vec::new());
            let (mut ret, mut len) = (0.0, 0);
            let terminated = loop {
                let obs = env.obs().to_vec();
                let action = actor.act(&obs, stochastic.then_some(&mut rng)).map_err(anyhow::Error::msg)?;
                let clipped: Vec<f64> =
                    action.iter().zip(low.iter().zip(&high)).map(|(a, (l, h))| a.clamp(*l, *h)).collect();
                let step = env.step(&clipped)?;
                obs_rows.extend_from_slice(&obs);
                action_rows.extend_from_slice(&clipped);
                ret += step.reward;
                rewards.push(step.reward);
                len += 1;
                if step.done() {
                    break step.terminated;
                }
            };
            if complete_only && terminated {
                continue;
            }
            demos.obs.extend_from_slice(&obs_rows);
            demos.actions.extend_from_slice(&action_rows);
            demos.episode_lengths.push(len);
            demos.episode_returns.push(ret);
            demos.episode_terminated.as_mut().expect("set above").push(terminated);
            let transitions = demos.transitions.as_mut().expect("set above");
            transitions.rewards.extend_from_slice(&rewards);
            transitions.final_obs.extend_from_slice(env.obs());
        }
        Ok(demos)
    }

    /// Recovers what files recorded before zoo kept it lack: per-step rewards, final
    /// observations and how each episode ended. Each trajectory is replayed from the reset seed
    /// whose observation it starts with, searched from `first_seed` (the file's `seed`) on, in
    /// order, as `zoo demos` tried them. Fails unless the replay reproduces every stored
    /// observation and return exactly, so what it adds is what the recording saw.
    pub fn replay(&mut self, first_seed: u64) -> Result<()> {
        let task = crate::envs::task_by_name(&self.env)?;
        let mut env = MujocoEnv::new(task)?;
        let episodes = self.episode_lengths.len();
        // `zoo demos --complete-only` tries up to 20 seeds per kept episode.
        let last_seed = first_seed.saturating_add(20 * episodes as u64 + 20);
        let (mut rewards, mut final_obs, mut ends) = (Vec::new(), Vec::new(), Vec::new());
        let mut seed = first_seed;
        for (e, range) in self.trajectories().into_iter().enumerate() {
            let row = |i: usize| &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim];
            loop {
                if seed > last_seed {
                    bail!(
                        "trajectory {e} of these {} demonstrations starts from no reset seed in {first_seed}..={last_seed}, \
                         so its rewards cannot be replayed; only demonstrations recorded by `zoo demos` replay",
                        self.env
                    );
                }
                seed += 1;
                if env.reset(Some(seed - 1)) == row(range.start) {
                    break;
                }
            }
            let mut ret = 0.0;
            for i in range.clone() {
                if env.obs() != row(i) {
                    bail!(
                        "trajectory {e} diverges from its replay at step {}: not recorded by this zoo's env",
                        i - range.start
                    );
                }
                let step = env.step(&self.actions[i * self.act_dim..(i + 1) * self.act_dim])?;
                ret += step.reward;
                rewards.push(step.reward);
                if step.done() != (i + 1 == range.end) {
                    bail!(
                        "trajectory {e} ends at step {} on replay, not at its stored length {}",
                        i - range.start + 1,
                        range.len()
                    );
                }
                if step.done() {
                    ends.push(step.terminated);
                }
            }
            if ret != self.episode_returns[e] {
                bail!("trajectory {e} replays to return {ret}, not its stored {}", self.episode_returns[e]);
            }
            final_obs.extend_from_slice(env.obs());
        }
        if let Some(stored) = &self.episode_terminated {
            ensure!(*stored == ends, "the replayed episode ends differ from the stored ones");
        }
        self.episode_terminated = Some(ends);
        self.transitions = Some(Transitions { rewards, final_obs });
        Ok(())
    }

    pub fn save(&self, path: &Path, source: &str, seed: u64) -> Result<()> {
        let mut file = Checkpoint::new(&self.env, "demos");
        file.set_meta("format", FORMAT);
        file.set_meta("source", source);
        file.set_meta("seed", seed);
        let n = self.len();
        file.insert("obs", vec![n, self.obs_dim], self.obs.clone());
        file.insert("actions", vec![n, self.act_dim], self.actions.clone());
        file.insert_vec("episode_lengths", self.episode_lengths.iter().map(|&l| l as f64).collect());
        file.insert_vec("episode_returns", self.episode_returns.clone());
        if let Some(t) = &self.episode_terminated {
            file.insert_vec("episode_terminated", t.iter().map(|&b| f64::from(u8::from(b))).collect());
        }
        if let Some(t) = &self.transitions {
            file.insert_vec("rewards", t.rewards.clone());
            file.insert("final_obs", vec![self.episode_lengths.len(), self.obs_dim], t.final_obs.clone());
        }
        file.save(path)?;
        Ok(())
    }

    /// Loads our safetensors format, or (for a path ending in `.npz`) baselines-style expert data
    /// of the task `env` (see [`super::npz`]).
    pub fn load_for(path: &Path, env: &str) -> Result<Self> {
        if path.extension().is_some_and(|e| e == "npz") {
            let spec = crate::envs::task_by_name(env)?.spec();
            let t = super::npz::baselines_trajectories(path, spec.obs_dim, spec.act_dim)?;
            let demos = Self {
                env: spec.id.to_string(),
                obs_dim: spec.obs_dim,
                act_dim: spec.act_dim,
                obs: t.obs,
                actions: t.actions,
                episode_lengths: t.lengths,
                episode_returns: t.returns,
                episode_terminated: None,
                transitions: None,
            };
            demos.check_finite(&path.display().to_string())?;
            return Ok(demos);
        }
        if super::minari::is_dataset(path) {
            let demos = super::minari::load(path)?;
            if demos.env != env {
                bail!("{} is a Minari dataset of {}, but training is on {env}", path.display(), demos.env);
            }
            return Ok(demos);
        }
        Self::load(path)
    }

    /// Loads our safetensors format.
    pub fn load(path: &Path) -> Result<Self> {
        let shown = path.display().to_string();
        let file = Checkpoint::load_as(path, FORMAT)?;
        let env = file.meta("env").with_context(|| format!("{shown}: demonstrations without env"))?.to_string();
        let task = crate::envs::task_by_name(&env)?;
        let spec = task.spec();
        let stored = file.tensors.get("episode_lengths").with_context(|| format!("{shown}: no episode_lengths"))?;
        let mut lengths = Vec::with_capacity(stored.data.len());
        let mut n: usize = 0;
        for (e, &l) in stored.data.iter().enumerate() {
            // Lengths are whole, positive counts, and together no more than the pairs stored.
            let whole = l.is_finite() && l >= 1.0 && l.fract() == 0.0 && l <= usize::MAX as f64;
            let total = n.checked_add(l as usize).filter(|_| whole);
            n = total.with_context(|| format!("{shown}: episode {e} has length {l}, not a positive whole number"))?;
            lengths.push(l as usize);
        }
        let rows = |dim: usize| n.checked_mul(dim).with_context(|| format!("{shown}: episode lengths overflow"));
        let demos = Demonstrations {
            env: spec.id.to_string(),
            obs_dim: spec.obs_dim,
            act_dim: spec.act_dim,
            obs: file.values("obs", rows(spec.obs_dim)?, &shown)?.to_vec(),
            actions: file.values("actions", rows(spec.act_dim)?, &shown)?.to_vec(),
            episode_returns: file.values("episode_returns", lengths.len(), &shown)?.to_vec(),
            episode_terminated: match file.tensors.get("episode_terminated") {
                Some(_) => {
                    Some(file.tensor("episode_terminated", lengths.len(), &shown)?.iter().map(|&v| v != 0.0).collect())
                }
                None => None,
            },
            transitions: match file.tensors.get("rewards") {
                Some(_) => Some(Transitions {
                    rewards: file.values("rewards", n, &shown)?.to_vec(),
                    final_obs: file.values("final_obs", lengths.len() * spec.obs_dim, &shown)?.to_vec(),
                }),
                None => None,
            },
            episode_lengths: lengths,
        };
        demos.check_finite(&shown)?;
        Ok(demos)
    }

    /// Refuses a NaN or infinite observation, action or reward, naming its episode and step: a
    /// single one would poison the normalisers and, through them, every discriminator step.
    /// Every loader calls it, whatever the format. (A return may be NaN: `.npz` files need not
    /// record returns, and then they are unknown.)
    pub fn check_finite(&self, shown: &str) -> Result<()> {
        let bad = |what: &str, e: usize, step: usize, element: Option<usize>, v: f64| -> anyhow::Error {
            let element = element.map(|j| format!(", element {j}")).unwrap_or_default();
            anyhow::anyhow!(
                "{shown}: episode {e} has a non-finite {what} ({v}) at step {step}{element}; demonstrations must \
                 hold finite numbers (a NaN would poison the normalisers)"
            )
        };
        for (e, range) in self.trajectories().into_iter().enumerate() {
            for (step, i) in range.clone().enumerate() {
                let rows = [
                    ("observation", &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]),
                    ("action", &self.actions[i * self.act_dim..(i + 1) * self.act_dim]),
                ];
                for (what, row) in rows {
                    if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                        return Err(bad(what, e, step, Some(j), row[j]));
                    }
                }
                if let Some(r) = self.transitions.as_ref().map(|t| t.rewards[i]).filter(|r| !r.is_finite()) {
                    return Err(bad("reward", e, step, None, r));
                }
            }
            if let Some(t) = &self.transitions {
                let last = &t.final_obs[e * self.obs_dim..(e + 1) * self.obs_dim];
                if let Some(j) = last.iter().position(|v| !v.is_finite()) {
                    return Err(bad("final observation", e, range.len(), Some(j), last[j]));
                }
            }
            if self.episode_returns[e].is_infinite() {
                return Err(bad("return", e, range.len(), None, self.episode_returns[e]));
            }
        }
        Ok(())
    }
}
