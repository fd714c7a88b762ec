//! Soft actor-critic (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications":
//! the version with the learned temperature): a tanh-squashed Gaussian actor, twin Q critics
//! with Polyak-averaged targets, and α tuned towards a target entropy of −|A|.
//!
//! Actions live in [−1, 1]ⁿ, the squashed space; [`to_env`] maps them onto the env's bounds.
//! Each update is one gradient step of the critics, the actor and the temperature on a
//! minibatch, in that order, as SB3 takes them:
//! - critics: ½ Σ_i E[(Q_i(s, a) − y)²] with y = r + γ_t (min_i Q̄_i(s', a') − α log π(a'|s')),
//!   a' ~ π(s'), where γ_t is γ, or 0 where the transition ended the episode;
//! - actor: E[α log π(ã|s) − min_i Q_i(s, ã)], ã ~ π(s) by reparameterisation;
//! - temperature: E[−log α · (log π(ã|s) + H̄)], H̄ = −|A|;
//! - targets: Q̄ ← (1 − τ) Q̄ + τ Q.

use candle_core::{D, DType, Result, Tensor};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::nn::{Adam, DEVICE, Params, StackedMlp, matrix, to_f64};

/// SB3's bounds on the actor's log-std.
pub const LOG_STD_MIN: f64 = -20.0;
pub const LOG_STD_MAX: f64 = 2.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden layers of the actor and of each critic.
    pub hidden: Vec<usize>,
    pub gamma: f64,
    /// Polyak rate of the target critics.
    pub tau: f64,
    pub batch: usize,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    /// α before any update.
    pub initial_alpha: f64,
    /// Transitions the replay buffer keeps.
    pub buffer: usize,
    /// Env steps taken with uniform random actions before the first update.
    pub learning_starts: usize,
    /// Gradient steps per env step.
    pub updates_per_step: usize,
}

impl Default for SacConfig {
    /// SB3's and CleanRL's defaults (CleanRL's critic learning rate).
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            gamma: 0.99,
            tau: 0.005,
            batch: 256,
            actor_lr: 3e-4,
            critic_lr: 1e-3,
            alpha_lr: 1e-3,
            initial_alpha: 1.0,
            buffer: 1_000_000,
            learning_starts: 5_000,
            updates_per_step: 1,
        }
    }
}

/// A squashed action's log-density: log N(u; μ, σ) − Σ log(1 − tanh²(u)), per row, `[B]`.
/// log(1 − tanh²(u)) is written 2 (log 2 − u − softplus(−2u)), which stays finite where tanh(u)
/// rounds to ±1.
pub fn squashed_log_prob(u: &Tensor, mean: &Tensor, log_std: &Tensor) -> Result<Tensor> {
    let z = ((u - mean)? / log_std.exp()?)?;
    let gaussian = ((z.sqr()? * -0.5)? - log_std)?.affine(1.0, -0.5 * (2.0 * std::f64::consts::PI).ln())?;
    let log_jacobian = ((softplus(&(u * -2.0)?)? + u)?.affine(-2.0, 2.0 * std::f64::consts::LN_2))?;
    (gaussian - log_jacobian)?.sum(D::Minus1)
}

/// softplus(x) = log(1 + eˣ), without overflow.
fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// A squashed action in [−1, 1] onto the env's bounds.
pub fn to_env(action: &[f64], low: &[f64], high: &[f64]) -> Vec<f64> {
    action.iter().zip(low.iter().zip(high)).map(|(a, (l, h))| l + 0.5 * (a + 1.0) * (h - l)).collect()
}

/// The actor: a ReLU MLP giving the mean and log-std of a Gaussian, squashed by tanh. Its
/// forward and backward are the fused MLP op's ([`StackedMlp`] with one net).
pub struct SquashedGaussian {
    pub net: StackedMlp,
    act_dim: usize,
}

/// Actions drawn by reparameterisation, with their log-densities.
pub struct Sampled {
    /// tanh(μ + σ ε), `[B, act_dim]`.
    pub actions: Tensor,
    pub log_prob: Tensor,
}

