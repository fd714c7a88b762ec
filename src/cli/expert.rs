//! `zoo expert`: an expert by TRPO (or SAC) on the true reward.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use zoo::envs;

/// The learner of `zoo expert`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExpertAlgo {
    /// TRPO, as the shipped experts were trained (the task's [expert] preset).
    Trpo,
    /// SAC, off-policy from a replay buffer (the [gail-sac] preset's generator).
    Sac,
}

#[derive(Args)]
pub struct ExpertArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, value_enum, default_value_t = ExpertAlgo::Trpo)]
    algo: ExpertAlgo,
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
    let suffix = if args.algo == ExpertAlgo::Sac { "expert-sac" } else { "expert" };
    let out =
        args.out.unwrap_or_else(|| PathBuf::from(format!("checkpoints/runs/{}-{suffix}-s{seed}", task.spec().name)));
    if args.algo == ExpertAlgo::Sac {
        let dir = zoo::run::RunDir::open(&out, args.resume, args.overwrite)?;
        let mut config = preset.sac_expert_config();
        if let Some(steps) = args.steps {
            config.total_steps = steps;
        }
        if dir.resuming
            && let Some(s) = args.seed
        {
            let ckpt = zoo::checkpoint::Checkpoint::load(&zoo::run::last_path(&dir.path))?;
            anyhow::ensure!(
                ckpt.meta("seed") == Some(s.to_string().as_str()),
                "--seed {s} contradicts the run in {}, which is seed {}; a resumed run keeps its own settings",
                dir.path.display(),
                ckpt.meta("seed").unwrap_or("?")
            );
        }
        let last = zoo::imitation::offpolicy::train_offpolicy(dir, task, None, config, seed, None, true, None)?;
        println!("SAC expert checkpoint: {}", last.display());
        return Ok(ExitCode::SUCCESS);
    }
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
