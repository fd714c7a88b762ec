//! `zoo expert`: an expert by TRPO on the true reward.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use zoo::envs;

#[derive(Args)]
pub struct ExpertArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    /// The run's seed (default: 0; with --resume, the run's).
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder (default: checkpoints/runs/<env>-expert-s<seed>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue from <out>/last.safetensors.
    #[arg(long, conflicts_with = "overwrite")]
    resume: bool,
    /// Delete the run already in <out> and start again.
    #[arg(long)]
    overwrite: bool,
    /// Env steps to train for (default: the preset's budget).
    #[arg(long)]
    steps: Option<usize>,
    /// Env worker threads.
    #[arg(long, default_value_t = 2)]
    workers: usize,
}

pub fn run(args: ExpertArgs) -> Result<ExitCode> {
    let task = envs::task_by_name(&args.env)?;
    let preset = zoo::preset::preset(task.spec().id);
    let seed = args.seed.unwrap_or(0);
    let out =
        args.out.unwrap_or_else(|| PathBuf::from(format!("checkpoints/runs/{}-expert-s{seed}", task.spec().name)));
    let opts = zoo::rl::expert::ExpertOptions {
        seed: args.seed,
        out,
        resume: args.resume,
        overwrite: args.overwrite,
        total_steps: args.steps,
        workers: args.workers,
        progress: true,
    };
    let last = zoo::rl::expert::train_expert(task, &preset.expert.expert_config(), &opts)?;
    println!("expert checkpoint: {}", last.display());
    Ok(ExitCode::SUCCESS)
}
