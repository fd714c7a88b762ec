//! `zoo train`: one imitation run (BGAIL, tuned or vanilla GAIL, behaviour cloning), resumable.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::{run_dir, shipped_demos};
use zoo::envs;
use zoo::imitation::discriminator::Likelihood;
use zoo::imitation::trainer::{Algo, TrainOptions};

#[derive(Args)]
pub struct TrainArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, value_enum, default_value_t = Algo::Bgail)]
    algo: Algo,
    /// Discriminator particles K (default: the algorithm's preset; 1 is GAIL).
    #[arg(long)]
    particles: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Iterations (default: the preset's, e.g. 4001 on Hopper). With --resume, the run's new
    /// length: a finished run continues to it.
    #[arg(long)]
    iters: Option<usize>,
    /// Agent pairs per iteration (default: the algorithm's preset).
    #[arg(long)]
    batch: Option<usize>,
    /// Demonstrations: zoo's safetensors, or baselines-style .npz (obs, acs, ep_rets)
    /// (default: the shipped checkpoints/experts/<env>-demos.safetensors).
    #[arg(long)]
    demos: Option<PathBuf>,
    /// Use only the first N demonstration trajectories.
    #[arg(long)]
    trajectories: Option<usize>,
    /// Discriminator likelihood: the surrogate sum (eq. 17) or eq. 19's log-sum-exp.
    #[arg(long, value_enum)]
    likelihood: Option<Likelihood>,
    /// The input normalisers' std floor: sqrt(var + 1e-8) or baselines' sqrt(max(var, 1e-2))
    /// (default: the task's preset).
    #[arg(long, value_enum)]
    norm_floor: Option<zoo::nn::StdFloor>,
    /// Train the policy on the env's true reward instead of the discriminator's cost: a check
    /// of what the generator settings reach when the cost is perfect.
    #[arg(long)]
    true_reward: bool,
    /// Output folder (default: checkpoints/runs/<env>-<algo>-s<seed>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue from <out>/last.safetensors.
    #[arg(long)]
    resume: bool,
    /// Env worker threads.
    #[arg(long, default_value_t = 2)]
    workers: usize,
}

pub fn run(args: TrainArgs) -> Result<ExitCode> {
    let task = envs::task_by_name(&args.env)?;
    let spec = task.spec();
    let demos_path = args.demos.unwrap_or_else(|| shipped_demos(spec.name));
    let mut demos = zoo::imitation::recipe::load_or_rebuild(&demos_path, spec.id)
        .context("loading demonstrations (record some with `zoo demos`, or pass --demos)")?;
    if let Some(n) = args.trajectories {
        demos = demos.first_trajectories(n)?;
    }
    let preset = zoo::preset::preset(spec.id);
    if args.algo == Algo::Bc {
        let out = args.out.unwrap_or_else(|| run_dir(spec.name, "bc", args.seed));
        let last =
            zoo::imitation::bc::train_bc(task, &demos, preset.imitation_config(Algo::Bgail).agent, args.seed, &out)?;
        println!("behaviour-cloning checkpoint: {}", last.display());
        return Ok(ExitCode::SUCCESS);
    }
    let mut config = preset.imitation_config(args.algo);
    if let Some(k) = args.particles {
        anyhow::ensure!(k >= 1, "--particles must be at least 1");
        config.disc.particles = k;
    }
    if let Some(n) = args.iters {
        config.iterations = n;
    }
    if let Some(b) = args.batch {
        anyhow::ensure!(b >= 1, "--batch must be at least 1");
        config.batch = b;
    }
    if let Some(l) = args.likelihood {
        config.disc.likelihood = l;
    }
    if let Some(f) = args.norm_floor {
        config.agent.norm_floor = f;
        config.disc.norm_floor = f;
    }
    config.true_reward = args.true_reward;
    let out = args.out.unwrap_or_else(|| run_dir(spec.name, args.algo.name(), args.seed));
    let opts = TrainOptions {
        seed: args.seed,
        out,
        resume: args.resume,
        workers: args.workers,
        progress: true,
        stop_after: None,
        extend_to: if args.resume { args.iters } else { None },
    };
    let last = zoo::imitation::trainer::train(task, &demos, config, &opts)?;
    println!("{} on {}: {}", args.algo.name(), spec.id, last.display());
    Ok(ExitCode::SUCCESS)
}
