//! The rollout sampler: the policy acts in a [`VecEnv`], batched across its envs.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::envs::{EnvError, EnvSnapshot, Task, VecEnv};
use crate::nn::RunningNorm;
use crate::nn::inference::PolicyWeights;

/// A time-major batch: step t of env i is at index `t * n_envs + i`.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    pub n_envs: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Raw observations the actions were taken in.
    pub obs: Vec<f64>,
    /// The sampled actions, whose log-probabilities the policy step needs.
    pub actions: Vec<f64>,
    /// The actions as the env applied them: clipped to its bounds. This is the behaviour a
    /// discriminator compares with the expert's (recorded the same way).
    pub applied_actions: Vec<f64>,
    /// The env's own rewards.
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// Raw observation that followed each step: the next one, or the episode's last one where
    /// the step ended it.
    pub next_obs: Vec<f64>,
    /// (undiscounted true return, length) of each episode that ended in this batch.
    pub episodes: Vec<(f64, usize)>,
}

impl Rollout {
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    pub fn done(&self) -> Vec<bool> {
        self.terminated.iter().zip(&self.truncated).map(|(a, b)| *a || *b).collect()
    }

    pub fn mean_episode_return(&self) -> Option<f64> {
        (!self.episodes.is_empty()).then(|| self.episodes.iter().map(|e| e.0).sum::<f64>() / self.episodes.len() as f64)
    }

    /// The steps of each trajectory segment (an episode, or the part of one inside this batch),
    /// as lists of batch indices in time order.
    pub fn segments(&self) -> Vec<Vec<usize>> {
        let steps = self.len() / self.n_envs;
        let mut out = Vec::new();
        for i in 0..self.n_envs {
            let mut current = Vec::new();
            for t in 0..steps {
                let k = t * self.n_envs + i;
                current.push(k);
                if self.terminated[k] || self.truncated[k] {
                    out.push(std::mem::take(&mut current));
                }
            }
            if !current.is_empty() {
                out.push(current);
            }
        }
        out
    }
}

/// Where a [`Sampler`] stands: every env's state (with its episode's return and length so far)
/// and the action noise's stream.
#[derive(Clone)]
pub struct SamplerState {
    pub envs: Vec<(EnvSnapshot, f64, usize)>,
    pub rng: ChaCha8Rng,
}

impl SamplerState {
    /// Tensors `sampler.env<i>.{mujoco_state,obs,carry}` and metadata `sampler.env<i>.rng`,
    /// `sampler_rng_word_pos`.
    pub fn write_to(&self, ckpt: &mut Checkpoint) {
        for (i, (snap, ret, len)) in self.envs.iter().enumerate() {
            ckpt.insert_vec(format!("sampler.env{i}.mujoco_state"), snap.mujoco_state.clone());
            ckpt.insert_vec(format!("sampler.env{i}.obs"), snap.obs.clone());
            ckpt.insert_vec(
                format!("sampler.env{i}.carry"),
                vec![snap.position[0], snap.position[1], snap.elapsed as f64, *ret, *len as f64],
            );
            ckpt.set_meta(&format!("sampler.env{i}.rng"), format!("{}:{}", hex(&snap.rng_seed), snap.rng_word_pos));
        }
        ckpt.set_meta("sampler_rng_word_pos", self.rng.get_word_pos());
    }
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

/// Steps a [`VecEnv`] with a stochastic Gaussian policy. Episodes carry over from one batch
/// to the next; a batch's unfinished tail is bootstrapped from `next_obs`.
pub struct Sampler {
    pub vec_env: VecEnv,
    rng: ChaCha8Rng,
    low: Vec<f64>,
    high: Vec<f64>,
}

impl Sampler {
    pub fn new(task: &'static dyn Task, n_envs: usize, workers: usize, seed: u64) -> Result<Self, EnvError> {
        let vec_env = VecEnv::new(task, n_envs, workers, seed)?;
        let (low, high) = vec_env.action_bounds();
        // The action noise has its own stream, apart from the envs' reset noise.
        let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_ac71_0000_0000);
        Ok(Self { vec_env, rng, low, high })
    }

    /// Where the sampler stands, to be written into a checkpoint.
    pub fn state(&self) -> SamplerState {
        SamplerState { envs: self.vec_env.snapshots(), rng: self.rng.clone() }
    }

