//! One loader for what a checkpoint holds that acts or scores: its task, its policy with the
//! observation normaliser, and, for GAIL and BGAIL checkpoints, the discriminator particles.
//! `zoo eval`, `zoo demos` and `zoo serve` all load checkpoints through [`LoadedModel`].

use std::path::Path;

use anyhow::{Context, Result};
use candle_core::DType;

use crate::checkpoint::Checkpoint;
use crate::envs::Task;
use crate::eval::CheckpointPolicy;
use crate::imitation::discriminator::{DiscConfig, Discriminator};

pub struct LoadedModel {
    pub task: &'static dyn Task,
    /// The policy, in F64 (with its normaliser, on-policy).
    pub actor: CheckpointPolicy,
    /// The particles (F64, without their optimiser state), where the checkpoint has them.
    pub disc: Option<Particles>,
    pub checkpoint: Checkpoint,
}

/// A checkpoint's discriminator particles, with how they read an observation: as it is, or,
/// for an off-policy learner with absorbing states, with the indicator (0) appended.
pub struct Particles {
    pub disc: Discriminator,
    pub absorbing: bool,
}

impl Particles {
    pub fn k(&self) -> usize {
        self.disc.k()
    }

    /// The predictive cost of raw (observation, action) pairs (eq. 22).
    pub fn predictive_cost(
        &self,
        obs: &[f64],
        actions: &[f64],
    ) -> candle_core::Result<crate::imitation::discriminator::PredictiveCost> {
        if !self.absorbing {
            return self.disc.predictive_cost(obs, actions);
        }
        let obs_dim = self.disc.input_dims().0 - 1;
        let augmented: Vec<f64> = obs.chunks(obs_dim).flat_map(|row| row.iter().copied().chain([0.0])).collect();
        self.disc.predictive_cost(&augmented, actions)
    }
}

impl LoadedModel {
    pub fn load(path: &Path) -> Result<Self> {
        let checkpoint = Checkpoint::load(path)?;
        Self::from_checkpoint(checkpoint, &path.display().to_string())
    }

    /// `shown` names the checkpoint in errors.
    pub fn from_checkpoint(checkpoint: Checkpoint, shown: &str) -> Result<Self> {
        let (task, actor) = CheckpointPolicy::from_checkpoint(&checkpoint, shown)?;
        let spec = task.spec();
        let absorbing = crate::eval::absorbing_of(&checkpoint);
        // Imitation checkpoints carry their training config, whose `disc` part builds the
        // particles; experts have neither.
        // (An off-policy expert's config names particles it never had: it trained on the env's reward.)
        let disc = match checkpoint.meta("config").filter(|_| checkpoint.tensors.contains_key("disc_norm.mean")) {
            Some(config) => {
                let config: serde_json::Value =
                    serde_json::from_str(config).with_context(|| format!("{shown}: its config does not parse"))?;
                let disc: DiscConfig = serde_json::from_value(config["disc"].clone())
                    .with_context(|| format!("{shown}: its discriminator config does not parse"))?;
                let dims = (spec.obs_dim + usize::from(absorbing), spec.act_dim);
                Some(Particles {
                    disc: Discriminator::read_from(&checkpoint, shown, disc, dims, DType::F64, false)?,
                    absorbing,
                })
            }
            None => None,
        };
        Ok(Self { task, actor, disc, checkpoint })
    }
}

/// The task and policy of a checkpoint (an expert's or an imitator's).
pub fn load_policy(path: &Path) -> Result<(&'static dyn Task, CheckpointPolicy, Checkpoint)> {
    let m = LoadedModel::load(path)?;
    Ok((m.task, m.actor, m.checkpoint))
}
