//! `zoo bench`: throughput figures, each against its reference measured in the same run.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use super::{print_json, shipped_demos};
use zoo::envs;
use zoo::imitation::trainer::Algo;

#[derive(Subcommand)]
pub enum BenchCommand {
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
    /// The discriminator's GEMMs at one SVGD step's shapes: our f32 kernel against the gemm crate.
    Gemm(BenchGemmArgs),
    /// /act requests per second and latency on loopback, batch 1 and 64, concurrent clients.
    Serve(BenchServeArgs),
    /// The off-policy loop (bgail-sac by default): a SAC gradient step, an SVGD step, and whole
    /// env steps with their updates, against the bare physics of the same steps.
    Offpolicy(BenchOffPolicyArgs),
}

#[derive(Args)]
pub struct BenchOffPolicyArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    #[arg(long, value_enum, default_value_t = Algo::BgailSac)]
    algo: Algo,
    /// Env steps of the loop to time.
    #[arg(long, default_value_t = 1000)]
    steps: usize,
    /// The gradient penalty's λ (default: the preset's; 0: none). The SVGD step is timed with it,
    /// alternately with the plain one, and the loop runs with it.
    #[arg(long)]
    gradient_penalty: Option<f64>,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct BenchServeArgs {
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

#[derive(Clone, Copy, clap::ValueEnum)]
enum GemmNet {
    Disc,
    Critic,
}

#[derive(Args)]
pub struct BenchGemmArgs {
    #[arg(long, default_value = "hopper")]
    env: String,
    /// Whose products: one discriminator particle's at an SVGD step, or one SAC critic's
    /// (the task's `[bgail-sac]` preset: its hidden layers, on a minibatch of its batch size).
    #[arg(long, value_enum, default_value = "disc")]
    net: GemmNet,
    /// Agent pairs (and as many expert pairs) per step (`--net disc`).
    #[arg(long, default_value_t = 1000)]
    pairs: usize,
    #[arg(long, default_value_t = 21)]
    repeats: usize,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct BenchSvgdArgs {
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
pub struct BenchIterationArgs {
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
pub struct BenchTrpoArgs {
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
pub struct BenchEnvArgs {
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

pub fn run(command: BenchCommand) -> Result<ExitCode> {
    match command {
        BenchCommand::Serve(args) => serve(args),
        BenchCommand::Svgd(args) => svgd(args),
        BenchCommand::Gemm(args) => gemm(args),
        BenchCommand::Iteration(args) => iteration(args),
        BenchCommand::Trpo(args) => trpo(args),
        BenchCommand::Env(args) => env(args),
        BenchCommand::Offpolicy(args) => offpolicy(args),
    }
}

fn offpolicy(args: BenchOffPolicyArgs) -> Result<ExitCode> {
    let task = envs::task_by_name(&args.env)?;
    anyhow::ensure!(args.algo.is_off_policy() && args.algo != Algo::ExpertSac, "--algo must be bgail-sac or gail-sac");
    anyhow::ensure!(args.steps >= 1, "--steps must be at least 1");
    let demos = zoo::imitation::recipe::load_or_rebuild(&shipped_demos(task.spec().name), task.spec().id)?;
    let b = zoo::bench::offpolicy::bench_offpolicy(task, &demos, args.algo, args.steps, args.gradient_penalty)?;
    println!("{} {} (K = {}), median of 100 of each update, {} loop steps:", b.env, b.algo, b.particles, args.steps);
    println!(
        "  SAC gradient step  {:>8.2} ms  (critics, actor, temperature and targets on 256 rows, with their rewards)",
        b.update_ms
    );
    println!("  SVGD step          {:>8.2} ms  (256 replay pairs against 256 expert pairs)", b.disc_step_ms);
    if let (Some(ms), Some(lambda)) = (b.penalised_disc_step_ms, b.gradient_penalty) {
        println!("  with the penalty   {ms:>8.2} ms  (λ = {lambda}; {:.2}x the plain step)", ms / b.disc_step_ms);
    }
    println!(
        "  whole loop         {:>8.1} env steps/s (SAC gradient steps per env step: {}); CPU {:.3} s per 1000 steps ({:.1}x the bare physics of those steps, {:.3} s)",
        b.loop_steps_per_s,
        b.updates_per_step,
        b.cpu_s_per_1000_steps,
        b.cpu_ratio_to_physics,
        b.physics_s_per_1000_steps
    );
    println!(
        "  critics' Adam step {:>8.2} ms  (in place, as training does; {:.2} ms through flat f64 copies, alternated)",
        b.critic_adam_ms, b.critic_adam_flat_ms
    );
    print_json(args.json, &b)?;
    Ok(ExitCode::SUCCESS)
}

fn serve(args: BenchServeArgs) -> Result<ExitCode> {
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

fn svgd(args: BenchSvgdArgs) -> Result<ExitCode> {
    let spec = envs::task_by_name(&args.env)?.spec();
    anyhow::ensure!(args.particles >= 1 && args.pairs >= 1, "--particles and --pairs must be at least 1");
    let b = zoo::bench::svgd::bench_svgd(spec.obs_dim, spec.act_dim, args.particles, args.pairs, args.repeats.max(1))?;
    println!("{}: SVGD step, K = {}, {} agent + {} expert pairs:", spec.id, b.particles, b.pairs, b.pairs);
    println!("  batched particles   {:>8.1} ms per step ({:.1} steps/s)", 1e3 * b.batched_step_s, b.steps_per_s);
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

fn gemm(args: BenchGemmArgs) -> Result<ExitCode> {
    let spec = envs::task_by_name(&args.env)?.spec();
    anyhow::ensure!(args.pairs >= 1, "--pairs must be at least 1");
    let mut sizes = vec![spec.obs_dim + spec.act_dim];
    let (whose, rows) = match args.net {
        GemmNet::Disc => {
            sizes.extend(zoo::imitation::discriminator::DiscConfig::default().hidden);
            ("one discriminator particle's", 2 * args.pairs)
        }
        GemmNet::Critic => {
            let sac = zoo::preset::preset(spec.id).offpolicy_config(Algo::BgailSac).sac;
            sizes.extend(sac.hidden);
            ("one SAC critic's", sac.batch)
        }
    };
    sizes.push(1);
    let b = zoo::bench::gemm::bench_gemm(&sizes, rows, args.repeats.max(1));
    println!("{}: {whose} GEMMs, {} rows, f32, median of {} runs:", spec.id, b.rows, args.repeats);
    for s in &b.shapes {
        println!(
            "  {:<22} {:>5}x{:<5}x{:>5}  {:>7.3} ms {:>6.1} GFLOP/s ({})  gemm crate {:>7.3} ms {:>6.1} GFLOP/s  {:.2}x",
            s.what,
            s.m,
            s.n,
            s.k,
            1e3 * s.ours_s,
            s.ours_gflops,
            s.kernel,
            1e3 * s.crate_s,
            s.crate_gflops,
            s.speedup
        );
    }
    println!(
        "  all                    {:.3} ms against the gemm crate's {:.3} ms: {:.2}x",
        1e3 * b.ours_total_s,
        1e3 * b.crate_total_s,
        b.speedup
    );
    print_json(args.json, &b)?;
    Ok(ExitCode::SUCCESS)
}

fn iteration(args: BenchIterationArgs) -> Result<ExitCode> {
    let task = envs::task_by_name(&args.env)?;
    // Demonstrations shipped as a recipe (Humanoid's) are rebuilt first, as `zoo train` does.
    let path = args.demos.unwrap_or_else(|| shipped_demos(task.spec().name));
    let demos = zoo::imitation::recipe::load_or_rebuild(&path, task.spec().id)?;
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
    println!(
        "  physics reference {:>8.1} ms  (the iterations' own steps replayed bare; {} samples each, from {:+.1}% to {:+.1}%)",
        1e3 * b.physics_s,
        b.physics_repeats,
        100.0 * b.physics_spread[0],
        100.0 * b.physics_spread[1]
    );
    println!("  rollout           {:>8.1} ms  (where not collected ahead)", 1e3 * b.rollout_s);
    println!("  predictive cost   {:>8.1} ms", 1e3 * b.cost_s);
    println!("  policy step       {:>8.1} ms  (the SVGD steps run beside it ...", 1e3 * b.policy_s);
    println!("  next rollout      {:>8.1} ms  ... and beside this)", 1e3 * b.lookahead_s);
    println!("  SVGD steps        {:>8.1} ms  (on their own thread)", 1e3 * b.discriminator_s);
    print_json(args.json, &b)?;
    Ok(ExitCode::SUCCESS)
}

fn trpo(args: BenchTrpoArgs) -> Result<ExitCode> {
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

fn env(args: BenchEnvArgs) -> Result<ExitCode> {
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