impl SquashedGaussian {
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize], rng: &mut impl Rng) -> Result<Self> {
        Ok(Self { net: StackedMlp::relu_uniform(1, obs_dim, hidden, 2 * act_dim, rng)?, act_dim })
    }

    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    fn split(&self, out: Tensor) -> Result<(Tensor, Tensor)> {
        let out = out.squeeze(0)?;
        let mean = out.narrow(D::Minus1, 0, self.act_dim)?;
        let log_std = out.narrow(D::Minus1, self.act_dim, self.act_dim)?.clamp(LOG_STD_MIN, LOG_STD_MAX)?;
        Ok((mean, log_std))
    }

    /// Mean and clamped log-std of u, each `[B, act_dim]`.
    pub fn gaussian(&self, obs: &Tensor) -> Result<(Tensor, Tensor)> {
        self.split(self.net.forward_as(obs, self.net.params.as_tensor(), true, false)?)
    }

    /// ã = tanh(μ + σ ε) for the given standard-normal noise `[B, act_dim]`, differentiable in
    /// the actor's parameters.
    pub fn sample(&self, obs: &Tensor, noise: &Tensor) -> Result<Sampled> {
        Self::squash(self.gaussian(obs)?, noise)
    }

    /// The same sample with the actor held fixed (no graph into its parameters).
    pub fn sample_frozen(&self, obs: &Tensor, noise: &Tensor) -> Result<Sampled> {
        let out = self.net.forward_as(obs, &self.net.params.as_tensor().detach(), false, false)?;
        Self::squash(self.split(out)?, noise)
    }

    fn squash((mean, log_std): (Tensor, Tensor), noise: &Tensor) -> Result<Sampled> {
        let u = (&mean + (log_std.exp()? * noise)?)?;
        Ok(Sampled { actions: u.tanh()?, log_prob: squashed_log_prob(&u, &mean, &log_std)? })
    }

    /// The deterministic action: tanh of the mean.
    pub fn mode(&self, obs: &Tensor) -> Result<Tensor> {
        let out = self.net.forward_as(obs, &self.net.params.as_tensor().detach(), false, false)?;
        self.split(out)?.0.tanh()
    }
}

/// Twin Q networks on [s, a], evaluated together by the fused op, and their Polyak-averaged
/// targets.
pub struct TwinCritic {
    pub q: StackedMlp,
    pub target: StackedMlp,
}

impl TwinCritic {
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize], rng: &mut impl Rng) -> Result<Self> {
        let q = StackedMlp::relu_uniform(2, obs_dim + act_dim, hidden, 1, rng)?;
        let target = StackedMlp::relu_uniform(2, obs_dim + act_dim, hidden, 1, rng)?;
        target.params.set(&q.params.as_tensor().copy()?)?;
        Ok(Self { q, target })
    }

    /// Q_1 and Q_2 of (s, a), each `[B]`: differentiable in the critics' parameters, or, with
    /// `frozen`, held fixed and differentiable in `actions` only.
    fn values(net: &StackedMlp, obs: &Tensor, actions: &Tensor, frozen: bool) -> Result<[Tensor; 2]> {
        let x = Tensor::cat(&[obs, actions], D::Minus1)?;
        let out = if frozen {
            net.forward_as(&x, &net.params.as_tensor().detach(), false, true)?
        } else {
            net.forward_as(&x, net.params.as_tensor(), true, false)?
        };
        let out = out.squeeze(D::Minus1)?;
        Ok([out.get(0)?, out.get(1)?])
    }

    /// The targets' values, outside any graph.
    fn target_values(&self, obs: &Tensor, actions: &Tensor) -> Result<[Tensor; 2]> {
        let x = Tensor::cat(&[obs, actions], D::Minus1)?;
        let out = self.target.forward_as(&x, &self.target.params.as_tensor().detach(), false, false)?;
        let out = out.squeeze(D::Minus1)?;
        Ok([out.get(0)?, out.get(1)?])
    }

    /// Q̄ ← (1 − τ) Q̄ + τ Q.
    fn polyak(&self, tau: f64) -> Result<()> {
        let (t, q) = (self.target.params.as_tensor(), self.q.params.as_tensor());
        self.target.params.set(&((t * (1.0 - tau))? + (q * tau)?)?.detach())
    }
}

/// A minibatch of transitions, as the nets see them.
pub struct SacBatch {
    pub obs: Tensor,
    /// Squashed actions in [−1, 1].
    pub actions: Tensor,
    pub rewards: Tensor,
    pub next_obs: Tensor,
    /// γ, or 0 where the transition ended the episode (a termination; not a time limit).
    pub discounts: Tensor,
    /// Which rows' states are absorbing, where the learner uses absorbing states.
    pub absorbing: Option<AbsorbingRows>,
}

/// 1 where a row's state is a decision state, 0 where it is the absorbing state, `[B]` each.
/// From the absorbing state only the zero action is taken and no choice is made (DAC): its value
/// is Q̄(s_a, 0), with no entropy term, and the actor and the temperature learn from the
/// decision states alone. Left to the actor, Q̄(s_a, ·) is an extrapolation off the one action
/// the critics are trained on, which the actor climbs: on Hopper the critics valued s_a at −65 to
/// −70 where its own reward (−4.85 a step, forever) makes −485.
pub struct AbsorbingRows {
    pub live: Tensor,
    pub next_live: Tensor,
}

impl SacBatch {
    /// From row-major f32 values: `rows` rows of each.
    pub fn new(
        obs: &[f32],
        actions: &[f32],
        rewards: &[f32],
        next_obs: &[f32],
        discounts: &[f32],
        rows: usize,
    ) -> Result<Self> {
        let t = |v: &[f32], cols: usize| Tensor::from_slice(v, (rows, cols), &DEVICE);
        Ok(Self {
            obs: t(obs, obs.len() / rows)?,
            actions: t(actions, actions.len() / rows)?,
            rewards: Tensor::from_slice(rewards, rows, &DEVICE)?,
            next_obs: t(next_obs, next_obs.len() / rows)?,
            discounts: Tensor::from_slice(discounts, rows, &DEVICE)?,
            absorbing: None,
        })
    }

