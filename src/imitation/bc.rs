//! Behaviour cloning: the policy's mean regressed onto the expert's actions, the baseline the
//! paper's introduction contrasts with adversarial imitation. It trains in one go, in a run
//! folder it holds locked, and a stop signal ends it at once (it has nothing to save midway).

use std::path::PathBuf;

use anyhow::Result;
use candle_core::DType;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::demos::Demonstrations;
use crate::checkpoint::Checkpoint;
use crate::envs::Task;
use crate::nn::{Params, matrix};
use crate::rl::Agent;
use crate::rl::AgentConfig;

/// Epochs of minibatch Adam on the mean-squared error of the policy mean.
pub const EPOCHS: usize = 200;
const MINIBATCH: usize = 256;
const LR: f64 = 1e-3;

pub fn train_bc(
    task: &'static dyn Task,
    demos: &Demonstrations,
    config: AgentConfig,
    seed: u64,
    dir: &crate::run::RunDir,
) -> Result<PathBuf> {
    let spec = task.spec();
    anyhow::ensure!(demos.env == spec.id, "the demonstrations are of {}, not {}", demos.env, spec.id);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut agent = Agent::new(spec.obs_dim, spec.act_dim, config, DType::F32, &mut rng)?;
    agent.obs_norm.update(&demos.obs);
    let n = demos.len();
    let obs = matrix(&agent.obs_norm.normalize(&demos.obs), n, spec.obs_dim, DType::F32)?;
    let actions = matrix(&demos.actions, n, spec.act_dim, DType::F32)?;
    let params = Params::new(agent.policy.named_vars());
    let mut adam = crate::nn::Adam::new(params.len(), LR);
    let mut order: Vec<u32> = (0..n as u32).collect();
    for _ in 0..EPOCHS {
        order.shuffle(&mut rng);
        for chunk in order.chunks(MINIBATCH) {
            let idx = candle_core::Tensor::new(chunk, &crate::nn::DEVICE)?;
            let dist = agent.policy.dist(&obs.index_select(&idx, 0)?)?;
            let loss = (dist.mean - actions.index_select(&idx, 0)?)?.sqr()?.mean_all()?;
            adam.descend_vars(&params, &loss.backward()?)?;
        }
    }
    let mut ckpt = Checkpoint::new(spec.id, "bc");
    agent.write_to(&mut ckpt)?;
    ckpt.set_meta("iteration", EPOCHS);
    ckpt.set_meta("env_steps", 0);
    ckpt.set_meta("seed", seed);
    let last = crate::run::last_path(&dir.path);
    ckpt.save(&last)?;
    Ok(last)
}
