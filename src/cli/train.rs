//! `zoo train`: one imitation run (BGAIL, tuned or vanilla GAIL, behaviour cloning), resumable.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};

use super::{run_dir, shipped_demos};
use zoo::checkpoint::Checkpoint;
use zoo::envs;
use zoo::imitation::Demonstrations;
use zoo::imitation::discriminator::{Likelihood, gradient_penalty_from_flag};
use zoo::imitation::trainer::{Algo, ImitationConfig, TrainOptions};
use zoo::run::RunDir;

#[derive(Args)]
pub struct TrainArgs {
    /// The task (default: hopper; with --resume, the run's).
    #[arg(long)]
    env: Option<String>,
    /// The algorithm (default: bgail; with --resume, the run's).
    #[arg(long, value_enum)]
    algo: Option<Algo>,
    /// Discriminator particles K (default: the algorithm's preset; 1 is GAIL).
    #[arg(long)]
    particles: Option<usize>,
    /// The run's seed (default: 0; with --resume, the run's).
    #[arg(long)]
    seed: Option<u64>,
    /// Iterations (default: the preset's, e.g. 4001 on Hopper). With --resume, the run's new
    /// length: a finished run continues to it.
    #[arg(long)]
    iters: Option<usize>,
    /// Env steps to train for, instead of --iters (the off-policy algorithms count in steps;
    /// on-policy, the iterations that spend them at the batch size). With --resume, the run's
    /// new length.
    #[arg(long, conflicts_with = "iters")]
    steps: Option<usize>,
    /// Agent pairs per iteration (default: the algorithm's preset, or the protocol's).
    #[arg(long)]
    batch: Option<usize>,
    /// The experiment the run belongs to: Figure 2's (each algorithm's own pairs per iteration)
    /// or Table 1's (50 000 pairs per iteration for every algorithm, 501 iterations, 1501 on
    /// Humanoid, a checkpoint every 10). Default: figure2; with --resume, the run's.
    #[arg(long, value_enum)]
    protocol: Option<zoo::preset::Protocol>,
    /// Demonstrations: zoo's safetensors, baselines-style .npz (obs, acs, ep_rets) or a Minari
    /// dataset folder (default: the shipped checkpoints/experts/<env>-demos.safetensors; with
    /// --resume, the ones the run records).
    #[arg(long)]
    demos: Option<PathBuf>,
    /// Use only the first N demonstration episodes (with --resume: as the run records).
    #[arg(long, alias = "trajectories")]
    episodes: Option<usize>,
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
    /// Continue from <out>/last.safetensors, with the run's own settings: a flag that
    /// contradicts them is refused.
    #[arg(long, conflicts_with = "overwrite")]
    resume: bool,
    /// Delete the run already in <out> (its metrics, checkpoints and evaluation) and start again.
    /// Without this or --resume, a folder that holds a run is refused.
    #[arg(long)]
    overwrite: bool,
    /// Env worker threads.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Off-policy: the generator's reward, the negated predictive cost (the paper's) or the mean
    /// logit (DAC's log D − log(1 − D)) (default: the preset's).
    #[arg(long, value_enum)]
    reward: Option<zoo::imitation::offpolicy::RewardForm>,
    /// Off-policy: one SVGD step every N env steps (default: the preset's).
    #[arg(long)]
    disc_every: Option<usize>,
    /// Off-policy: SAC gradient steps per env step, the update-to-data ratio (default: the
    /// preset's: 2 on Hopper, 1 elsewhere).
    #[arg(long)]
    updates_per_step: Option<usize>,
    /// Off-policy: the particles' Adam learning rate (default: the preset's).
    #[arg(long)]
    disc_lr: Option<f64>,
    /// Off-policy: λ of a gradient penalty on each particle's logit at points between agent and
    /// expert pairs (default: the preset's, DAC's 10; 0 turns it off).
    #[arg(long)]
    gradient_penalty: Option<f64>,
}

/// What a resumed run records of itself: its checkpoint's metadata.
struct Recorded {
    env: String,
    seed: u64,
    config: ImitationConfig,
    demos: Option<PathBuf>,
    trajectories: Option<usize>,
}

impl Recorded {
    fn load(dir: &RunDir) -> Result<Self> {
        let last = zoo::run::last_path(&dir.path);
        let ckpt = Checkpoint::load(&last)?;
        let shown = last.display();
        let meta = |k: &str| ckpt.meta(k).with_context(|| format!("{shown} has no {k} in its metadata"));
        Ok(Self {
            env: meta("env")?.to_string(),
            seed: meta("seed")?.parse()?,
            config: serde_json::from_str(meta("config")?).with_context(|| format!("{shown}: its config"))?,
            demos: ckpt.meta("demos").map(PathBuf::from),
            trajectories: ckpt.meta("demos_trajectories").and_then(|n| n.parse().ok()),
        })
    }

