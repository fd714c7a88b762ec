//! The discriminator particles φ_1..φ_K and the predictive cost.
//!
//! Each particle is a tanh MLP on the normalised pair [s, a] that outputs a logit l; σ(l) is
//! the probability that the pair came from the expert (label 1; the agent's label is 0). In the
//! paper's notation D_φ(s, a) = 1 − σ(l) is the probability of the agent, so
//! - log D = −softplus(l) and log(1 − D) = −softplus(−l);
//! - the predictive cost (eq. 22) is (1/K) Σ_k log D_k(s, a), and the policy's reward its
//!   negation (1/K) Σ_k softplus(l_k).

use candle_core::{D, DType, Result, Tensor};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::svgd::Svgd;
use crate::nn::{RunningNorm, StackedMlp, StdFloor, matrix, to_f64};

/// How the log-likelihood of the discriminator parameters is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Likelihood {
    /// The surrogate objective (eq. 14/17): the plain sum over transitions of log D on agent
    /// pairs and log(1 − D) on expert pairs.
    Surrogate,
    /// Eq. 19: log-sum-exp over trajectories of each trajectory's summed log-likelihood,
    /// separately for agent and expert trajectories. The agent's trajectories are pieces of
    /// episodes cut at the batch's edges, each weighed to a common length (see [`Pairs`]).
    LogSumExp,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscConfig {
    pub particles: usize,
    pub hidden: Vec<usize>,
    pub lr: f64,
    /// SVGD steps per iteration (Algorithm 1's inner loop).
    pub updates: usize,
    /// Weight of the mean Bernoulli entropy of the logits, added to the objective.
    pub entropy_bonus: f64,
    pub likelihood: Likelihood,
    /// σ of an isotropic Gaussian prior N(0, σ² I) on each particle; `None` is uninformative.
    pub prior_std: Option<f64>,
    /// Average each class's surrogate log-likelihood over its pairs, as Ho & Ermon and baselines
    /// do, instead of summing it, as the BGAIL authors do. Sums suit batches of about equal
    /// size; vanilla GAIL's 50 000 agent pairs against ~1 250 sub-sampled expert pairs need
    /// means, or the agent class outweighs the expert's 40 to 1. (Absent in configs written
    /// before it existed: sums.)
    #[serde(default)]
    pub class_means: bool,
    /// The input normaliser's std floor (absent in configs written before it existed).
    #[serde(default)]
    pub norm_floor: StdFloor,
    /// λ of a gradient penalty on each particle's logit (Gulrajani et al. 2017, as DAC uses):
    /// −λ E[(‖∇ₓ l(x̂)‖ − 1)²] at points x̂ between agent and expert pairs; absent is none.
    #[serde(default)]
    pub gradient_penalty: Option<f64>,
}

impl Default for DiscConfig {
    /// The BGAIL authors' settings (their code; the presets, `models/<task>.toml`, hold the same),
    /// with the presets' normaliser floor.
    fn default() -> Self {
        Self {
            particles: 5,
            hidden: vec![100, 100],
            lr: 0.01,
            updates: 5,
            entropy_bonus: 1e-3,
            likelihood: Likelihood::Surrogate,
            prior_std: None,
            class_means: false,
            norm_floor: StdFloor::default(),
            gradient_penalty: None,
        }
    }
}

/// A batch of labelled pairs for the likelihood: raw inputs and, for eq. 19, the trajectory
/// segments (index lists) they form.
pub struct Pairs<'a> {
    pub obs: &'a [f64],
    pub actions: &'a [f64],
    pub segments: &'a [Vec<usize>],
    /// Where the segments are the agent's (episodes carry across batches, so most are pieces cut
    /// at the batch's edges), eq. 19 weighs each segment n by `length / |n|`: it stands for a
    /// whole episode of this length at its per-step mean. A plain sum would let the shortest
    /// segment, whose sum is the least negative, decide the log-sum-exp. Episodes that end inside
    /// the batch are weighed too: they share one log-sum-exp with the pieces, and a 20-step fall
    /// summed as it is would decide it against pieces that stand for 1000-step episodes (tested
    /// in `eq19_weighs_pieces_of_episodes_so_their_length_does_not_decide`). `None` sums complete
    /// trajectories as they are (the expert's).
    pub piece_length: Option<f64>,
}

