//! Imitation: expert demonstrations, discriminator particles, SVGD, and the GAIL/BGAIL trainer.

pub mod demos;

pub use demos::Demonstrations;