    /// Refuses a flag whose value differs from the run's: a resumed run keeps its settings, and
    /// saying otherwise on the command line is a mistake to report, not to ignore.
    fn check(&self, args: &TrainArgs, dir: &RunDir) -> Result<()> {
        fn value(v: &impl ValueEnum) -> String {
            v.to_possible_value().map(|p| p.get_name().to_string()).unwrap_or_default()
        }
        let c = &self.config;
        let mut contradictions: Vec<(&str, String, String)> = Vec::new();
        if let Some(env) = &args.env {
            let given = envs::task_by_name(env)?.spec().id;
            if given != self.env {
                contradictions.push(("--env", env.clone(), self.env.clone()));
            }
        }
        if let Some(algo) = args.algo
            && algo != c.algo
        {
            contradictions.push(("--algo", algo.name().into(), c.algo.name().into()));
        }
        if let Some(k) = args.particles
            && k != c.disc.particles
        {
            contradictions.push(("--particles", k.to_string(), c.disc.particles.to_string()));
        }
        if let Some(seed) = args.seed
            && seed != self.seed
        {
            contradictions.push(("--seed", seed.to_string(), self.seed.to_string()));
        }
        if let Some(p) = args.protocol
            && p != c.protocol
        {
            contradictions.push(("--protocol", p.name().into(), c.protocol.name().into()));
        }
        if let Some(b) = args.batch
            && b != c.batch
        {
            contradictions.push(("--batch", b.to_string(), c.batch.to_string()));
        }
        if let Some(l) = args.likelihood
            && l != c.disc.likelihood
        {
            contradictions.push(("--likelihood", value(&l), value(&c.disc.likelihood)));
        }
        if let Some(f) = args.norm_floor
            && (f != c.agent.norm_floor || f != c.disc.norm_floor)
        {
            contradictions.push(("--norm-floor", value(&f), value(&c.agent.norm_floor)));
        }
        if args.true_reward && !c.true_reward {
            contradictions.push(("--true-reward", "set".into(), "trained on the discriminator's cost".into()));
        }
        if let (Some(n), Some(recorded)) = (args.episodes, self.trajectories)
            && n != recorded
        {
            contradictions.push(("--episodes", n.to_string(), recorded.to_string()));
        }
        if let Some((flag, given, run)) = contradictions.first() {
            let more = match contradictions.len() {
                1 => String::new(),
                n => format!(
                    " (and {} more: {})",
                    n - 1,
                    contradictions[1..].iter().map(|c| c.0).collect::<Vec<_>>().join(", ")
                ),
            };
            bail!(
                "{flag} {given} contradicts the run in {}, which is {run}{more}; a resumed run keeps its own settings: \
                 drop {flag}, or start a new run (another --out, or --overwrite to delete this one)",
                dir.path.display()
            );
        }
        Ok(())
    }
}

/// The run's task, demonstrations and configuration: the run's own when it resumes, otherwise
/// the preset's with the flags applied.
fn prepare(
    args: &TrainArgs,
    dir: &RunDir,
) -> Result<(&'static dyn envs::Task, Demonstrations, ImitationConfig, TrainOptions)> {
    let recorded = if dir.resuming {
        let recorded = Recorded::load(dir)?;
        recorded.check(args, dir)?;
        Some(recorded)
    } else {
        None
    };
    let env = match &recorded {
        Some(r) => r.env.clone(),
        None => args.env.clone().unwrap_or_else(|| "hopper".into()),
    };
    let task = envs::task_by_name(&env)?;
    let spec = task.spec();
    let demos_path = args
        .demos
        .clone()
        .or_else(|| recorded.as_ref().and_then(|r| r.demos.clone()))
        .unwrap_or_else(|| shipped_demos(spec.name));
    let trajectories = args.episodes.or(recorded.as_ref().and_then(|r| r.trajectories));
    let mut demos = zoo::imitation::recipe::load_or_rebuild(&demos_path, spec.id)
        .context("loading demonstrations (record some with `zoo demos`, or pass --demos)")?;
    if let Some(n) = trajectories {
        demos = demos.first_trajectories(n)?;
    }
    // Behaviour cloning trains BGAIL's policy net.
    let algo = args.algo.filter(|a| *a != Algo::Bc).unwrap_or(Algo::Bgail);
    let mut config = zoo::preset::preset(spec.id).protocol_config(algo, args.protocol.unwrap_or_default());
    if let Some(k) = args.particles {
        anyhow::ensure!(k >= 1, "--particles must be at least 1");
        config.disc.particles = k;
    }
    if let Some(b) = args.batch {
        anyhow::ensure!(b >= 1, "--batch must be at least 1");
        config.batch = b;
    }
    let iters = args.iters.or(args.steps.map(|s| s.div_ceil(config.batch).max(1)));
    if let Some(n) = iters {
        config.iterations = n;
    }
    if let Some(l) = args.likelihood {
        config.disc.likelihood = l;
    }
    if let Some(f) = args.norm_floor {
        config.agent.norm_floor = f;
        config.disc.norm_floor = f;
    }
    config.true_reward = args.true_reward;
    let opts = TrainOptions {
        seed: recorded.as_ref().map_or(args.seed.unwrap_or(0), |r| r.seed),
        out: dir.path.clone(),
        resume: dir.resuming,
        overwrite: args.overwrite,
        demos_source: Some((demos_path, trajectories)),
        workers: args.workers,
        progress: true,
        stop_after: None,
        extend_to: if dir.resuming { iters } else { None },
    };
    Ok((task, demos, config, opts))
}

