//! Imitation: expert demonstrations, discriminator particles, SVGD, and the GAIL/BGAIL trainer
//! (Algorithm 1 of the paper).

pub mod bc;
pub mod demos;
pub mod discriminator;
pub mod minari;
pub mod npz;
pub mod offpolicy;
pub mod recipe;
pub mod replay_pack;
pub mod svgd;
pub mod trainer;

pub use demos::Demonstrations;
pub use discriminator::{DiscConfig, Discriminator, Likelihood, PredictiveCost};
pub use svgd::{Svgd, svgd_direction};
