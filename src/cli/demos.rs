//! `zoo demos`: demonstrations recorded from a checkpoint.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use zoo::imitation::Demonstrations;

#[derive(Args)]
pub struct DemosArgs {
    #[arg(long)]
    checkpoint: PathBuf,
    #[arg(long, default_value_t = 25)]
    episodes: usize,
    /// Episode j starts from reset(seed + j).
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Sample actions instead of taking the mean.
    #[arg(long)]
    stochastic: bool,
    /// Keep only episodes that run to the time limit (drop falls), trying further seeds.
    #[arg(long)]
    complete_only: bool,
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: DemosArgs) -> Result<ExitCode> {
    let (task, actor, _) = zoo::model::load_policy(&args.checkpoint)?;
    let demos = Demonstrations::record(task, &actor, args.episodes, args.seed, args.stochastic, args.complete_only)?;
    let actions = if args.stochastic { "sampled actions" } else { "mean actions" };
    let sampling = if args.complete_only { format!("{actions}, complete episodes only") } else { actions.into() };
    demos.save(&args.out, &format!("{} ({sampling})", args.checkpoint.display()), args.seed)?;
    let (mean, n) = (demos.mean_return(), demos.episode_returns.len() as f64);
    let std = (demos.episode_returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    println!(
        "{}: {} trajectories, {} pairs, return {mean:.2} ± {std:.2} -> {}",
        demos.env,
        demos.episode_lengths.len(),
        demos.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