    /// The same, with its absorbing rows marked: `live` and `next_live` are 1 where `obs` and
    /// `next_obs` are decision states, 0 where they are the absorbing state.
    pub fn with_absorbing(mut self, live: &[f32], next_live: &[f32]) -> Result<Self> {
        let rows = self.len();
        self.absorbing = Some(AbsorbingRows {
            live: Tensor::from_slice(live, rows, &DEVICE)?,
            next_live: Tensor::from_slice(next_live, rows, &DEVICE)?,
        });
        Ok(self)
    }

    pub fn len(&self) -> usize {
        self.rewards.dims()[0]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SacStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub alpha: f64,
    /// −E[log π]: the policy's entropy, estimated on the minibatch.
    pub entropy: f64,
    pub mean_q: f64,
}

/// The learner: actor, critics, temperature and their optimisers.
pub struct Sac {
    pub config: SacConfig,
    pub actor: SquashedGaussian,
    pub critic: TwinCritic,
    pub log_alpha: f64,
    pub target_entropy: f64,
    pub actor_adam: Adam,
    pub critic_adam: Adam,
    pub alpha_adam: Adam,
}

/// `[rows, cols]` standard-normal noise.
pub fn normal_noise(rows: usize, cols: usize, rng: &mut impl Rng) -> Result<Tensor> {
    let v: Vec<f32> = (0..rows * cols).map(|_| rng.sample::<f64, _>(StandardNormal) as f32).collect();
    Tensor::from_vec(v, (rows, cols), &DEVICE)
}

fn scalar(t: &Tensor) -> Result<f64> {
    Ok(to_f64(t)?[0])
}

impl Sac {
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, rng: &mut impl Rng) -> Result<Self> {
        let actor = SquashedGaussian::new(obs_dim, act_dim, &config.hidden, rng)?;
        let critic = TwinCritic::new(obs_dim, act_dim, &config.hidden, rng)?;
        let actor_adam = Adam::new(Self::actor_params(&actor).len(), config.actor_lr);
        let critic_adam = Adam::new(Self::critic_params(&critic).len(), config.critic_lr);
        let alpha_adam = Adam::new(1, config.alpha_lr);
        Ok(Self {
            log_alpha: config.initial_alpha.ln(),
            target_entropy: -(act_dim as f64),
            config,
            actor,
            critic,
            actor_adam,
            critic_adam,
            alpha_adam,
        })
    }

    /// The twin critics' variables, which `critic_adam` steps.
    pub fn critic_vars(&self) -> Params {
        Self::critic_params(&self.critic)
    }

    fn critic_params(critic: &TwinCritic) -> Params {
        Params::new(vec![("q".into(), critic.q.params.clone())])
    }

