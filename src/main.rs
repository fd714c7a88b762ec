//! The `zoo` command line. Each subcommand is a thin layer over the library.

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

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
    Env(cli::env::EnvCommand),
    /// Train an imitator (BGAIL by default) from expert demonstrations.
    Train(cli::train::TrainArgs),
    /// Train an expert by TRPO on the true reward.
    Expert(cli::expert::ExpertArgs),
    /// Evaluate a checkpoint's policy over N episodes.
    Eval(cli::eval::EvalArgs),
    /// Record demonstrations from a checkpoint's policy.
    Demos(cli::demos::DemosArgs),
    /// Serve the checkpoints of a folder over HTTP (/act, /cost, /models, /healthz).
    Serve(cli::serve::ServeArgs),
    /// Run a grid of tasks × algorithms × seeds into results/ (resumable; one process per core).
    Experiment(cli::experiment::ExperimentArgs),
    /// Table 1, steps to 90% of the expert and learning curves from a results/ folder.
    Report(cli::report::ReportArgs),
    /// A policy's episodes as an animated GIF, drawn by MuJoCo's renderer (needs EGL).
    Render(cli::render::RenderArgs),
    /// An off-policy run's replay buffer as the actions that made it: pack it to carry an
    /// unfinished run to another machine, unpack it there to resume.
    #[command(subcommand)]
    Buffer(cli::buffer::BufferCommand),
    /// Throughput benchmarks, each with its same-run reference.
    #[command(subcommand)]
    Bench(cli::bench::BenchCommand),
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
    // Rust ignores SIGPIPE, so printing into a closed pipe (`zoo env list | head -1`) panics.
    // Commands that print die quietly instead, as Unix tools do; the server, whose clients may
    // hang up mid-reply, keeps the error as an error.
    let serves = matches!(cli.command, Command::Serve(_) | Command::Bench(cli::bench::BenchCommand::Serve(_)));
    if !serves {
        // SAFETY: restores a signal's default action before any thread starts.
        unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    }
    // Trainings and grids stop cleanly on SIGTERM/SIGINT (zoo::run); other commands keep the
    // default action.
    if matches!(cli.command, Command::Train(_) | Command::Expert(_) | Command::Experiment(_)) {
        zoo::run::stop_on_signals();
    }
    match dispatch(cli.command) {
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

fn dispatch(command: Command) -> Result<ExitCode> {
    match command {
        Command::Env(c) => cli::env::run(c),
        Command::Train(a) => cli::train::run(a),
        Command::Expert(a) => cli::expert::run(a),
        Command::Eval(a) => cli::eval::run(a),
        Command::Demos(a) => cli::demos::run(a),
        Command::Serve(a) => cli::serve::run(a),
        Command::Experiment(a) => cli::experiment::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::Render(a) => cli::render::run(a),
        Command::Buffer(c) => cli::buffer::run(c),
        Command::Bench(c) => cli::bench::run(c),
    }
}
