//! Environments: the [`Env`] trait, one MuJoCo base shared by the five Gymnasium v5 tasks,
//! a vectorised env and trace replay.
//!
//! Nothing here knows about learning. The tasks reproduce Gymnasium 1.4.0's v5 semantics with
//! default constructor arguments (see `ENV_SPECS` facts in the module docs of each task).

mod ant;
mod half_cheetah;
mod hopper;
mod humanoid;
pub mod mujoco_env;
pub mod numpy;
mod planar;
mod spatial;
pub mod trace;
mod vec_env;
mod walker2d;

pub use mujoco_env::{EnvSnapshot, MujocoEnv, Task, TaskSpec};
pub use vec_env::{VecEnv, VecStep};

use thiserror::Error;

/// Errors an environment reports instead of panicking.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EnvError {
    #[error("unknown environment '{name}'; valid names are: {valid}")]
    UnknownEnv { name: String, valid: String },
    #[error("{env}: action has {got} elements, expected {expected}")]
    ActionLength { env: &'static str, expected: usize, got: usize },
    #[error("{env}: action element {index} is {value}; actions must be finite numbers")]
    ActionNotFinite { env: &'static str, index: usize, value: f64 },
    #[error("{env}: {what} has {got} elements, expected {expected}")]
    StateLength { env: &'static str, what: &'static str, expected: usize, got: usize },
    #[error("failed to compile the MJCF model of {env}: {message}")]
    Model { env: &'static str, message: String },
}

/// What one call of [`Env::step`] returns besides the observation, which stays in [`Env::obs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reward: f64,
    /// The task's own end: the agent left the healthy region (Gymnasium's `terminated`).
    pub terminated: bool,
    /// The time limit was reached (Gymnasium's `TimeLimit` truncation).
    pub truncated: bool,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The numeric info Gymnasium's `step` returns: `(key, value)` pairs in a reused buffer.
/// An array-valued key (Humanoid's `tendon_length`) appears once per element, in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Info {
    entries: Vec<(&'static str, f64)>,
}

impl Info {
    pub fn clear(&mut self) {
        self.entries.clear();
    }

    pub fn push(&mut self, key: &'static str, value: f64) {
        self.entries.push((key, value));
    }

    pub fn extend(&mut self, key: &'static str, values: &[f64]) {
        self.entries.extend(values.iter().map(|&v| (key, v)));
    }

    /// All values recorded under `key`, in order; empty if the env does not report it.
    pub fn get(&self, key: &str) -> Vec<f64> {
        self.entries.iter().filter(|(k, _)| *k == key).map(|&(_, v)| v).collect()
    }

    pub fn keys(&self) -> Vec<&'static str> {
        let mut keys: Vec<&'static str> = Vec::new();
        for (k, _) in &self.entries {
            if !keys.contains(k) {
                keys.push(k);
            }
        }
        keys
    }
}

/// A reinforcement-learning environment with continuous actions (Gymnasium's API, minus rendering).
pub trait Env: Send {
    fn spec(&self) -> &TaskSpec;

    /// Starts a new episode. `Some(seed)` reseeds the reset-noise generator; `None` continues it.
    fn reset(&mut self, seed: Option<u64>) -> &[f64];

    /// Applies `action` for one env step (frame_skip physics steps). The action must have
    /// `act_dim` finite elements; like Gymnasium, it is not clipped to the bounds.
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;

    /// The latest observation.
    fn obs(&self) -> &[f64];

    /// The numeric info of the latest step.
    fn info(&self) -> &Info;
}

/// The tasks, in the order they are listed to users.
pub const ENV_IDS: [&str; 5] = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5", "Humanoid-v5"];

/// The task for a user-given name: `hopper`, `Hopper-v5` or `hopper-v5` (case-insensitive;
/// `half_cheetah`, `half-cheetah` and `halfcheetah` all name HalfCheetah).
pub fn task_by_name(name: &str) -> Result<&'static dyn Task, EnvError> {
    let key: String = name
        .trim()
        .to_ascii_lowercase()
        .trim_end_matches("-v5")
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect();
    let task: &'static dyn Task = match key.as_str() {
        "hopper" => &hopper::Hopper,
        "walker2d" | "walker" => &walker2d::Walker2d,
        "halfcheetah" | "cheetah" => &half_cheetah::HalfCheetah,
        "ant" => &ant::Ant,
        "humanoid" => &humanoid::Humanoid,
        _ => {
            return Err(EnvError::UnknownEnv {
                name: name.to_string(),
                valid: "hopper, walker2d, halfcheetah, ant, humanoid (or their Gymnasium ids: Hopper-v5, ...)"
                    .to_string(),
            });
        }
    };
    Ok(task)
}

/// Builds one env by name; see [`task_by_name`] for the accepted names.
pub fn make(name: &str) -> Result<MujocoEnv, EnvError> {
    MujocoEnv::new(task_by_name(name)?)
}