pub fn run(args: TrainArgs) -> Result<ExitCode> {
    let algo = args.algo.unwrap_or(Algo::Bgail);
    let out = match &args.out {
        Some(out) => out.clone(),
        None => {
            let env = envs::task_by_name(args.env.as_deref().unwrap_or("hopper"))?;
            run_dir(env.spec().name, algo.name(), args.seed.unwrap_or(0))
        }
    };
    // The folder is locked before anything is loaded, so a second writer is refused at once.
    let dir = RunDir::open(&out, args.resume, args.overwrite)?;
    let recorded_algo = if dir.resuming {
        Checkpoint::load(&zoo::run::last_path(&dir.path))?.meta("algo").and_then(|a| Algo::from_str(a, true).ok())
    } else {
        None
    };
    if recorded_algo.unwrap_or(algo).is_off_policy() {
        return run_offpolicy(&args, dir, recorded_algo.unwrap_or(algo));
    }
    if algo == Algo::Bc {
        if args.resume {
            dir.abandon();
            bail!("behaviour cloning trains in one go and does not resume; run it again with --overwrite");
        }
        return match prepare(&args, &dir) {
            Ok((task, demos, config, _)) => {
                let last = zoo::imitation::bc::train_bc(task, &demos, config.agent, args.seed.unwrap_or(0), &dir)?;
                println!("behaviour-cloning checkpoint: {}", last.display());
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => {
                dir.abandon();
                Err(e)
            }
        };
    }
    let (task, demos, config, opts) = match prepare(&args, &dir) {
        Ok(prepared) => prepared,
        Err(e) => {
            dir.abandon();
            return Err(e);
        }
    };
    let algo = if dir.resuming { Recorded::load(&dir)?.config.algo } else { algo };
    let last = zoo::imitation::trainer::train_in(dir, task, &demos, config, &opts)?;
    println!("{} on {}: {}", algo.name(), task.spec().id, last.display());
    Ok(ExitCode::SUCCESS)
}

/// `zoo train --algo bgail-sac|gail-sac`: the off-policy loop (`zoo::imitation::offpolicy`),
/// with the same lock, stop, resume and flag checks as the on-policy algorithms.
fn run_offpolicy(args: &TrainArgs, dir: RunDir, algo: Algo) -> Result<ExitCode> {
    use zoo::imitation::offpolicy::{OffPolicyConfig, train_offpolicy};
    type Prepared = (&'static dyn envs::Task, Demonstrations, OffPolicyConfig, u64, (PathBuf, Option<usize>));
    let prepared = (|| -> Result<Prepared> {
        for (given, flag) in [
            (args.likelihood.is_some(), "--likelihood"),
            (args.norm_floor.is_some(), "--norm-floor"),
            (args.true_reward, "--true-reward"),
            (args.protocol.is_some(), "--protocol"),
            (args.batch.is_some(), "--batch"),
        ] {
            if given {
                bail!(
                    "{flag} applies to the on-policy algorithms; {} takes its settings from the [{}] preset",
                    algo.name(),
                    algo.name()
                );
            }
        }
        let steps = args.steps.or(args.iters.map(|n| n * 1000));
        let recorded = if dir.resuming {
            let last = zoo::run::last_path(&dir.path);
            let ckpt = Checkpoint::load(&last)?;
            let meta = |k: &str| ckpt.meta(k).with_context(|| format!("{} has no {k}", last.display()));
            let config: OffPolicyConfig = serde_json::from_str(meta("config")?)?;
            let (env, seed): (String, u64) = (meta("env")?.into(), meta("seed")?.parse()?);
            let mut contradictions = Vec::new();
            if let Some(e) = &args.env
                && envs::task_by_name(e)?.spec().id != env
            {
                contradictions.push(("--env", e.clone(), env.clone()));
            }
            if let Some(a) = args.algo
                && a != config.algo
            {
                contradictions.push(("--algo", a.name().into(), config.algo.name().into()));
            }
            if let Some(s) = args.seed
                && s != seed
            {
                contradictions.push(("--seed", s.to_string(), seed.to_string()));
            }
            if let Some(k) = args.particles
                && k != config.disc.particles
            {
                contradictions.push(("--particles", k.to_string(), config.disc.particles.to_string()));
            }
            if let Some(r) = args.reward
                && r != config.reward
            {
                let name = |r: zoo::imitation::offpolicy::RewardForm| {
                    clap::ValueEnum::to_possible_value(&r).map_or(format!("{r:?}"), |v| v.get_name().to_string())
                };
                contradictions.push(("--reward", name(r), name(config.reward)));
            }
            if let Some(n) = args.disc_every
                && n != config.disc_every
            {
                contradictions.push(("--disc-every", n.to_string(), config.disc_every.to_string()));
            }
            if let Some(n) = args.updates_per_step
                && n != config.sac.updates_per_step
            {
                contradictions.push(("--updates-per-step", n.to_string(), config.sac.updates_per_step.to_string()));
            }
            if let Some(lr) = args.disc_lr
                && lr != config.disc.lr
            {
                contradictions.push(("--disc-lr", lr.to_string(), config.disc.lr.to_string()));
            }
            if let Some(lambda) = args.gradient_penalty
                && gradient_penalty_from_flag(lambda)? != config.disc.gradient_penalty
            {
                let run = config.disc.gradient_penalty.map_or("without one".into(), |l| l.to_string());
                contradictions.push(("--gradient-penalty", lambda.to_string(), run));
            }
            if let Some((flag, given, run)) = contradictions.first() {
                bail!(
                    "{flag} {given} contradicts the run in {}, which is {run}; a resumed run keeps its own settings: \
                     drop {flag}, or start a new run (another --out, or --overwrite to delete this one)",
                    dir.path.display()
                );
            }
            if let Some(s) = steps {
                let at: usize = meta("env_steps")?.parse()?;
                anyhow::ensure!(s >= at, "{} is at {at} env steps; it cannot be shortened to {s}", last.display());
            }
            let demos = ckpt.meta("demos").map(PathBuf::from);
            let trajectories = ckpt.meta("demos_trajectories").and_then(|n| n.parse().ok());
            Some((env, seed, config, demos, trajectories))
        } else {
            None
        };
        let env =
            recorded.as_ref().map_or_else(|| args.env.clone().unwrap_or_else(|| "hopper".into()), |r| r.0.clone());
        let task = envs::task_by_name(&env)?;
        let spec = task.spec();
        let demos_path = args
            .demos
            .clone()
            .or_else(|| recorded.as_ref().and_then(|r| r.3.clone()))
            .unwrap_or_else(|| shipped_demos(spec.name));
        let trajectories = args.episodes.or(recorded.as_ref().and_then(|r| r.4));
        let mut demos = zoo::imitation::recipe::load_or_rebuild(&demos_path, spec.id)
            .context("loading demonstrations (record some with `zoo demos`, or pass --demos)")?;
        if let Some(n) = trajectories {
            demos = demos.first_trajectories(n)?;
        }
        let mut config = match &recorded {
            Some(r) => r.2.clone(),
            None => zoo::preset::preset(spec.id).offpolicy_config(algo),
        };
        if let Some(k) = args.particles {
            anyhow::ensure!(k >= 1, "--particles must be at least 1");
            config.disc.particles = k;
        }
        if let Some(s) = steps {
            config.total_steps = s;
        }
        if !dir.resuming {
            if let Some(r) = args.reward {
                config.reward = r;
            }
            if let Some(n) = args.disc_every {
                anyhow::ensure!(n >= 1, "--disc-every must be at least 1");
                config.disc_every = n;
            }
            if let Some(n) = args.updates_per_step {
                anyhow::ensure!(n >= 1, "--updates-per-step must be at least 1");
                config.sac.updates_per_step = n;
            }
            if let Some(lr) = args.disc_lr {
                config.disc.lr = lr;
            }
            if let Some(lambda) = args.gradient_penalty {
                config.disc.gradient_penalty = gradient_penalty_from_flag(lambda)?;
            }
        }
        let seed = recorded.as_ref().map_or(args.seed.unwrap_or(0), |r| r.1);
        Ok((task, demos, config, seed, (demos_path, trajectories)))
    })();
    let (task, demos, config, seed, source) = match prepared {
        Ok(p) => p,
        Err(e) => {
            dir.abandon();
            return Err(e);
        }
    };
    let last = train_offpolicy(dir, task, Some(&demos), config, seed, Some(source), true, None)?;
    println!("{} on {}: {}", algo.name(), task.spec().id, last.display());
    Ok(ExitCode::SUCCESS)
}
