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
pub mod model;
pub mod nn;
pub mod preset;
pub mod render;
pub mod rl;
pub mod run;
pub mod server;
pub mod tensorboard;

/// An error and its causes as one line, `outer: inner: …`, naming each cause once: many
/// errors already include their source in their own message.
pub fn error_text(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

#[cfg(test)]
mod tests {
    #[test]
    fn error_text_names_each_cause_once() {
        let io = std::io::Error::from(std::io::ErrorKind::NotFound);
        let shown = io.to_string();
        let err =
            anyhow::Error::new(crate::checkpoint::CheckpointError::Read { path: "x.safetensors".into(), source: io })
                .context("loading demonstrations");
        let text = super::error_text(&err);
        assert_eq!(text, format!("loading demonstrations: cannot read checkpoint x.safetensors: {shown}"));
        assert_eq!(text.matches(&shown).count(), 1);
    }
}
