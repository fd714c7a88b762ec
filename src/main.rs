//! The `zoo` command line. Each subcommand is a thin layer over the library.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use zoo::envs::{self, trace};
use zoo::imitation::Demonstrations;
use zoo::imitation::discriminator::Likelihood;
use zoo::imitation::trainer::{Algo, TrainOptions};

#[derive(Parser)]
#[command(name = "zoo", version, about = "GAIL and Bayesian GAIL on MuJoCo tasks with Gymnasium v5 semantics")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Environment tools: list the tasks, replay a Gymnasium reference trace.
    #[command(subcommand)]
    Env(EnvCommand),
    /// Train an imitator (BGAIL by default) from expert demonstrations.
    Train(TrainArgs),
    /// Train an expert by TRPO on the true reward.
    Expert(ExpertArgs),
    /// Evaluate a checkpoint's policy over N episodes.
    Eval(EvalArgs),
    /// Record demonstrations from a checkpoint's policy.
    Demos(DemosArgs),
    /// Serve the checkpoints of a folder over HTTP (/act, /cost, /models, /healthz).
    Serve(ServeArgs),
    /// Run a grid of tasks × algorithms × seeds into results/ (resumable; one process per core).
    Experiment(ExperimentArgs),
    /// Table 1, steps to 90% of the expert and learning curves from a results/ folder.
    Report(ReportArgs),
    /// Throughput benchmarks, each with its same-run reference.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Args)]
struct TrainArgs {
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

#[derive(Args)]
struct ExpertArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (default: checkpoints/runs/<env>-expert-s<seed>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue from <out>/last.safetensors.
    #[arg(long)]
    resume: bool,
    /// Env steps to train for (default: the preset's budget).
    #[arg(long)]
    steps: Option<usize>,
    /// Env worker threads.
    #[arg(long, default_value_t = 2)]
    workers: usize,
}

#[derive(Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["checkpoint", "runs", "server"])))]
struct EvalArgs {
    /// One checkpoint to evaluate.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Several run folders: each one's last.safetensors is evaluated, and the median run
    /// (the 3rd best of 5, as in the paper's Table 1) is reported.
    #[arg(long, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// A `zoo serve` to ask for actions (http://host:port); needs --model.
    #[arg(long, requires = "model")]
    server: Option<String>,
    /// The served model's name (see GET /models).
    #[arg(long, requires = "server")]
    model: Option<String>,
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Episode j starts from reset(seed + j).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sample actions instead of taking the mean.
    #[arg(long)]
    stochastic: bool,
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Print the result as one JSON object on the last line.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ExperimentArgs {
    /// Tasks, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "hopper,walker2d,halfcheetah")]
    tasks: Vec<String>,
    /// Algorithms, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "gail-vanilla,gail,bgail")]
    algos: Vec<Algo>,
    /// Seeds 0..N.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Env steps per run.
    #[arg(long, default_value_t = 1_500_000)]
    budget: usize,
    /// Trajectories of each run's final evaluation.
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Results folder: one subfolder per run, <task>/<algo>-s<seed>.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// The experts each task's return is compared with (<task>.safetensors; default: the
    /// shipped ones).
    #[arg(long)]
    experts: Option<PathBuf>,
    /// Runs at a time (default: one per core; each run uses one env worker).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only grid cell I (0-based, tasks × algorithms × seeds in that order), as a cluster
    /// job array does: `--index $SLURM_ARRAY_TASK_ID`.
    #[arg(long)]
    index: Option<usize>,
    /// List the cells, their indices and states, and run nothing.
    #[arg(long)]
    list: bool,
}

#[derive(Args)]
struct ReportArgs {
    /// The results folder `zoo experiment` wrote.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// Where report.md, curves.png and curves.svg go (default: the results folder).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct DemosArgs {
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

#[derive(Args)]
struct ServeArgs {
    /// The folder whose checkpoints are served: DIR/<name>.safetensors and DIR/<name>/last.safetensors.
    #[arg(long, default_value = "checkpoints")]
    checkpoints: PathBuf,
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: std::net::SocketAddr,
    /// Largest request body in bytes.
    #[arg(long, default_value_t = 4 << 20)]
    body_limit: usize,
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
    /// TRPO update times at batch 1000 and 5000, and a whole 1000-step iteration against its
    /// bare physics time.
    Trpo(BenchTrpoArgs),
    /// One whole GAIL/BGAIL iteration against the bare physics time of its steps.
    Iteration(BenchIterationArgs),
    /// One SVGD step of K batched particles (fused op) against candle's own ops and K separate
    /// gradient computations.
    Svgd(BenchSvgdArgs),
    /// /act requests per second and latency on loopback, batch 1 and 64, concurrent clients.
    Serve(BenchServeArgs),
}

#[derive(Args)]
struct BenchServeArgs {
    /// The checkpoint served (default: the shipped Hopper expert).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    #[arg(long, default_value_t = 4)]
    clients: usize,
    /// Seconds of load per batch size.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchSvgdArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, default_value_t = 5)]
    particles: usize,
    /// Agent pairs (and as many expert pairs) per step.
    #[arg(long, default_value_t = 1000)]
    pairs: usize,
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchIterationArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, value_enum, default_value_t = Algo::Bgail)]
    algo: Algo,
    /// Agent pairs per iteration (default: the algorithm's preset).
    #[arg(long)]
    batch: Option<usize>,
    #[arg(long, default_value_t = 2)]
    workers: usize,
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Demonstrations (default: the shipped ones).
    #[arg(long)]
    demos: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchTrpoArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, default_value_t = 8)]
    vec_envs: usize,
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Repetitions of each measurement (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    #[arg(long)]
    json: bool,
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

/// With `--json`, the figures as one JSON object on the last line.
fn print_json(json: bool, value: &impl serde::Serialize) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(value)?);
    }
    Ok(())
}

