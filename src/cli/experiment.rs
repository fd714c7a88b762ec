//! `zoo experiment`: a resumable grid of tasks × algorithms × seeds.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::shipped;
use zoo::envs;
use zoo::imitation::trainer::Algo;
use zoo::preset::Protocol;

#[derive(Args)]
pub struct ExperimentArgs {
    /// Tasks, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "hopper,walker2d,halfcheetah", alias = "tasks")]
    env: Vec<String>,
    /// Algorithms, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "gail-vanilla,gail,bgail", alias = "algos")]
    algo: Vec<Algo>,
    /// Seeds 0..N.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// The experiment: Figure 2's (each algorithm's own pairs per iteration, for --steps env
    /// steps a run) or Table 1's (50 000 pairs per iteration for every algorithm, for the GAIL
    /// paper's 501 iterations, 1501 on Humanoid).
    #[arg(long, value_enum, default_value_t = Protocol::Figure2)]
    protocol: Protocol,
    /// Env steps per run, under Figure 2's protocol (default 1 500 000).
    #[arg(long, alias = "budget")]
    steps: Option<usize>,
    /// Trajectories of each run's final evaluation.
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Results folder: one subfolder per run, <task>/<algo>-s<seed> (default: results, and
    /// results/table1 for Table 1's protocol).
    #[arg(long, alias = "out")]
    results: Option<PathBuf>,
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

pub fn run(args: ExperimentArgs) -> Result<ExitCode> {
    use zoo::experiment::{Grid, Runner, cell_state};
    if args.protocol == Protocol::Table1 && args.steps.is_some() {
        anyhow::bail!(
            "--protocol table1 fixes each run's length (the GAIL paper's 501 iterations of 50 000 pairs, 1501 on \
             Humanoid); drop --steps"
        );
    }
    if args.protocol == Protocol::Table1
        && let Some(a) = args.algo.iter().find(|a| a.is_off_policy())
    {
        anyhow::bail!(
            "Table 1's protocol is the on-policy algorithms'; run {} under Figure 2's (drop --protocol)",
            a.name()
        );
    }
    let budget = args.steps.unwrap_or(1_500_000);
    let results = args.results.clone().unwrap_or_else(|| match args.protocol {
        Protocol::Figure2 => PathBuf::from("results"),
        Protocol::Table1 => PathBuf::from("results/table1"),
    });
    let tasks = args.env.iter().map(|t| envs::task_by_name(t)).collect::<Result<Vec<_>, _>>()?;
    let grid = Grid::new(tasks, args.algo, (0..args.seeds).collect())?;
    let mut cells = grid.cells();
    if args.list {
        for (i, cell) in cells.iter().enumerate() {
            let iterations = cell.iterations_under(args.protocol, budget);
            let state = cell_state(&cell.dir(&results), iterations);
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
        root: results.clone(),
        protocol: args.protocol,
        budget,
        episodes: args.episodes,
        experts: args.experts.unwrap_or_else(|| shipped("checkpoints/experts")),
        verbose: true,
    };
    runner.run(&cells, args.jobs.unwrap_or(cores))?;
    println!(
        "{} runs in {}; `zoo report --results {}` summarises them",
        cells.len(),
        results.display(),
        results.display()
    );
    Ok(ExitCode::SUCCESS)
}
