//! Per-task presets (`models/<task>.toml`): network sizes and each algorithm's hyperparameters.
//! They are embedded in the binary, so `zoo` runs from any folder.

use serde::Deserialize;

use crate::imitation::discriminator::{DiscConfig, Likelihood};
use crate::imitation::trainer::{Algo, ImitationConfig};
use crate::nn::StdFloor;
use crate::rl::expert::ExpertConfig;
use crate::rl::{AgentConfig, TrpoConfig};

/// Training an expert by TRPO on the true reward (`zoo expert`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertPreset {
    pub total_steps: usize,
    pub batch: usize,
    pub n_envs: usize,
    pub policy_hidden: Vec<usize>,
    pub value_hidden: Vec<usize>,
    pub state_dependent_std: bool,
    pub gamma: f64,
    pub lambda: f64,
    pub max_kl: f64,
    pub cg_iters: usize,
    pub cg_damping: f64,
    pub fvp_subsample: usize,
    pub value_lr: f64,
    pub value_epochs: usize,
    pub value_minibatch: usize,
    pub checkpoint_every: usize,
    pub norm_floor: StdFloor,
}

impl ExpertPreset {
    /// The expert trainer's configuration (`zoo expert`).
    pub fn expert_config(&self) -> ExpertConfig {
        ExpertConfig {
            agent: self.agent_config(),
            total_steps: self.total_steps,
            batch: self.batch,
            n_envs: self.n_envs,
            checkpoint_every: self.checkpoint_every,
        }
    }

    pub fn agent_config(&self) -> AgentConfig {
        AgentConfig {
            policy_hidden: self.policy_hidden.clone(),
            value_hidden: self.value_hidden.clone(),
            state_dependent_std: self.state_dependent_std,
            gamma: self.gamma,
            lambda: self.lambda,
            trpo: TrpoConfig {
                max_kl: self.max_kl,
                cg_iters: self.cg_iters,
                cg_damping: self.cg_damping,
                fvp_subsample: self.fvp_subsample,
                line_search_steps: 10,
            },
            value_lr: self.value_lr,
            value_epochs: self.value_epochs,
            value_minibatch: self.value_minibatch,
            norm_floor: self.norm_floor,
        }
    }
}

/// The settings of one imitation algorithm on a task.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgoPreset {
    pub particles: usize,
    pub likelihood: Likelihood,
    /// σ of a Gaussian prior on the discriminator parameters; absent is uninformative.
    pub prior_std: Option<f64>,
    pub disc_updates: usize,
    pub disc_lr: f64,
    pub entropy_bonus: f64,
    pub state_dependent_std: bool,
    pub batch: usize,
    pub expert_subsample: usize,
    /// Average each class's log-likelihood over its pairs instead of summing it.
    pub class_means: bool,
    /// Iterations between checkpoints (and learning-curve evaluations), where it differs from
    /// the task's: vanilla GAIL's 50 000-pair iterations are 50 of the others.
    #[serde(default)]
    pub checkpoint_every: Option<usize>,
}

/// What the imitation algorithms share on a task: the TRPO generator and the run length.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImitationPreset {
    pub iterations: usize,
    pub n_envs: usize,
    pub checkpoint_every: usize,
    pub policy_hidden: Vec<usize>,
    pub value_hidden: Vec<usize>,
    pub disc_hidden: Vec<usize>,
    pub gamma: f64,
    pub lambda: f64,
    pub max_kl: f64,
    pub cg_iters: usize,
    pub cg_damping: f64,
    pub fvp_subsample: usize,
    pub value_lr: f64,
    pub value_epochs: usize,
    pub value_minibatch: usize,
    /// The std floor of the policy's and the discriminator's input normalisers.
    pub norm_floor: StdFloor,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub env: String,
    pub expert: ExpertPreset,
    pub imitation: ImitationPreset,
    pub bgail: AlgoPreset,
    pub gail: AlgoPreset,
    #[serde(rename = "gail-vanilla")]
    pub gail_vanilla: AlgoPreset,
}