impl<'a> Pairs<'a> {
    /// Complete trajectories (or, for the surrogate, any pairs).
    pub fn new(obs: &'a [f64], actions: &'a [f64], segments: &'a [Vec<usize>]) -> Self {
        Self { obs, actions, segments, piece_length: None }
    }
}

/// The cost of a batch of pairs under every particle.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictiveCost {
    /// (1/K) Σ_k log D_k, per pair.
    pub cost: Vec<f64>,
    /// log D_k per pair, row-major `[pairs × K]`.
    pub particles: Vec<f64>,
    /// The standard deviation of log D_k across the particles, per pair.
    pub std: Vec<f64>,
    pub k: usize,
}

impl PredictiveCost {
    /// The policy's reward: the negated cost.
    pub fn reward(&self) -> Vec<f64> {
        self.cost.iter().map(|c| -c).collect()
    }

    /// The mean over pairs of the particles' disagreement.
    pub fn mean_std(&self) -> f64 {
        self.std.iter().sum::<f64>() / self.std.len().max(1) as f64
    }
}

/// What one SVGD step saw.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DiscStats {
    /// Mean binary cross-entropy over agent and expert pairs, averaged over particles.
    pub loss: f64,
    /// Mean probability the particles give the expert's pairs of being expert's.
    pub expert_accuracy: f64,
    /// Mean probability they give the agent's pairs of being the agent's.
    pub agent_accuracy: f64,
    pub bandwidth: f64,
}

pub struct Discriminator {
    pub config: DiscConfig,
    pub nets: StackedMlp,
    /// Running statistics of [s, a] over agent and expert pairs.
    pub norm: RunningNorm,
    pub svgd: Svgd,
    obs_dim: usize,
    act_dim: usize,
}

/// softplus(x) = log(1 + eˣ), computed without overflow.
fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// log Σ exp over the last axis.
fn logsumexp(x: &Tensor) -> Result<Tensor> {
    let max = x.max_keepdim(D::Minus1)?.detach();
    x.broadcast_sub(&max)?.exp()?.sum_keepdim(D::Minus1)?.log()?.add(&max)?.squeeze(D::Minus1)
}

impl Discriminator {
    pub fn new(obs_dim: usize, act_dim: usize, config: DiscConfig, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        if config.class_means && config.likelihood == Likelihood::LogSumExp {
            candle_core::bail!("class means apply to the surrogate likelihood only, not to eq. 19's log-sum-exp");
        }
        // The authors initialise the logit layer at scale √2.
        let nets = StackedMlp::new(config.particles, obs_dim + act_dim, &config.hidden, 1, 2f64.sqrt(), dtype, rng)?;
        let svgd = Svgd::new(config.particles, nets.particle_len(), config.lr);
        let norm = RunningNorm::new(obs_dim + act_dim, config.norm_floor);
        Ok(Self { config, nets, norm, svgd, obs_dim, act_dim })
    }

    pub fn k(&self) -> usize {
        self.nets.k
    }

    /// (observation width, action width) of the pairs the particles read.
    pub fn input_dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// Normalised [s, a] rows as a tensor.
    fn inputs(&self, obs: &[f64], actions: &[f64]) -> Result<Tensor> {
        let n = obs.len() / self.obs_dim;
        let mut rows = Vec::with_capacity(n * (self.obs_dim + self.act_dim));
        for (o, a) in obs.chunks(self.obs_dim).zip(actions.chunks(self.act_dim)) {
            rows.extend_from_slice(o);
            rows.extend_from_slice(a);
        }
        self.norm.normalize_in_place(&mut rows);
        matrix(&rows, n, self.obs_dim + self.act_dim, self.nets.dtype())
    }

