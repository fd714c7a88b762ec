//! Reinforcement learning: the rollout sampler, GAE, TRPO and value fitting, and the
//! [`Agent`] that ties them into one policy-improvement step.

pub mod agent;
pub mod expert;
pub mod gae;
pub mod replay;
pub mod rollout;
pub mod sac;
pub mod trpo;
pub mod value;

pub use agent::{Agent, AgentConfig, UpdateStats};
pub use gae::gae;
pub use rollout::{Rollout, Sampler, SamplerState};
pub use trpo::{TrpoConfig, TrpoStats, conjugate_gradient, fisher_vector_product, line_search, trpo_step};
