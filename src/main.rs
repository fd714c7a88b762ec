//! The `zoo` command line. Each subcommand is a thin layer over the library.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use zoo::envs::{self, trace};

#[derive(Parser)]
#[command(
    name = "zoo",
    version,
    about = "GAIL and Bayesian GAIL on MuJoCo tasks with Gymnasium v5 semantics"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Environment tools: list the tasks, replay a Gymnasium reference trace.
    #[command(subcommand)]
    Env(EnvCommand),
    /// Throughput benchmarks, each with its same-run reference.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum EnvCommand {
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

#[derive(Subcommand)]
enum BenchCommand {
    /// Env steps/s: a bare mj_step loop, one env, and the vectorised env.
    Env(BenchEnvArgs),
}

#[derive(Args)]
struct BenchEnvArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    /// Env steps to time for each of the three.
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// Envs in the vectorised env.
    #[arg(long, default_value_t = 8)]
    vec_envs: usize,
    /// Worker threads of the vectorised env.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Print the figures as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Env(EnvCommand::List) => {
            println!(
                "{:<16} {:>8} {:>8} {:>8} {:>6}",
                "env", "obs_dim", "act_dim", "dt", "skip"
            );
            for id in envs::ENV_IDS {
                let env = envs::make(id)?;
                let spec = envs::Env::spec(&env);
                println!(
                    "{:<16} {:>8} {:>8} {:>8} {:>6}",
                    spec.id,
                    spec.obs_dim,
                    spec.act_dim,
                    env.dt(),
                    spec.frame_skip
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Env(EnvCommand::Replay { trace: path, tol }) => {
            let report = trace::replay_file(&path)?;
            for line in report.lines(tol) {
                println!("{line}");
            }
            Ok(if report.passed(tol) {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Command::Bench(BenchCommand::Env(args)) => {
            let task = envs::task_by_name(&args.env)?;
            let b = zoo::bench::env::bench_env(task, args.steps, args.vec_envs, args.workers)
                .with_context(|| format!("benchmarking {}", task.spec().id))?;
            println!("{} over {} env steps each:", b.env, b.steps);
            println!(
                "  bare mj_step loop    {:>10.0} steps/s",
                b.bare_steps_per_s
            );
            println!(
                "  one env              {:>10.0} steps/s  ({:.3}x bare)",
                b.env_steps_per_s, b.ratio_env_to_bare
            );
            println!(
                "  vec env ({} envs, {} workers) {:>10.0} steps/s  ({:.3}x one env)",
                b.vec_envs, b.vec_workers, b.vec_steps_per_s, b.ratio_vec_to_env
            );
            if args.json {
                println!("{}", serde_json::to_string(&b)?);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