    /// Merges pairs into the input normaliser's statistics.
    pub fn update_norm(&mut self, obs: &[f64], actions: &[f64]) {
        let mut rows = Vec::with_capacity(obs.len() + actions.len());
        for (o, a) in obs.chunks(self.obs_dim).zip(actions.chunks(self.act_dim)) {
            rows.extend_from_slice(o);
            rows.extend_from_slice(a);
        }
        self.norm.update(&rows);
    }

    /// Logits of every particle, `[K, B]`.
    fn logits(&self, x: &Tensor) -> Result<Tensor> {
        self.nets.forward_shared(x)?.squeeze(D::Minus1)
    }

    /// Every particle's logit l_k of raw (obs, action) pairs, row-major `[pairs × K]`.
    pub fn particle_logits(&self, obs: &[f64], actions: &[f64]) -> Result<Vec<f64>> {
        let k = self.k();
        let l = to_f64(&self.logits(&self.inputs(obs, actions)?)?)?;
        let n = l.len() / k;
        Ok((0..n).flat_map(|i| (0..k).map(move |j| (i, j))).map(|(i, j)| l[j * n + i]).collect())
    }

    /// The predictive cost of raw (obs, action) pairs (eq. 22).
    pub fn predictive_cost(&self, obs: &[f64], actions: &[f64]) -> Result<PredictiveCost> {
        let k = self.k();
        let log_d = to_f64(&softplus(&self.logits(&self.inputs(obs, actions)?)?)?.neg()?)?;
        let n = log_d.len() / k;
        let mut particles = vec![0.0; n * k];
        let (mut cost, mut std) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let row: Vec<f64> = (0..k).map(|j| log_d[j * n + i]).collect();
            let mean = row.iter().sum::<f64>() / k as f64;
            cost[i] = mean;
            std[i] = (row.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / k as f64).sqrt();
            particles[i * k..(i + 1) * k].copy_from_slice(&row);
        }
        Ok(PredictiveCost { cost, particles, std, k })
    }

    /// Each particle's log-likelihood of the labels (agent pairs are the agent's, expert pairs
    /// the expert's) plus the entropy bonus, `[K]`.
    pub fn objective(&self, agent: &Pairs, expert: &Pairs) -> Result<(Tensor, DiscStats)> {
        // Both sets of pairs go through the particles in one batched pass.
        let na = agent.obs.len() / self.obs_dim;
        let ne = expert.obs.len() / self.obs_dim;
        let inputs =
            Tensor::cat(&[self.inputs(agent.obs, agent.actions)?, self.inputs(expert.obs, expert.actions)?], 0)?;
        let all = self.logits(&inputs)?;
        let (la, le) = (all.narrow(1, 0, na)?, all.narrow(1, na, ne)?);
        // log D on agent pairs, log(1 − D) on expert pairs: per pair, [K, B].
        let ll_agent = softplus(&la)?.neg()?;
        let ll_expert = softplus(&le.neg()?)?.neg()?;
        let sum_over = |ll: &Tensor, pairs: &Pairs| -> Result<Tensor> {
            match self.config.likelihood {
                Likelihood::Surrogate if self.config.class_means => ll.mean(D::Minus1),
                Likelihood::Surrogate => ll.sum(D::Minus1),
                Likelihood::LogSumExp => {
                    let weights = segment_matrix(pairs.segments, pairs.piece_length, ll.dim(1)?, ll.dtype())?;
                    logsumexp(&ll.matmul(&weights)?)
                }
            }
        };
        // Bernoulli entropy from logits: (1 − σ(l))·l + softplus(−l), with 1 − σ(l) = e^−softplus(l).
        let entropy = (softplus(&all)?.neg()?.exp()?.mul(&all)? + softplus(&all.neg()?)?)?.mean(D::Minus1)?;
        let mut objective =
            ((sum_over(&ll_agent, agent)? + sum_over(&ll_expert, expert)?)? + (entropy * self.config.entropy_bonus)?)?;
        if let Some(lambda) = self.config.gradient_penalty {
            // λ weighs the penalty against a class's mean log-likelihood, as in DAC's loss; a
            // summed likelihood carries it once per pair.
            let per_pair = if self.config.class_means { 1.0 } else { na.min(ne) as f64 };
            let seed = agent.obs.iter().fold(na as u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3));
            let penalty = self.gradient_penalty(&inputs.narrow(0, 0, na)?, &inputs.narrow(0, na, ne)?, seed)?;
            objective = (objective - (penalty * (lambda * per_pair))?)?;
        }

        let bce = (ll_agent.sum_all()?.neg()?.to_dtype(DType::F64)?.to_scalar::<f64>()? / na as f64
            + ll_expert.sum_all()?.neg()?.to_dtype(DType::F64)?.to_scalar::<f64>()? / ne as f64)
            / (2.0 * self.k() as f64);
        let mean_prob = |ll: &Tensor| -> Result<f64> { Ok(to_f64(&ll.exp()?.mean_all()?)?[0]) };
        let stats = DiscStats {
            loss: bce,
            agent_accuracy: mean_prob(&ll_agent)?,
            expert_accuracy: mean_prob(&ll_expert)?,
            bandwidth: 0.0,
        };
        Ok((objective, stats))
    }

    /// Each particle's E[(‖∇ₓ l(x̂)‖ − 1)²], `[K]`, at x̂ = ε a + (1 − ε) e for the i-th agent
    /// and expert rows (normalised), ε uniform per row from a stream seeded by the agent batch's
    /// content, so that a resumed run draws the same ε without any state of its own.
    fn gradient_penalty(&self, agent: &Tensor, expert: &Tensor, seed: u64) -> Result<Tensor> {
        let n = agent.dim(0)?.min(expert.dim(0)?);
        let (a, e) = (agent.narrow(0, 0, n)?, expert.narrow(0, 0, n)?);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        let eps: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
        let eps = matrix(&eps, n, 1, a.dtype())?;
        let mixed = (a.broadcast_mul(&eps)? + e.broadcast_mul(&(eps.affine(-1.0, 1.0))?)?)?;
        self.nets.input_gradient_penalty(&mixed)
    }

    /// ∇ log p(φ_k | data) for each particle: the likelihood's gradient plus the prior's.
    pub fn grad_log_posterior(&self, agent: &Pairs, expert: &Pairs) -> Result<(Vec<Vec<f64>>, DiscStats)> {
        let (objective, stats) = self.objective(agent, expert)?;
        // The particles' objectives are independent, so one backward pass of their sum gives
        // each particle its own gradient.
        let mut grads = self.nets.particle_grads(&objective.sum_all()?.backward()?)?;
        if let Some(sigma) = self.config.prior_std {
            for (g, p) in grads.iter_mut().zip(self.nets.particles()?) {
                g.iter_mut().zip(p).for_each(|(g, p)| *g -= p / (sigma * sigma));
            }
        }
        Ok((grads, stats))
    }

    /// One SVGD step of the particles towards the posterior (Algorithm 1, lines 7–10).
    pub fn svgd_step(&mut self, agent: &Pairs, expert: &Pairs) -> Result<DiscStats> {
        let (grads, mut stats) = self.grad_log_posterior(agent, expert)?;
        let mut particles = self.nets.particles()?;
        stats.bandwidth = self.svgd.svgd_step(&mut particles, &grads);
        self.nets.set_particles(&particles)?;
        Ok(stats)
    }
}