    fn actor_params(actor: &SquashedGaussian) -> Params {
        Params::new(vec![("actor".into(), actor.net.params.clone())])
    }

    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp()
    }

    /// The soft Bellman target y = r + γ_t (min_i Q̄_i(s', a') − α log π(a'|s')), a' ~ π(s'),
    /// outside the graph; at an absorbing s', y = r + γ_t min_i Q̄_i(s', 0).
    pub fn critic_target(&self, batch: &SacBatch, noise: &Tensor) -> Result<Tensor> {
        let next = self.actor.sample_frozen(&batch.next_obs, noise)?;
        let (actions, log_prob) = match &batch.absorbing {
            None => (next.actions, next.log_prob),
            Some(rows) => {
                (next.actions.broadcast_mul(&rows.next_live.unsqueeze(1)?)?, (next.log_prob * &rows.next_live)?)
            }
        };
        let [q1, q2] = self.critic.target_values(&batch.next_obs, &actions)?;
        let soft = (q1.minimum(&q2)? - (log_prob * self.alpha())?)?;
        Ok((&batch.rewards + (&batch.discounts * soft)?)?.detach())
    }

    /// ½ Σ_i mean (Q_i(s, a) − y)², and mean Q_1(s, a).
    pub fn critic_loss(&self, batch: &SacBatch, target: &Tensor) -> Result<(Tensor, f64)> {
        let [q1, q2] = TwinCritic::values(&self.critic.q, &batch.obs, &batch.actions, false)?;
        let mean_q = scalar(&q1.mean_all()?)?;
        let l1 = (q1 - target)?.sqr()?.mean_all()?;
        let l2 = (q2 - target)?.sqr()?.mean_all()?;
        Ok((((l1 + l2)? * 0.5)?, mean_q))
    }

    /// mean(α log π(ã|s) − min_i Q_i(s, ã)) over the decision states (every row, or the `live`
    /// ones), and their log-densities (for the temperature).
    pub fn actor_loss(&self, obs: &Tensor, live: Option<&Tensor>, noise: &Tensor) -> Result<(Tensor, Vec<f64>)> {
        let sampled = self.actor.sample(obs, noise)?;
        // The critics are held fixed: the actor's step needs only the gradient through them.
        let [q1, q2] = TwinCritic::values(&self.critic.q, obs, &sampled.actions, true)?;
        let per_row = ((&sampled.log_prob * self.alpha())? - q1.minimum(&q2)?)?;
        let log_prob = to_f64(&sampled.log_prob)?;
        let Some(live) = live else { return Ok((per_row.mean_all()?, log_prob)) };
        let weights = to_f64(live)?;
        let count = weights.iter().sum::<f64>().max(1.0);
        let loss = ((per_row * live)?.sum_all()? / count)?;
        let log_prob = log_prob.into_iter().zip(&weights).filter(|(_, w)| **w > 0.0).map(|(lp, _)| lp).collect();
        Ok((loss, log_prob))
    }

    /// d/d log α of mean(−log α · (log π + H̄)): −mean(log π + H̄).
    pub fn alpha_gradient(&self, log_prob: &[f64]) -> f64 {
        -(log_prob.iter().sum::<f64>() / log_prob.len().max(1) as f64 + self.target_entropy)
    }

    /// One gradient step of the critics, the actor and the temperature, then the targets' Polyak
    /// step. The noise is drawn from `rng` (the next actions', then the actor's).
    pub fn update(&mut self, batch: &SacBatch, rng: &mut impl Rng) -> Result<SacStats> {
        let (rows, act_dim) = (batch.len(), self.actor.act_dim());
        let next_noise = normal_noise(rows, act_dim, rng)?;
        let noise = normal_noise(rows, act_dim, rng)?;
        self.update_with_noise(batch, &next_noise, &noise)
    }

    /// [`Sac::update`] with its standard-normal noise given: `next_noise` for the next states'
    /// actions in the critics' target, `noise` for the actor's on the batch's states.
    pub fn update_with_noise(&mut self, batch: &SacBatch, next_noise: &Tensor, noise: &Tensor) -> Result<SacStats> {
        let target = self.critic_target(batch, next_noise)?;
        let (critic_loss, mean_q) = self.critic_loss(batch, &target)?;
        let critic_params = Self::critic_params(&self.critic);
        descend(&critic_params, &mut self.critic_adam, &critic_loss)?;

        let live = batch.absorbing.as_ref().map(|rows| &rows.live);
        let (actor_loss, log_prob) = self.actor_loss(&batch.obs, live, noise)?;
        let actor_params = Self::actor_params(&self.actor);
        descend(&actor_params, &mut self.actor_adam, &actor_loss)?;

        let mut log_alpha = [self.log_alpha];
        self.alpha_adam.descend(&mut log_alpha, &[self.alpha_gradient(&log_prob)]);
        self.log_alpha = log_alpha[0];

        self.critic.polyak(self.config.tau)?;
        Ok(SacStats {
            critic_loss: scalar(&critic_loss)?,
            actor_loss: scalar(&actor_loss)?,
            alpha: self.alpha(),
            entropy: -log_prob.iter().sum::<f64>() / log_prob.len().max(1) as f64,
            mean_q,
        })
    }

    /// The actor's deterministic action for one observation: the squashed mean.
    pub fn act_mode(&self, obs: &[f64]) -> Result<Vec<f64>> {
        to_f64(&self.actor.mode(&matrix(obs, 1, obs.len(), DType::F32)?)?)
    }

    /// An action sampled from the actor for one observation.
    pub fn act_sampled(&self, obs: &[f64], rng: &mut impl Rng) -> Result<Vec<f64>> {
        let x = matrix(obs, 1, obs.len(), DType::F32)?;
        to_f64(&self.actor.sample(&x, &normal_noise(1, self.actor.act_dim(), rng)?)?.actions)
    }
}

/// One Adam step of `params` down the gradient of `loss`.
fn descend(params: &Params, adam: &mut Adam, loss: &Tensor) -> Result<()> {
    adam.descend_vars(params, &loss.backward()?)
}