/// Where `zoo train` puts a run by default.
fn run_dir(env: &str, algo: &str, seed: u64) -> PathBuf {
    PathBuf::from(format!("checkpoints/runs/{env}-{algo}-s{seed}"))
}

/// The shipped demonstrations of a task.
fn shipped_demos(env: &str) -> PathBuf {
    shipped(&format!("checkpoints/experts/{env}-demos.safetensors"))
}

/// A shipped file: under the current folder, or in the source tree the binary was built from.
fn shipped(relative: &str) -> PathBuf {
    let relative = PathBuf::from(relative);
    if relative.exists() {
        return relative;
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// candle allocates a fresh buffer for every tensor op. mimalloc reuses freed buffers where
/// glibc maps, faults in and zeroes new pages for each one over 128 KiB.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's `mi_option_purge_delay` (index 15 in mimalloc 2 and 3).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// By default mimalloc hands freed pages back to the OS after 10 ms, and the next op faults
/// them in again; training reuses the same buffer sizes every iteration, so keep them.
fn keep_freed_memory() {
    // SAFETY: sets an allocator option; called before any thread starts.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
}

fn main() -> ExitCode {
    // candle keeps gradient graphs (for double-backprop Fisher-vector products) only where a
    // thread sees this before its first backward pass; set it before any thread starts.
    // SAFETY: no other thread exists yet.
    unsafe { std::env::set_var("CANDLE_GRAD_DO_NOT_DETACH", "1") };
    // Our nets are small: candle's own thread pool costs more than it gains at these sizes,
    // and the trainer already keeps both cores busy (env workers, and the policy and SVGD steps
    // side by side). Set RAYON_NUM_THREADS yourself to override.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: as above.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
    keep_freed_memory();
    let cli = Cli::parse();
    // Trainings and grids stop cleanly on SIGTERM/SIGINT (zoo::run); other commands keep the
    // default action.
    if matches!(cli.command, Command::Train(_) | Command::Expert(_) | Command::Experiment(_)) {
        zoo::run::stop_on_signals();
    }
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", zoo::error_text(&err));
            match err.downcast_ref::<zoo::run::RunError>() {
                Some(e) => ExitCode::from(e.exit_code()),
                None => ExitCode::FAILURE,
            }
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Env(EnvCommand::List) => {
            println!("{:<16} {:>8} {:>8} {:>8} {:>6}", "env", "obs_dim", "act_dim", "dt", "skip");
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
            Ok(if report.passed(tol) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Command::Train(args) => {
            let task = envs::task_by_name(&args.env)?;
            let spec = task.spec();
            let demos_path = args.demos.unwrap_or_else(|| shipped_demos(spec.name));
            let mut demos = Demonstrations::load_for(&demos_path, spec.id)
                .context("loading demonstrations (record some with `zoo demos`, or pass --demos)")?;
            if let Some(n) = args.trajectories {
                demos = demos.first_trajectories(n)?;
            }
            let preset = zoo::preset::preset(spec.id);
            if args.algo == Algo::Bc {
                let out = args.out.unwrap_or_else(|| run_dir(spec.name, "bc", args.seed));
                let last = zoo::imitation::bc::train_bc(task, &demos, preset.imitation_config(Algo::Bgail).agent, args.seed, &out)?;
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
        Command::Experiment(args) => {
            use zoo::experiment::{Grid, Runner, cell_state};
            let tasks = args.tasks.iter().map(|t| envs::task_by_name(t)).collect::<Result<Vec<_>, _>>()?;
            let grid = Grid::new(tasks, args.algos, (0..args.seeds).collect())?;
            let mut cells = grid.cells();
            if args.list {
                for (i, cell) in cells.iter().enumerate() {
                    let iterations = cell.iterations(args.budget);
                    let state = cell_state(&cell.dir(&args.out), iterations);
                    println!("{i:>4}  {:<28} {iterations:>6} iters  {state}", cell.label());
                }
                return Ok(ExitCode::SUCCESS);
            }
            if let Some(i) = args.index {
                anyhow::ensure!(
                    i < cells.len(),
                    "--index {i} is outside the grid's {} cells (0..{})",
                    cells.len(),
                    cells.len()
                );
                cells = vec![cells[i]];
            }
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let runner = Runner {
                zoo: std::env::current_exe().context("locating the zoo binary")?,
                root: args.out.clone(),
                budget: args.budget,
                episodes: args.episodes,
                experts: args.experts.unwrap_or_else(|| shipped("checkpoints/experts")),
                verbose: true,
            };
            runner.run(&cells, args.jobs.unwrap_or(cores))?;
            println!(
                "{} runs in {}; `zoo report --results {}` summarises them",
                cells.len(),
                args.out.display(),
                args.out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Report(args) => {
            let out = args.out.unwrap_or_else(|| args.results.clone());
            for path in zoo::experiment::report::write_report(&args.results, &out)? {
                println!("wrote {}", path.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Expert(args) => {
            let task = envs::task_by_name(&args.env)?;
            let preset = zoo::preset::preset(task.spec().id);
            let out = args.out.unwrap_or_else(|| {
                PathBuf::from(format!("checkpoints/runs/{}-expert-s{}", task.spec().name, args.seed))
            });
            let opts = zoo::rl::expert::ExpertOptions {
                seed: args.seed,
                out,
                resume: args.resume,
                total_steps: args.steps,
                workers: args.workers,
                progress: true,
            };
            let last = zoo::rl::expert::train_expert(task, &preset.expert.expert_config(), &opts)?;
            println!("expert checkpoint: {}", last.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Serve(args) => {
            let registry = std::sync::Arc::new(zoo::server::Registry::open(&args.checkpoints)?);
            for m in registry.list() {
                println!("serving {} ({} {}, K = {})", m.name, m.env, m.algorithm, m.particles);
            }
            let config =
                zoo::server::ServerConfig { addr: args.addr, body_limit: args.body_limit, ..Default::default() };
            let runtime = tokio::runtime::Runtime::new()?;
            runtime.block_on(async {
                let listener = tokio::net::TcpListener::bind(config.addr)
                    .await
                    .with_context(|| format!("cannot listen on {}", config.addr))?;
                println!("listening on http://{}", listener.local_addr()?);
                zoo::server::serve_until(registry, config, listener, zoo::server::stop_signal()).await?;
                // stdout may be gone by now (a closed pipe); the exit status says it all.
                let _ = writeln!(std::io::stdout(), "stopped");
                anyhow::Ok(())
            })?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(args) if args.server.is_some() => {
            let (url, name) = (args.server.unwrap(), args.model.expect("clap requires --model with --server"));
            anyhow::ensure!(!args.stochastic, "evaluation over HTTP uses the server's mean actions; drop --stochastic");
            let mut client = zoo::server::client::HttpClient::new(&url)?;
            let (_, listing) = client.get_json("/models")?;
            let env = listing["models"]
                .as_array()
                .and_then(|ms| ms.iter().find(|m| m["name"] == name.as_str()))
                .and_then(|m| m["env"].as_str())
                .with_context(|| format!("{url} serves no model {name:?}"))?
                .to_string();
            let task = envs::task_by_name(&env)?;
            let actor = zoo::server::client::HttpActor::new(&url, &name)?;
            let r = zoo::eval::evaluate(task, &actor, args.episodes, args.seed, false, args.workers)
                .map_err(anyhow::Error::msg)?;
            println!(
                "{} ({name} over HTTP): {} episodes, return {:.2} ± {:.2} (min {:.2}, max {:.2}), mean length {:.1}",
                r.env, r.episodes, r.mean, r.std, r.min, r.max, r.mean_length
            );
            print_json(args.json, &r)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(args) if !args.runs.is_empty() => {
            let mut rows = Vec::new();
            for dir in &args.runs {
                let path = dir.join("last.safetensors");
                let (task, actor, _) = zoo::eval::load_policy(&path)?;
                let r = zoo::eval::evaluate(task, &actor, args.episodes, args.seed, args.stochastic, args.workers)
                    .map_err(anyhow::Error::msg)?;
                println!("{}: {:.2} ± {:.2} over {} episodes", dir.display(), r.mean, r.std, r.episodes);
                rows.push((dir.display().to_string(), r));
            }
            let (rank, dir, r) = zoo::eval::median_run(&rows);
            println!(
                "{} best of {} runs ({dir}): {:.2} ± {:.2} over {} episodes",
                zoo::eval::ordinal(rank),
                rows.len(),
                r.mean,
                r.std,
                r.episodes
            );
            if args.json {
                let runs: Vec<_> =
                    rows.iter().map(|(d, r)| serde_json::json!({"run": d, "mean": r.mean, "std": r.std})).collect();
                println!(
                    "{}",
                    serde_json::json!({"env": r.env, "episodes": r.episodes, "runs": runs, "rank": rank, "run": dir, "mean": r.mean, "std": r.std})
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(args) => {
            let checkpoint = args.checkpoint.expect("clap requires --checkpoint or --runs");
            let (task, actor, _) = zoo::eval::load_policy(&checkpoint)?;
            let r = zoo::eval::evaluate(task, &actor, args.episodes, args.seed, args.stochastic, args.workers)
                .map_err(anyhow::Error::msg)?;
            println!(
                "{}: {} episodes, return {:.2} ± {:.2} (min {:.2}, max {:.2}), mean length {:.1}",
                r.env, r.episodes, r.mean, r.std, r.min, r.max, r.mean_length
            );
            print_json(args.json, &r)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Demos(args) => {
            let (task, actor, _) = zoo::eval::load_policy(&args.checkpoint)?;
            let demos =
                Demonstrations::record(task, &actor, args.episodes, args.seed, args.stochastic, args.complete_only)?;
            let actions = if args.stochastic { "sampled actions" } else { "mean actions" };
            let sampling =
                if args.complete_only { format!("{actions}, complete episodes only") } else { actions.into() };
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
        Command::Bench(BenchCommand::Serve(args)) => {
            anyhow::ensure!(args.clients >= 1 && args.seconds > 0.0, "--clients and --seconds must be positive");
            let checkpoint = args.checkpoint.unwrap_or_else(|| {
                let relative = PathBuf::from("checkpoints/experts/hopper.safetensors");
                if relative.exists() { relative } else { PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative) }
            });
            let b = zoo::bench::serve::bench_serve(&checkpoint, args.clients, args.seconds)?;
            println!("{} /act on loopback, {} keep-alive clients:", b.env, b.clients);
            for f in [&b.batch_1, &b.batch_64] {
                println!(
                    "  batch {:>3}: {:>8.0} req/s, p50 {:.3} ms, p99 {:.3} ms ({} requests)",
                    f.batch, f.req_per_s, f.p50_ms, f.p99_ms, f.requests
                );
            }
            print_json(args.json, &b)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Svgd(args)) => {
            let spec = envs::task_by_name(&args.env)?.spec();
            anyhow::ensure!(args.particles >= 1 && args.pairs >= 1, "--particles and --pairs must be at least 1");
            let b = zoo::bench::svgd::bench_svgd(
                spec.obs_dim,
                spec.act_dim,
                args.particles,
                args.pairs,
                args.repeats.max(1),
            )?;
            println!("{}: SVGD step, K = {}, {} agent + {} expert pairs:", spec.id, b.particles, b.pairs, b.pairs);
            println!(
                "  batched particles   {:>8.1} ms per step ({:.1} steps/s)",
                1e3 * b.batched_step_s,
                b.steps_per_s
            );
            println!(
                "  candle's own ops    {:>8.1} ms  ({:.2}x the fused step)",
                1e3 * b.unfused_step_s,
                b.ratio_unfused_to_fused
            );
            println!(
                "  K separate grads    {:>8.1} ms  ({:.2}x the batched step)",
                1e3 * b.separate_grads_s,
                b.ratio_separate_to_batched
            );
            print_json(args.json, &b)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Iteration(args)) => {
            let task = envs::task_by_name(&args.env)?;
            let demos = Demonstrations::load(&args.demos.unwrap_or_else(|| shipped_demos(task.spec().name)))?;
            let repeats = args.repeats.max(1);
            let b = zoo::bench::iteration::bench_iteration(task, &demos, args.algo, args.batch, args.workers, repeats)?;
            println!(
                "{} {} (K = {}), {} pairs per iteration, {} env workers, median of {repeats} iterations:",
                b.env, b.algo, b.particles, b.batch, b.workers
            );
            println!(
                "  whole iteration   {:>8.1} ms  ({:.2}x the bare physics time {:.1} ms on one core; {:.2}x it over {} workers)",
                1e3 * b.iteration_s,
                b.ratio_to_physics,
                1e3 * b.physics_s,
                b.ratio_to_parallel_physics,
                b.workers
            );
            println!(
                "  serially          {:>8.1} ms  (no rollout collected beside the SVGD steps)",
                1e3 * b.serial_iteration_s
            );
            println!(
                "  CPU time          {:>8.3} s per 1000 env steps ({:.2}x single-core physics)",
                b.cpu_s_per_1000_steps, b.cpu_ratio_to_physics
            );
            println!("  rollout           {:>8.1} ms  (where not collected ahead)", 1e3 * b.rollout_s);
            println!("  predictive cost   {:>8.1} ms", 1e3 * b.cost_s);
            println!("  policy step       {:>8.1} ms  (the SVGD steps run beside it ...", 1e3 * b.policy_s);
            println!("  next rollout      {:>8.1} ms  ... and beside this)", 1e3 * b.lookahead_s);
            println!("  SVGD steps        {:>8.1} ms  (on their own thread)", 1e3 * b.discriminator_s);
            print_json(args.json, &b)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Trpo(args)) => {
            let task = envs::task_by_name(&args.env)?;
            let b = zoo::bench::trpo::bench_trpo(task, args.vec_envs, args.workers, args.repeats.max(1))?;
            println!("{} (median of {} runs):", b.env, args.repeats.max(1));
            println!("  TRPO step, batch 1000      {:>8.1} ms", 1e3 * b.trpo_step_1000_s);
            println!("  TRPO step, batch 5000      {:>8.1} ms", 1e3 * b.trpo_step_5000_s);
            println!("  whole update, batch 1000   {:>8.1} ms", 1e3 * b.update_1000_s);
            println!("  whole update, batch 5000   {:>8.1} ms", 1e3 * b.update_5000_s);
            println!(
                "  1000-step iteration        {:>8.1} ms  (rollout {:.1} ms; bare physics {:.1} ms; {:.2}x physics)",
                1e3 * b.iteration_s,
                1e3 * b.rollout_s,
                1e3 * b.physics_s,
                b.ratio_to_physics
            );
            print_json(args.json, &b)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Env(args)) => {
            let task = envs::task_by_name(&args.env)?;
            let b = zoo::bench::env::bench_env(task, args.steps, args.vec_envs, args.workers)
                .with_context(|| format!("benchmarking {}", task.spec().id))?;
            println!("{} over {} env steps each:", b.env, b.steps);
            println!("  bare mj_step loop    {:>10.0} steps/s", b.bare_steps_per_s);
            println!("  one env              {:>10.0} steps/s  ({:.3}x bare)", b.env_steps_per_s, b.ratio_env_to_bare);
            println!(
                "  vec env ({} envs, {} workers) {:>10.0} steps/s  ({:.3}x one env)",
                b.vec_envs, b.vec_workers, b.vec_steps_per_s, b.ratio_vec_to_env
            );
            print_json(args.json, &b)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
