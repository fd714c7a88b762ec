//! The subcommands, one file each: its clap arguments beside the function that runs it.

pub mod bench;
pub mod buffer;
pub mod demos;
pub mod env;
pub mod eval;
pub mod experiment;
pub mod expert;
pub mod render;
pub mod report;
pub mod serve;
pub mod train;

use std::path::PathBuf;

use anyhow::Result;

/// With `--json`, the figures as one JSON object on the last line.
pub fn print_json(json: bool, value: &impl serde::Serialize) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(value)?);
    }
    Ok(())
}

/// Where `zoo train` puts a run by default.
pub fn run_dir(env: &str, algo: &str, seed: u64) -> PathBuf {
    PathBuf::from(format!("checkpoints/runs/{env}-{algo}-s{seed}"))
}

/// The shipped demonstrations of a task.
pub fn shipped_demos(env: &str) -> PathBuf {
    shipped(&format!("checkpoints/experts/{env}-demos.safetensors"))
}

/// A shipped file: under the current folder, or in the source tree the binary was built from.
pub fn shipped(relative: &str) -> PathBuf {
    let relative = PathBuf::from(relative);
    if relative.exists() {
        return relative;
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}