/// Checkpoint I/O: tensors `sac.actor.*`, `sac.q<i>.*`, `sac.target<i>.*` and the optimisers'
/// `sac_adam.<actor|critic|alpha>.*`, metadata `sac.log_alpha`.
impl Sac {
    /// The nets under their checkpoint prefixes, each net of a stack named on its own
    /// (`sac.actor`, `sac.q0`, `sac.q1`, `sac.target0`, `sac.target1`).
    fn named_nets(&self) -> Vec<(&'static str, &StackedMlp, &'static [&'static str])> {
        vec![
            ("actor", &self.actor.net, &["sac.actor"]),
            ("q", &self.critic.q, &["sac.q0", "sac.q1"]),
            ("target", &self.critic.target, &["sac.target0", "sac.target1"]),
        ]
    }

    pub fn write_to(&self, ckpt: &mut crate::checkpoint::Checkpoint) -> Result<()> {
        for (_, net, prefixes) in self.named_nets() {
            for (name, shape, data) in net.named_particle_tensors()? {
                let (k, rest) = name.split_once('.').expect("named <k>.l<i>.<what>");
                ckpt.insert(format!("{}.{rest}", prefixes[k.parse::<usize>().expect("a net index")]), shape, data);
            }
        }
        for (name, adam) in [("actor", &self.actor_adam), ("critic", &self.critic_adam), ("alpha", &self.alpha_adam)] {
            ckpt.insert_vec(format!("sac_adam.{name}.m"), adam.m.clone());
            ckpt.insert_vec(format!("sac_adam.{name}.v"), adam.v.clone());
            ckpt.insert_vec(format!("sac_adam.{name}.t"), vec![adam.t as f64]);
        }
        ckpt.insert_vec("sac.log_alpha", vec![self.log_alpha]);
        ckpt.set_meta("sac", serde_json::to_string(&self.config).expect("SAC config serialises"));
        Ok(())
    }

    /// Rebuilds a learner written by [`Sac::write_to`] (its optimisers too, with `with_optimisers`).
    pub fn read_from(
        ckpt: &crate::checkpoint::Checkpoint,
        obs_dim: usize,
        act_dim: usize,
        path: &str,
        with_optimisers: bool,
    ) -> anyhow::Result<Self> {
        use crate::checkpoint::CheckpointError;
        let mismatch = |reason: String| CheckpointError::Mismatch { path: path.into(), reason };
        let config: SacConfig =
            serde_json::from_str(ckpt.meta("sac").ok_or_else(|| mismatch("no SAC config in its metadata".into()))?)
                .map_err(|e| mismatch(format!("SAC config does not parse: {e}")))?;
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let sac = Sac::new(obs_dim, act_dim, config, &mut rng)?;
        for (_, net, prefixes) in sac.named_nets() {
            let mut particles = Vec::new();
            for prefix in prefixes {
                let mut flat = Vec::new();
                for (i, w) in net.sizes().windows(2).enumerate() {
                    flat.extend_from_slice(ckpt.tensor(&format!("{prefix}.l{i}.weight"), w[0] * w[1], path)?);
                    flat.extend_from_slice(ckpt.tensor(&format!("{prefix}.l{i}.bias"), w[1], path)?);
                }
                particles.push(flat);
            }
            net.set_particles(&particles)?;
        }
        let mut sac = sac;
        sac.log_alpha = ckpt.tensor("sac.log_alpha", 1, path)?[0];
        if with_optimisers {
            for (name, adam) in
                [("actor", &mut sac.actor_adam), ("critic", &mut sac.critic_adam), ("alpha", &mut sac.alpha_adam)]
            {
                let n = adam.m.len();
                adam.m = ckpt.tensor(&format!("sac_adam.{name}.m"), n, path)?.to_vec();
                adam.v = ckpt.tensor(&format!("sac_adam.{name}.v"), n, path)?.to_vec();
                adam.t = ckpt.tensor(&format!("sac_adam.{name}.t"), 1, path)?[0] as u64;
            }
        }
        Ok(sac)
    }
}

/// The actor as plain arrays, for evaluation and serving: a ReLU MLP on the observation (with
/// the absorbing indicator, 0, appended where the learner used absorbing states), the squashed
/// mean (or a sample), mapped onto the env's bounds.
pub struct SquashedActor {
    /// (weight `[out × in]` row-major, bias) per layer.
    layers: Vec<(Vec<f64>, Vec<f64>)>,
    act_dim: usize,
    absorbing: bool,
    low: Vec<f64>,
    high: Vec<f64>,
}

impl SquashedActor {
    pub fn from_sac(sac: &Sac, low: &[f64], high: &[f64], absorbing: bool) -> Result<Self> {
        let flat = sac.actor.net.particles()?.remove(0);
        let mut layers = Vec::new();
        let mut offset = 0;
        for w in sac.actor.net.sizes().windows(2) {
            let (n_in, n_out) = (w[0], w[1]);
            layers
                .push((flat[offset..offset + n_in * n_out].to_vec(), flat[offset + n_in * n_out..][..n_out].to_vec()));
            offset += n_in * n_out + n_out;
        }
        Ok(Self { layers, act_dim: sac.actor.act_dim(), absorbing, low: low.to_vec(), high: high.to_vec() })
    }