    /// Puts the sampler back where [`SamplerState::write_to`] recorded it. The sampler must have
    /// been made with the seed of the one recorded (the action noise's stream keeps only its
    /// position).
    pub fn read_state(&mut self, ckpt: &Checkpoint, path: &str) -> anyhow::Result<()> {
        let mismatch = |reason: String| CheckpointError::Mismatch { path: path.into(), reason };
        let meta = |k: &str| ckpt.meta(k).ok_or_else(|| mismatch(format!("no {k} in its metadata")));
        let obs_dim = self.vec_env.spec().obs_dim;
        let mut snapshots = Vec::new();
        for i in 0..self.vec_env.num_envs() {
            let state = ckpt
                .tensors
                .get(&format!("sampler.env{i}.mujoco_state"))
                .ok_or_else(|| mismatch(format!("no state of env {i}")))?;
            let carry = ckpt.tensor(&format!("sampler.env{i}.carry"), 5, path)?;
            let (seed_hex, word_pos) = meta(&format!("sampler.env{i}.rng"))?
                .split_once(':')
                .ok_or_else(|| mismatch(format!("bad rng of env {i}")))?;
            let snap = EnvSnapshot {
                mujoco_state: state.data.clone(),
                obs: ckpt.tensor(&format!("sampler.env{i}.obs"), obs_dim, path)?.to_vec(),
                position: [carry[0], carry[1]],
                elapsed: carry[2] as usize,
                rng_seed: unhex(seed_hex).ok_or_else(|| mismatch(format!("bad rng seed of env {i}")))?,
                rng_word_pos: word_pos.parse()?,
            };
            snapshots.push((snap, carry[3], carry[4] as usize));
        }
        self.vec_env.restore(&snapshots)?;
        self.rng.set_word_pos(meta("sampler_rng_word_pos")?.parse()?);
        Ok(())
    }

    /// Draws at least `min_steps` env steps (rounded up to a multiple of the env count).
    pub fn collect(
        &mut self,
        policy: &PolicyWeights,
        norm: &RunningNorm,
        min_steps: usize,
    ) -> Result<Rollout, EnvError> {
        let spec = self.vec_env.spec();
        let (n, obs_dim, act_dim) = (self.vec_env.num_envs(), spec.obs_dim, spec.act_dim);
        let steps = min_steps.div_ceil(n);
        let total = steps * n;
        let mut r = Rollout {
            n_envs: n,
            obs_dim,
            act_dim,
            obs: Vec::with_capacity(total * obs_dim),
            actions: Vec::with_capacity(total * act_dim),
            applied_actions: Vec::with_capacity(total * act_dim),
            rewards: Vec::with_capacity(total),
            terminated: Vec::with_capacity(total),
            truncated: Vec::with_capacity(total),
            next_obs: Vec::with_capacity(total * obs_dim),
            episodes: Vec::new(),
        };
        let mut clipped = vec![0.0; n * act_dim];
        for _ in 0..steps {
            let obs = self.vec_env.obs().to_vec();
            let (mean, log_std) = policy.dist(&norm.normalize(&obs));
            let start = r.actions.len();
            for ((m, s), j) in mean.iter().zip(&log_std).zip(0..) {
                let eps: f64 = StandardNormal.sample(&mut self.rng);
                let a = m + s.exp() * eps;
                r.actions.push(a);
                clipped[j] = a.clamp(self.low[j % act_dim], self.high[j % act_dim]);
            }
            debug_assert_eq!(r.actions.len() - start, n * act_dim);
            let results = self.vec_env.step(&clipped)?.to_vec();
            r.applied_actions.extend_from_slice(&clipped);
            for (i, s) in results.iter().enumerate() {
                r.rewards.push(s.reward);
                r.terminated.push(s.terminated);
                r.truncated.push(s.truncated);
                if let Some(ep) = s.episode {
                    r.episodes.push(ep);
                }
                let next = if s.done() { self.vec_env.final_obs() } else { self.vec_env.obs() };
                r.next_obs.extend_from_slice(&next[i * obs_dim..(i + 1) * obs_dim]);
            }
            r.obs.extend_from_slice(&obs);
        }
        Ok(r)
    }
}
