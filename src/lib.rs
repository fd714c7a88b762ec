//! zoo: GAIL and Bayesian GAIL (Jeon, Seo & Kim, NeurIPS 2018) on MuJoCo tasks with Gymnasium v5
//! semantics.
//!
//! Data flows one way: [`envs`] → rollouts → discriminator particles → policy update →
//! checkpoints → evaluation and serving. Nothing in `envs` knows about learning.

pub mod bench;
pub mod checkpoint;
pub mod envs;
pub mod eval;
pub mod experiment;
pub mod imitation;
pub mod nn;
pub mod preset;
pub mod rl;
pub mod server;