    /// Mean and clamped log-std of the pre-squash Gaussian.
    fn gaussian(&self, obs: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut x = obs.to_vec();
        if self.absorbing {
            x.push(0.0);
        }
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let inputs = x.len();
            let mut y: Vec<f64> = b
                .iter()
                .enumerate()
                .map(|(o, bo)| bo + w[o * inputs..(o + 1) * inputs].iter().zip(&x).map(|(a, c)| a * c).sum::<f64>())
                .collect();
            if i + 1 < self.layers.len() {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            x = y;
        }
        let log_std = x[self.act_dim..].iter().map(|v| v.clamp(LOG_STD_MIN, LOG_STD_MAX)).collect();
        x.truncate(self.act_dim);
        (x, log_std)
    }
}

impl crate::eval::Actor for SquashedActor {
    fn act(&self, obs: &[f64], noise: Option<&mut rand_chacha::ChaCha8Rng>) -> std::result::Result<Vec<f64>, String> {
        let (mean, log_std) = self.gaussian(obs);
        let u: Vec<f64> = match noise {
            None => mean,
            Some(rng) => {
                mean.iter().zip(&log_std).map(|(m, s)| m + s.exp() * rng.sample::<f64, _>(StandardNormal)).collect()
            }
        };
        let squashed: Vec<f64> = u.iter().map(|v| v.tanh()).collect();
        Ok(to_env(&squashed, &self.low, &self.high))
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    /// A tiny learner: 2-d observations, 1-d actions, one hidden layer of 3.
    fn tiny() -> Sac {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let config = SacConfig { hidden: vec![3], batch: 4, initial_alpha: 0.3, ..SacConfig::default() };
        Sac::new(2, 1, config, &mut rng).unwrap()
    }

    /// Net `k` of a stack of ReLU MLPs on one row, from its parameters, in f64.
    fn forward(net: &StackedMlp, k: usize, x: &[f64]) -> Vec<f64> {
        let theta = net.particles().unwrap().remove(k);
        let (mut h, mut offset) = (x.to_vec(), 0);
        let layers = net.sizes().len() - 1;
        for (i, w) in net.sizes().windows(2).enumerate() {
            let (n_in, n_out) = (w[0], w[1]);
            let (weight, bias) = (&theta[offset..offset + n_in * n_out], &theta[offset + n_in * n_out..][..n_out]);
            offset += n_in * n_out + n_out;
            h = (0..n_out).map(|o| bias[o] + (0..n_in).map(|j| weight[o * n_in + j] * h[j]).sum::<f64>()).collect();
            if i + 1 < layers {
                h.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
        h
    }

    /// log N(u; μ, σ) − log(1 − tanh²(u)), written out.
    fn log_prob(u: f64, mean: f64, log_std: f64) -> f64 {
        let z = (u - mean) / log_std.exp();
        -0.5 * z * z - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln() - (1.0 - u.tanh().powi(2)).ln()
    }

    /// A minibatch, with its observations, actions, rewards, next observations and discounts.
    type Fixture = (SacBatch, Vec<[f64; 2]>, Vec<f64>, Vec<f64>, Vec<[f64; 2]>, Vec<f64>);

    /// Row 2 ends its episode by default; `bootstrap_all` bootstraps every row (as absorbing
    /// states do).
    fn batch_with(bootstrap_all: bool) -> Fixture {
        let obs = vec![[0.3, -1.2], [1.5, 0.2], [-0.7, 0.9], [0.0, 0.4]];
        let actions = vec![0.5, -0.25, 0.9, -0.8];
        let rewards = vec![1.0, -0.5, 0.25, 2.0];
        let next = vec![[0.1, 0.1], [-1.0, 0.5], [0.6, -0.3], [2.0, 1.0]];
        let discounts = vec![0.99, 0.99, if bootstrap_all { 0.99 } else { 0.0 }, 0.99];
        let b = SacBatch::new(
            &f32s(&obs.concat()),
            &f32s(&actions),
            &f32s(&rewards),
            &f32s(&next.concat()),
            &f32s(&discounts),
            4,
        )
        .unwrap();
        (b, obs, actions, rewards, next, discounts)
    }

    fn batch() -> Fixture {
        batch_with(false)
    }

    fn f32s(v: &[f64]) -> Vec<f32> {
        v.iter().map(|&x| x as f32).collect()
    }

    /// SAC's closed forms on the fixture, computed from the nets' parameters in f64: the critics'
    /// targets and loss, the actor's loss and the temperature's gradient. `live` and `next_live`
    /// mark decision states (1) and absorbing ones (0): from an absorbing s' the target takes
    /// Q̄(s', 0) and no entropy term, and only decision states enter the actor's loss and the
    /// temperature's gradient.
    struct ClosedForms {
        targets: Vec<f64>,
        critic: f64,
        actor: f64,
        alpha_gradient: f64,
    }

    fn closed_forms(
        sac: &Sac,
        fixture: &Fixture,
        live: [f64; 4],
        next_live: [f64; 4],
        eps: [[f32; 4]; 2],
    ) -> ClosedForms {
        let (_, obs, actions, rewards, next, discounts) = fixture;
        let alpha = sac.alpha();
        let squash = |o: &[f64], e: f32| {
            let out = forward(&sac.actor.net, 0, o);
            let log_std = out[1].clamp(LOG_STD_MIN, LOG_STD_MAX);
            let u = out[0] + log_std.exp() * f64::from(e);
            (u.tanh(), log_prob(u, out[0], log_std))
        };
        let q = |nets: &StackedMlp, o: &[f64], a: f64| -> [f64; 2] {
            let x = [o[0], o[1], a];
            [forward(nets, 0, &x)[0], forward(nets, 1, &x)[0]]
        };
        let mut targets = Vec::new();
        let (mut critic, mut actor, mut sum_log_prob) = (0.0, 0.0, 0.0);
        let decisions: f64 = live.iter().sum();
        for i in 0..4 {
            let (a_next, lp_next) = squash(&next[i], eps[0][i]);
            let soft = if next_live[i] == 1.0 {
                let [t1, t2] = q(&sac.critic.target, &next[i], a_next);
                t1.min(t2) - alpha * lp_next
            } else {
                let [t1, t2] = q(&sac.critic.target, &next[i], 0.0);
                t1.min(t2)
            };
            targets.push(rewards[i] + discounts[i] * soft);
            let [q1, q2] = q(&sac.critic.q, &obs[i], actions[i]);
            critic += 0.5 * ((q1 - targets[i]).powi(2) + (q2 - targets[i]).powi(2)) / 4.0;
            if live[i] == 1.0 {
                let (a, lp) = squash(&obs[i], eps[1][i]);
                let [p1, p2] = q(&sac.critic.q, &obs[i], a);
                actor += (alpha * lp - p1.min(p2)) / decisions;
                sum_log_prob += lp;
            }
        }
        // d/d log α of −log α · (log π + H̄), averaged: −(mean log π + H̄), with H̄ = −|A| = −1.
        ClosedForms { targets, critic, actor, alpha_gradient: -(sum_log_prob / decisions - 1.0) }
    }

    const EPS: [[f32; 4]; 2] = [[0.4, -1.3, 0.05, 2.2], [-0.6, 0.8, 1.7, -0.1]];

    /// zoo's target, losses and temperature gradient on `batch` against `want`.
    fn assert_matches(sac: &Sac, batch: &SacBatch, want: &ClosedForms) {
        let noise = |e: &[f32]| Tensor::from_slice(e, (4, 1), &DEVICE).unwrap();
        let close = |got: f64, want: f64, what: &str| {
            assert!((got - want).abs() < 1e-5 * want.abs().max(1.0), "{what}: {got} vs {want}");
        };
        let target = sac.critic_target(batch, &noise(&EPS[0])).unwrap();
        for (got, want) in to_f64(&target).unwrap().iter().zip(&want.targets) {
            close(*got, *want, "target");
        }
        close(scalar(&sac.critic_loss(batch, &target).unwrap().0).unwrap(), want.critic, "critic loss");
        let live = batch.absorbing.as_ref().map(|rows| &rows.live);
        let (loss, lp) = sac.actor_loss(&batch.obs, live, &noise(&EPS[1])).unwrap();
        close(scalar(&loss).unwrap(), want.actor, "actor loss");
        close(sac.alpha_gradient(&lp), want.alpha_gradient, "alpha gradient");
    }

    /// The critics' target and loss, the actor's loss and the temperature's gradient against
    /// SAC's closed forms.
    #[test]
    fn sac_losses_and_temperature_match_their_closed_forms() {
        let (sac, fixture) = (tiny(), batch());
        let want = closed_forms(&sac, &fixture, [1.0; 4], [1.0; 4], EPS);
        assert_matches(&sac, &fixture.0, &want);
    }

    /// With absorbing states: row 1 steps into the absorbing state and row 3 is the absorbing
    /// state's loop; both are bootstrapped. Their targets take the zero action with no entropy
    /// term, and row 3 leaves the actor's loss and the temperature's gradient.
    #[test]
    fn an_absorbing_state_takes_the_zero_action_and_trains_neither_actor_nor_temperature() {
        let sac = tiny();
        let (live, next_live) = ([1.0, 1.0, 1.0, 0.0], [1.0, 0.0, 1.0, 0.0]);
        let (b, obs, actions, rewards, next, discounts) = batch_with(true);
        let b = b.with_absorbing(&f32s(&live), &f32s(&next_live)).unwrap();
        let fixture = (b, obs, actions, rewards, next, discounts);
        let want = closed_forms(&sac, &fixture, live, next_live, EPS);
        let everywhere = closed_forms(&sac, &fixture, [1.0; 4], [1.0; 4], EPS);
        // The masks change what they should, so this test can tell them apart.
        assert!((want.targets[1] - everywhere.targets[1]).abs() > 1e-3 && (want.actor - everywhere.actor).abs() > 1e-3);
        assert_matches(&sac, &fixture.0, &want);
    }

    /// One update: α moves by Adam's first step, lr against its gradient's sign, and each target
    /// parameter becomes (1 − τ) of itself plus τ of its critic's (updated) parameter.
    #[test]
    fn an_update_steps_the_temperature_and_polyak_averages_the_targets() {
        let mut sac = tiny();
        let (batch, ..) = batch();
        let before = sac.log_alpha;
        let targets_before: Vec<f64> = flat(&sac.critic.target);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        sac.update(&batch, &mut rng).unwrap();
        let moved = sac.log_alpha - before;
        assert!((moved.abs() - sac.config.alpha_lr).abs() < 1e-9, "log α moved by {moved}");
        let (tau, critics) = (sac.config.tau, flat(&sac.critic.q));
        let targets = flat(&sac.critic.target);
        for ((t, t0), q) in targets.iter().zip(&targets_before).zip(&critics) {
            let want = (1.0 - tau) * t0 + tau * q;
            assert!((t - want).abs() < 1e-6, "target {t} vs {want}");
        }
    }

    fn flat(m: &StackedMlp) -> Vec<f64> {
        m.particles().unwrap().concat()
    }

    /// The squashed log-density's correction, −Σ log(1 − tanh²(u)), against central differences
    /// of tanh (the log of the Jacobian of a = tanh(u)), and against the closed form where tanh
    /// rounds to ±1 and the naive log(1 − tanh²) would be −∞.
    #[test]
    fn the_tanh_correction_of_the_log_density_matches_finite_differences() {
        let t = |v: &[f64]| Tensor::from_slice(v, (1, v.len()), &DEVICE).unwrap();
        let (mean, log_std) = ([0.2, -0.4, 1.0], [-0.3, 0.1, 0.5]);
        for u in [[-2.5, 0.0, 1.3], [0.7, -6.0, 4.0], [3.0, 2.0, -1.0]] {
            let got = to_f64(&squashed_log_prob(&t(&u), &t(&mean), &t(&log_std)).unwrap()).unwrap()[0];
            let h = 1e-5;
            let want: f64 = (0..3)
                .map(|j| {
                    let z = (u[j] - mean[j]) / f64::exp(log_std[j]);
                    let gaussian = -0.5 * z * z - log_std[j] - 0.5 * (2.0 * std::f64::consts::PI).ln();
                    let dtanh = ((u[j] + h).tanh() - (u[j] - h).tanh()) / (2.0 * h);
                    gaussian - dtanh.ln()
                })
                .sum();
            assert!((got - want).abs() < 1e-6, "u {u:?}: {got} vs {want}");
        }
        // At u = 30, 1 − tanh²(u) rounds to 0; log(sech²u) = log 4 − 2u − 2 log(1 + e^{−2u}).
        let u = 30.0;
        let got = to_f64(&squashed_log_prob(&t(&[u]), &t(&[0.0]), &t(&[0.0])).unwrap()).unwrap()[0];
        let want = -0.5 * u * u - 0.5 * (2.0 * std::f64::consts::PI).ln() - (4f64.ln() - 2.0 * u);
        assert!(got.is_finite() && (got - want).abs() < 1e-9, "{got} vs {want}");
    }

    /// Three gradient steps against Stable-Baselines3's own `SAC.train` on the same nets,
    /// minibatches and reparameterisation noise (tests/fixtures/make_sac_reference.py): the
    /// actor, both critics, their targets and the temperature after each step. SB3 takes the
    /// temperature's step first and zoo last, from the same log-densities; its log-density's
    /// tanh term adds 1e-6 inside the log, which moves nothing here beyond f32 rounding.
    #[test]
    fn three_updates_match_stable_baselines3() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/sac_sb3_reference.safetensors");
        let fixture = candle_core::safetensors::load(path, &DEVICE).unwrap();
        let values = |name: &str| -> Vec<f64> {
            let t = fixture.get(name).unwrap_or_else(|| panic!("{name} is in the fixture"));
            t.flatten_all().unwrap().to_dtype(DType::F64).unwrap().to_vec1().unwrap()
        };
        let values_f32 = |name: &str| f32s(&values(name));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let config = SacConfig {
            hidden: vec![8, 8],
            gamma: 0.99,
            tau: 0.05,
            batch: 16,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 1e-3,
            initial_alpha: 0.5,
            ..SacConfig::default()
        };
        let mut sac = Sac::new(4, 2, config, &mut rng).unwrap();
        sac.actor.net.set_particles(&[values("init.actor")]).unwrap();
        let critics = [values("init.q0"), values("init.q1")];
        sac.critic.q.set_particles(&critics).unwrap();
        sac.critic.target.set_particles(&critics).unwrap();
        let close = |got: &[f64], want: &[f64], what: &str| {
            assert_eq!(got.len(), want.len(), "{what}");
            let worst = got.iter().zip(want).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max);
            assert!(worst < 2e-6, "{what}: off by up to {worst}");
        };
        for step in 0..3 {
            let at = |name: &str| format!("step{step}.{name}");
            let discounts: Vec<f32> = values_f32(&at("dones")).iter().map(|d| 0.99 * (1.0 - d)).collect();
            let batch = SacBatch::new(
                &values_f32(&at("obs")),
                &values_f32(&at("actions")),
                &values_f32(&at("rewards")),
                &values_f32(&at("next_obs")),
                &discounts,
                16,
            )
            .unwrap();
            let noise = |name: &str| Tensor::from_vec(values_f32(&at(name)), (16, 2), &DEVICE).unwrap();
            let before = flat(&sac.actor.net);
            sac.update_with_noise(&batch, &noise("next_noise"), &noise("noise")).unwrap();
            let after = flat(&sac.actor.net);
            // Most actor parameters moved (those behind a ReLU unit dead on every row cannot), so
            // the comparison below is not of two unmoved nets.
            let moved = before.iter().zip(&after).filter(|(b, a)| (*b - *a).abs() > 1e-5).count();
            assert!(moved * 2 > after.len(), "step {step}: {moved} of {} actor parameters moved", after.len());
            close(&after, &values(&at("actor")), &format!("step {step}: actor"));
            let (q, targets) = (sac.critic.q.particles().unwrap(), sac.critic.target.particles().unwrap());
            for i in 0..2 {
                close(&q[i], &values(&at(&format!("q{i}"))), &format!("step {step}: critic {i}"));
                close(&targets[i], &values(&at(&format!("target{i}"))), &format!("step {step}: target {i}"));
            }
            close(&[sac.log_alpha], &values(&at("log_alpha")), &format!("step {step}: log alpha"));
        }
    }
}