impl Preset {
    /// The full training configuration of `algo` (not `bc`, which has no generator).
    pub fn imitation_config(&self, algo: Algo) -> ImitationConfig {
        let a = match algo {
            Algo::Bgail => &self.bgail,
            Algo::Gail => &self.gail,
            Algo::GailVanilla | Algo::Bc => &self.gail_vanilla,
        };
        let i = &self.imitation;
        ImitationConfig {
            algo,
            agent: AgentConfig {
                policy_hidden: i.policy_hidden.clone(),
                value_hidden: i.value_hidden.clone(),
                state_dependent_std: a.state_dependent_std,
                gamma: i.gamma,
                lambda: i.lambda,
                trpo: TrpoConfig {
                    max_kl: i.max_kl,
                    cg_iters: i.cg_iters,
                    cg_damping: i.cg_damping,
                    fvp_subsample: i.fvp_subsample,
                    line_search_steps: 10,
                },
                value_lr: i.value_lr,
                value_epochs: i.value_epochs,
                value_minibatch: i.value_minibatch,
                norm_floor: i.norm_floor,
            },
            disc: DiscConfig {
                particles: a.particles,
                hidden: i.disc_hidden.clone(),
                lr: a.disc_lr,
                updates: a.disc_updates,
                entropy_bonus: a.entropy_bonus,
                likelihood: a.likelihood,
                prior_std: a.prior_std,
                class_means: a.class_means,
                norm_floor: i.norm_floor,
            },
            batch: a.batch,
            n_envs: i.n_envs,
            iterations: i.iterations,
            expert_subsample: a.expert_subsample,
            checkpoint_every: a.checkpoint_every.unwrap_or(i.checkpoint_every),
            true_reward: false,
        }
    }
}

const PRESETS: [(&str, &str); 5] = [
    ("Hopper-v5", include_str!("../models/hopper.toml")),
    ("Walker2d-v5", include_str!("../models/walker2d.toml")),
    ("HalfCheetah-v5", include_str!("../models/halfcheetah.toml")),
    ("Ant-v5", include_str!("../models/ant.toml")),
    ("Humanoid-v5", include_str!("../models/humanoid.toml")),
];

/// The preset of a task, by its Gymnasium id.
pub fn preset(env_id: &str) -> Preset {
    let (_, text) = PRESETS.iter().find(|(id, _)| *id == env_id).expect("every task has a preset");
    toml::from_str(text).unwrap_or_else(|e| panic!("models preset for {env_id} does not parse: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The library's defaults are the BGAIL settings every task's preset holds.
    #[test]
    fn defaults_agree_with_the_presets() {
        let (agent, disc) = (AgentConfig::default(), DiscConfig::default());
        for (id, _) in PRESETS {
            let bgail = preset(id).imitation_config(Algo::Bgail);
            assert_eq!(agent.value_minibatch, bgail.agent.value_minibatch, "{id}");
            assert_eq!(agent.value_epochs, bgail.agent.value_epochs, "{id}");
            assert_eq!((agent.gamma, agent.lambda), (bgail.agent.gamma, bgail.agent.lambda), "{id}");
            assert_eq!(agent.trpo, bgail.agent.trpo, "{id}");
            assert_eq!((agent.norm_floor, disc.norm_floor), (bgail.agent.norm_floor, bgail.disc.norm_floor), "{id}");
            assert_eq!(agent.norm_floor, crate::nn::StdFloor::default(), "{id}: what a config without the field means");
            assert_eq!(
                (disc.particles, disc.lr, disc.updates, disc.entropy_bonus, disc.likelihood),
                (
                    bgail.disc.particles,
                    bgail.disc.lr,
                    bgail.disc.updates,
                    bgail.disc.entropy_bonus,
                    bgail.disc.likelihood
                ),
                "{id}"
            );
        }
    }
}
