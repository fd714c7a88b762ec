//! Per-task presets (`models/<task>.toml`): network sizes and each algorithm's hyperparameters.
//! They are embedded in the binary, so `zoo` runs from any folder.

use serde::{Deserialize, Serialize};

use crate::imitation::discriminator::{DiscConfig, Likelihood};
use crate::imitation::offpolicy::{OffPolicyConfig, RewardForm};
use crate::imitation::trainer::{Algo, ImitationConfig};
use crate::nn::StdFloor;
use crate::rl::expert::ExpertConfig;
use crate::rl::sac::SacConfig;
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

/// Off-policy imitation (`bgail-sac`, `gail-sac`): the SAC generator, the particles' settings
/// for minibatch SVGD, and the run's length and cadence.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffPolicyPreset {
    pub particles: usize,
    pub likelihood: Likelihood,
    pub prior_std: Option<f64>,
    pub disc_lr: f64,
    pub entropy_bonus: f64,
    /// λ of a gradient penalty on the particles' logits (none when absent).
    #[serde(default)]
    pub gradient_penalty: Option<f64>,
    pub disc_every: usize,
    pub disc_batch: usize,
    pub reward: RewardForm,
    pub absorbing: bool,
    pub hidden: Vec<usize>,
    pub gamma: f64,
    pub tau: f64,
    pub batch: usize,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    pub initial_alpha: f64,
    pub buffer: usize,
    pub learning_starts: usize,
    pub updates_per_step: usize,
    pub total_steps: usize,
    pub steps_per_iteration: usize,
    pub eval_every: usize,
    pub checkpoint_every: usize,
}

/// The experiment a run belongs to: the paper's two differ in pairs per iteration and length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// Figure 2 (sample efficiency): each algorithm's own pairs per iteration (1000, 5000 on
    /// Ant and Humanoid, 50 000 for vanilla GAIL), for a budget of env steps.
    #[default]
    Figure2,
    /// Table 1: 50 000 pairs per iteration for every algorithm, for the GAIL paper's iteration
    /// counts (501; 1501 on Humanoid).
    Table1,
}

impl Protocol {
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Figure2 => "figure2",
            Protocol::Table1 => "table1",
        }
    }
}

/// What a protocol fixes of a run, where it departs from the algorithms' own settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolPreset {
    /// Agent pairs per iteration, for every algorithm.
    pub batch: usize,
    pub iterations: usize,
    pub checkpoint_every: usize,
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
    pub table1: ProtocolPreset,
    #[serde(rename = "bgail-sac")]
    pub bgail_sac: OffPolicyPreset,
    #[serde(rename = "gail-sac")]
    pub gail_sac: OffPolicyPreset,
}

impl Preset {
    /// The full training configuration of `algo` (not `bc`, which has no generator).
    pub fn imitation_config(&self, algo: Algo) -> ImitationConfig {
        let a = match algo {
            Algo::Bgail => &self.bgail,
            Algo::Gail => &self.gail,
            Algo::GailVanilla | Algo::Bc | Algo::BgailSac | Algo::GailSac | Algo::ExpertSac => &self.gail_vanilla,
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
                gradient_penalty: None,
            },
            batch: a.batch,
            n_envs: i.n_envs,
            iterations: i.iterations,
            expert_subsample: a.expert_subsample,
            checkpoint_every: a.checkpoint_every.unwrap_or(i.checkpoint_every),
            true_reward: false,
            protocol: Protocol::Figure2,
        }
    }
}

impl Preset {
    /// The full configuration of an off-policy algorithm (`bgail-sac`, `gail-sac`).
    pub fn offpolicy_config(&self, algo: Algo) -> OffPolicyConfig {
        let p = if algo == Algo::BgailSac { &self.bgail_sac } else { &self.gail_sac };
        let i = &self.imitation;
        OffPolicyConfig {
            algo,
            sac: SacConfig {
                hidden: p.hidden.clone(),
                gamma: p.gamma,
                tau: p.tau,
                batch: p.batch,
                actor_lr: p.actor_lr,
                critic_lr: p.critic_lr,
                alpha_lr: p.alpha_lr,
                initial_alpha: p.initial_alpha,
                buffer: p.buffer,
                learning_starts: p.learning_starts,
                updates_per_step: p.updates_per_step,
            },
            disc: DiscConfig {
                particles: p.particles,
                hidden: i.disc_hidden.clone(),
                lr: p.disc_lr,
                updates: 1,
                entropy_bonus: p.entropy_bonus,
                likelihood: p.likelihood,
                prior_std: p.prior_std,
                class_means: false,
                norm_floor: i.norm_floor,
                gradient_penalty: p.gradient_penalty,
            },
            reward: p.reward,
            absorbing: p.absorbing,
            true_reward: false,
            total_steps: p.total_steps,
            steps_per_iteration: p.steps_per_iteration,
            eval_every: p.eval_every,
            checkpoint_every: p.checkpoint_every,
            disc_every: p.disc_every,
            disc_batch: p.disc_batch,
        }
    }

    /// SAC on the env's reward (`zoo expert --algo sac`): `gail-sac`'s generator, with no
    /// particles and no absorbing states (a termination stops bootstrapping).
    pub fn sac_expert_config(&self) -> OffPolicyConfig {
        OffPolicyConfig {
            algo: Algo::ExpertSac,
            true_reward: true,
            absorbing: false,
            ..self.offpolicy_config(Algo::GailSac)
        }
    }

    /// `algo`'s configuration under `protocol`: Table 1 sets the pairs per iteration, the length
    /// and the checkpoint interval; every other setting is the algorithm's own.
    pub fn protocol_config(&self, algo: Algo, protocol: Protocol) -> ImitationConfig {
        let mut config = self.imitation_config(algo);
        if protocol == Protocol::Table1 {
            config.batch = self.table1.batch;
            config.iterations = self.table1.iterations;
            config.checkpoint_every = self.table1.checkpoint_every;
            config.protocol = protocol;
        }
        config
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

    /// Table 1 is Ho & Ermon's pipeline: 50 000 pairs per iteration and 501 iterations (1501 on
    /// Humanoid) for every column; the rest of each column is as in Figure 2.
    #[test]
    fn table1_runs_the_gail_papers_pipeline() {
        for (id, _) in PRESETS {
            let p = preset(id);
            for algo in [Algo::Bgail, Algo::Gail, Algo::GailVanilla] {
                let (t1, f2) = (p.protocol_config(algo, Protocol::Table1), p.protocol_config(algo, Protocol::Figure2));
                assert_eq!(t1.batch, 50_000, "{id}");
                assert_eq!(t1.iterations, if id == "Humanoid-v5" { 1501 } else { 501 }, "{id}");
                assert!(t1.checkpoint_every <= 10, "{id}: a learning-curve point every 10 iterations at least");
                assert_eq!(
                    (&t1.agent, &t1.disc, t1.expert_subsample),
                    (&f2.agent, &f2.disc, f2.expert_subsample),
                    "{id}"
                );
            }
        }
    }
}
