//! `zoo env`: the tasks' dimensions, and replaying a Gymnasium reference trace.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

use zoo::envs::{self, trace};

#[derive(Subcommand)]
pub enum EnvCommand {
    /// List the tasks with their dimensions.
    List,
    /// Replay a reference trace and compare every step with it.
    Replay {
        /// The trace file (JSON, as written by tests/fixtures/make_traces.py).
        #[arg(long)]
        trace: PathBuf,
        /// Largest absolute deviation accepted for observations, rewards and info terms.
        #[arg(long, default_value_t = 1e-6)]
        tol: f64,
    },
}

pub fn run(command: EnvCommand) -> Result<ExitCode> {
    match command {
        EnvCommand::List => list(),
        EnvCommand::Replay { trace: path, tol } => replay(path, tol),
    }
}

fn list() -> Result<ExitCode> {
    println!("{:<16} {:>8} {:>8} {:>8} {:>6}", "env", "obs_dim", "act_dim", "dt", "skip");
    for id in envs::ENV_IDS {
        let env = envs::make(id)?;
        let spec = envs::Env::spec(&env);
        println!("{:<16} {:>8} {:>8} {:>8} {:>6}", spec.id, spec.obs_dim, spec.act_dim, env.dt(), spec.frame_skip);
    }
    Ok(ExitCode::SUCCESS)
}

fn replay(path: PathBuf, tol: f64) -> Result<ExitCode> {
    let report = trace::replay_file(&path)?;
    for line in report.lines(tol) {
        println!("{line}");
    }
    Ok(if report.passed(tol) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