/// `[B, S]`, nonzero where pair b belongs to segment s: multiplying per-pair values by it sums
/// them per trajectory. The weight is 1, or `length / |s|` for pieces of episodes.
fn segment_matrix(segments: &[Vec<usize>], piece_length: Option<f64>, pairs: usize, dtype: DType) -> Result<Tensor> {
    let mut m = vec![0.0; pairs * segments.len()];
    for (s, seg) in segments.iter().enumerate() {
        let w = piece_length.map_or(1.0, |l| l / seg.len() as f64);
        for &b in seg {
            m[b * segments.len() + s] = w;
        }
    }
    matrix(&m, pairs, segments.len(), dtype)
}

/// Checkpoint I/O: tensors `disc.<k>.l<i>.{weight,bias}`, `disc_norm.*` and `disc_adam.<k>.*`.
impl Discriminator {
    pub fn write_to(&self, ckpt: &mut crate::checkpoint::Checkpoint) -> Result<()> {
        for (name, shape, data) in self.nets.named_particle_tensors()? {
            ckpt.insert(format!("disc.{name}"), shape, data);
        }
        ckpt.insert_vec("disc_norm.mean", self.norm.mean.clone());
        ckpt.insert_vec("disc_norm.var", self.norm.var.clone());
        ckpt.insert_vec("disc_norm.count", vec![self.norm.count]);
        for (k, adam) in self.svgd.adams.iter().enumerate() {
            ckpt.insert_vec(format!("disc_adam.{k}.m"), adam.m.clone());
            ckpt.insert_vec(format!("disc_adam.{k}.v"), adam.v.clone());
            ckpt.insert_vec(format!("disc_adam.{k}.t"), vec![adam.t as f64]);
        }
        Ok(())
    }

