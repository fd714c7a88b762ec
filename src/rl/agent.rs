//! The policy, value net and observation normaliser, and one policy-improvement step on a
//! rollout: GAE on the given rewards, a TRPO step, then value fitting.

use candle_core::{DType, Result};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::gae;
use super::rollout::Rollout;
use super::trpo::{TrpoConfig, TrpoStats, trpo_step};
use super::value::{fit_value, predict};
use crate::nn::inference::PolicyWeights;
use crate::nn::{Adam, GaussianPolicy, Mlp, RunningNorm, StdFloor, matrix, vector};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    pub policy_hidden: Vec<usize>,
    pub value_hidden: Vec<usize>,
    /// State-dependent log σ (one head for μ and log σ) or a learned constant.
    pub state_dependent_std: bool,
    pub gamma: f64,
    pub lambda: f64,
    pub trpo: TrpoConfig,
    pub value_lr: f64,
    pub value_epochs: usize,
    pub value_minibatch: usize,
    /// The observation normaliser's std floor (absent in configs written before it existed).
    #[serde(default)]
    pub norm_floor: StdFloor,
}

impl Default for AgentConfig {
    /// The BGAIL authors' settings (their code; the presets, `models/<task>.toml`, hold the same),
    /// with the presets' normaliser floor: the epsilon floor their runs were made with, which a
    /// config without the field also means (the authors' floor measured no better on Hopper and
    /// Ant, see results/README.md).
    fn default() -> Self {
        Self {
            policy_hidden: vec![100, 100],
            value_hidden: vec![100, 100],
            state_dependent_std: true,
            gamma: 0.995,
            lambda: 0.97,
            trpo: TrpoConfig::default(),
            value_lr: 1e-3,
            value_epochs: 5,
            // The authors' code; the presets agree.
            value_minibatch: 64,
            norm_floor: StdFloor::default(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateStats {
    pub trpo: TrpoStats,
    pub value_loss: f64,
}

pub struct Agent {
    pub config: AgentConfig,
    pub policy: GaussianPolicy,
    pub value: Mlp,
    pub value_adam: Adam,
    pub obs_norm: RunningNorm,
    pub dtype: DType,
}

impl Agent {
    pub fn new(obs_dim: usize, act_dim: usize, config: AgentConfig, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        let policy =
            GaussianPolicy::new(obs_dim, act_dim, &config.policy_hidden, config.state_dependent_std, dtype, rng)?;
        let value = Mlp::new(obs_dim, &config.value_hidden, 1, 1.0, dtype, rng)?;
        let value_adam = Adam::new(crate::nn::Params::new(value.named_vars()).len(), config.value_lr);
        let obs_norm = RunningNorm::new(obs_dim, config.norm_floor);
        Ok(Self { config, policy, value, value_adam, obs_norm, dtype })
    }

    /// A snapshot of the policy for acting.
    pub fn policy_weights(&self) -> Result<PolicyWeights> {
        PolicyWeights::from_policy(&self.policy)
    }

    /// Improves the policy on `rollout`, scored by `rewards` (the env's or a learned cost's).
    pub fn update(&mut self, rollout: &Rollout, rewards: &[f64], rng: &mut impl Rng) -> Result<UpdateStats> {
        let (n, obs_dim, act_dim) = (rollout.len(), rollout.obs_dim, rollout.act_dim);
        assert_eq!(rewards.len(), n);
        self.obs_norm.update(&rollout.obs);
        let obs = matrix(&self.obs_norm.normalize(&rollout.obs), n, obs_dim, self.dtype)?;
        let next_obs = matrix(&self.obs_norm.normalize(&rollout.next_obs), n, obs_dim, self.dtype)?;
        let values = predict(&self.value, &obs)?;
        let next_values = predict(&self.value, &next_obs)?;
        let adv = gae(
            rewards,
            &values,
            &next_values,
            &rollout.terminated,
            &rollout.done(),
            rollout.n_envs,
            (self.config.gamma, self.config.lambda),
        );
        let returns: Vec<f64> = adv.iter().zip(&values).map(|(a, v)| a + v).collect();
        let adv_mean = adv.iter().sum::<f64>() / n as f64;
        let adv_std = (adv.iter().map(|a| (a - adv_mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let adv_std = if adv_std > 1e-8 { adv_std } else { 1.0 };
        let standardized: Vec<f64> = adv.iter().map(|a| (a - adv_mean) / adv_std).collect();

        let actions = matrix(&rollout.actions, n, act_dim, self.dtype)?;
        let trpo = trpo_step(&self.policy, &obs, &actions, &vector(&standardized, self.dtype)?, &self.config.trpo)?;
        let value_loss = fit_value(
            &self.value,
            &mut self.value_adam,
            &obs,
            &returns,
            self.config.value_epochs,
            self.config.value_minibatch,
            rng,
        )?;
        Ok(UpdateStats { trpo, value_loss })
    }
}

/// Checkpoint I/O: tensors under `policy.*`, `value.*`, `obs_norm.*` and `value_adam.*`.
impl Agent {
    pub fn write_to(&self, ckpt: &mut crate::checkpoint::Checkpoint) -> Result<()> {
        for (prefix, vars) in [("policy", self.policy.named_vars()), ("value", self.value.named_vars())] {
            for (name, var) in vars {
                ckpt.insert(format!("{prefix}.{name}"), var.dims().to_vec(), crate::nn::to_f64(var.as_tensor())?);
            }
        }
        ckpt.insert_vec("obs_norm.mean", self.obs_norm.mean.clone());
        ckpt.insert_vec("obs_norm.var", self.obs_norm.var.clone());
        ckpt.insert_vec("obs_norm.count", vec![self.obs_norm.count]);
        ckpt.insert_vec("value_adam.m", self.value_adam.m.clone());
        ckpt.insert_vec("value_adam.v", self.value_adam.v.clone());
        ckpt.insert_vec("value_adam.t", vec![self.value_adam.t as f64]);
        ckpt.set_meta("agent", serde_json::to_string(&self.config).expect("agent config serialises"));
        Ok(())
    }

    /// Rebuilds an agent from a checkpoint written by [`Agent::write_to`].
    pub fn read_from(
        ckpt: &crate::checkpoint::Checkpoint,
        obs_dim: usize,
        act_dim: usize,
        dtype: DType,
        path: &str,
    ) -> std::result::Result<Self, crate::checkpoint::CheckpointError> {
        use crate::checkpoint::CheckpointError;
        let mismatch = |reason: String| CheckpointError::Mismatch { path: path.into(), reason };
        let config: AgentConfig =
            serde_json::from_str(ckpt.meta("agent").ok_or_else(|| mismatch("no agent config in its metadata".into()))?)
                .map_err(|e| mismatch(format!("agent config does not parse: {e}")))?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut agent = Agent::new(obs_dim, act_dim, config, dtype, &mut rng).map_err(|e| mismatch(e.to_string()))?;
        for (prefix, vars) in [("policy", agent.policy.named_vars()), ("value", agent.value.named_vars())] {
            for (name, var) in vars {
                let data = ckpt.tensor(&format!("{prefix}.{name}"), var.elem_count(), path)?;
                let t = candle_core::Tensor::from_slice(data, var.shape(), &crate::nn::DEVICE)
                    .and_then(|t| t.to_dtype(dtype))
                    .and_then(|t| var.set(&t));
                t.map_err(|e| mismatch(e.to_string()))?;
            }
        }
        agent.obs_norm.mean = ckpt.tensor("obs_norm.mean", obs_dim, path)?.to_vec();
        agent.obs_norm.var = ckpt.tensor("obs_norm.var", obs_dim, path)?.to_vec();
        agent.obs_norm.count = ckpt.tensor("obs_norm.count", 1, path)?[0];
        let n = agent.value_adam.m.len();
        agent.value_adam.m = ckpt.tensor("value_adam.m", n, path)?.to_vec();
        agent.value_adam.v = ckpt.tensor("value_adam.v", n, path)?.to_vec();
        agent.value_adam.t = ckpt.tensor("value_adam.t", 1, path)?[0] as u64;
        Ok(agent)
    }
}
