//! One loader for what a checkpoint holds that acts or scores: its task, its policy with the
//! observation normaliser, and, for GAIL and BGAIL checkpoints, the discriminator particles.
//! `zoo eval`, `zoo demos` and `zoo serve` all load checkpoints through [`LoadedModel`].

use std::path::Path;

use anyhow::{Context, Result};
use candle_core::DType;

use crate::checkpoint::Checkpoint;
use crate::envs::Task;
use crate::eval::PolicyActor;
use crate::imitation::discriminator::{DiscConfig, Discriminator};

pub struct LoadedModel {
    pub task: &'static dyn Task,
    /// The policy, in F64, with its normaliser.
    pub actor: PolicyActor,
    /// The particles (F64, without their optimiser state), where the checkpoint has them.
    pub disc: Option<Discriminator>,
    pub checkpoint: Checkpoint,
}

impl LoadedModel {
    pub fn load(path: &Path) -> Result<Self> {
        let checkpoint = Checkpoint::load(path)?;
        Self::from_checkpoint(checkpoint, &path.display().to_string())
    }

    /// `shown` names the checkpoint in errors.
    pub fn from_checkpoint(checkpoint: Checkpoint, shown: &str) -> Result<Self> {
        let (task, actor) = PolicyActor::from_checkpoint(&checkpoint, shown)?;
        let spec = task.spec();
        // Imitation checkpoints carry their training config, whose `disc` part builds the
        // particles; experts have neither.
        let disc = match checkpoint.meta("config") {
            Some(config) => {
                let config: serde_json::Value =
                    serde_json::from_str(config).with_context(|| format!("{shown}: its config does not parse"))?;
                let disc: DiscConfig = serde_json::from_value(config["disc"].clone())
                    .with_context(|| format!("{shown}: its discriminator config does not parse"))?;
                let dims = (spec.obs_dim, spec.act_dim);
                Some(Discriminator::read_from(&checkpoint, shown, disc, dims, DType::F64, false)?)
            }
            None => None,
        };
        Ok(Self { task, actor, disc, checkpoint })
    }
}

/// The task and policy of a checkpoint (an expert's or an imitator's).
pub fn load_policy(path: &Path) -> Result<(&'static dyn Task, PolicyActor, Checkpoint)> {
    let m = LoadedModel::load(path)?;
    Ok((m.task, m.actor, m.checkpoint))
}