    /// Rebuilds the particles written by [`Discriminator::write_to`] (with their optimiser state
    /// when `with_optimiser`).
    pub fn read_from(
        ckpt: &crate::checkpoint::Checkpoint,
        path: &str,
        config: DiscConfig,
        (obs_dim, act_dim): (usize, usize),
        dtype: DType,
        with_optimiser: bool,
    ) -> anyhow::Result<Self> {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let mut disc = Discriminator::new(obs_dim, act_dim, config, dtype, &mut rng)?;
        let particles: Vec<Vec<f64>> = (0..disc.k())
            .map(|k| -> anyhow::Result<Vec<f64>> {
                let mut flat = Vec::new();
                for (i, w) in disc.nets.sizes().windows(2).enumerate() {
                    flat.extend_from_slice(ckpt.tensor(&format!("disc.{k}.l{i}.weight"), w[0] * w[1], path)?);
                    flat.extend_from_slice(ckpt.tensor(&format!("disc.{k}.l{i}.bias"), w[1], path)?);
                }
                Ok(flat)
            })
            .collect::<anyhow::Result<_>>()?;
        disc.nets.set_particles(&particles)?;
        let d = disc.norm.dim();
        disc.norm.mean = ckpt.tensor("disc_norm.mean", d, path)?.to_vec();
        disc.norm.var = ckpt.tensor("disc_norm.var", d, path)?.to_vec();
        disc.norm.count = ckpt.tensor("disc_norm.count", 1, path)?[0];
        if with_optimiser {
            let n = disc.nets.particle_len();
            for (k, adam) in disc.svgd.adams.iter_mut().enumerate() {
                adam.m = ckpt.tensor(&format!("disc_adam.{k}.m"), n, path)?.to_vec();
                adam.v = ckpt.tensor(&format!("disc_adam.{k}.v"), n, path)?.to_vec();
                adam.t = ckpt.tensor(&format!("disc_adam.{k}.t"), 1, path)?[0] as u64;
            }
        }
        Ok(disc)
    }
}

/// The setting a `--gradient-penalty λ` flag asks for: λ must be finite and ≥ 0, and λ = 0 is no
/// penalty at all, so that it costs nothing rather than computing a term multiplied by zero.
pub fn gradient_penalty_from_flag(lambda: f64) -> anyhow::Result<Option<f64>> {
    anyhow::ensure!(lambda.is_finite() && lambda >= 0.0, "--gradient-penalty must be a finite λ ≥ 0, got {lambda}");
    Ok((lambda > 0.0).then_some(lambda))
}
