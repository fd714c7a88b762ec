//! `zoo experiment`: the paper's grid of tasks × algorithms × seeds, and `zoo report` over its
//! results ([`report`], [`plot`]).
//!
//! Each grid cell is one `zoo train` run in its own folder, `<root>/<task>/<algo>-s<seed>/`,
//! followed by its 50-trajectory `zoo eval` into `eval.json`. The cells run as child processes
//! of this binary, one per core, each with one env worker, so a run is the same whether it was
//! started by the grid, by hand, or by a cluster's job array (`--index`). A cell with an
//! `eval.json` is finished and skipped; one with a `last.safetensors` resumes exactly. A finished
//! cell trained for fewer iterations than a larger `--budget` asks is lengthened (resumed past its
//! end, or retrained where its checkpoint is gone, which ends the same) and evaluated again.

pub mod plot;
pub mod report;

use std::collections::VecDeque;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::checkpoint::write_atomic;
use crate::envs::Task;
use crate::imitation::trainer::Algo;
use crate::preset::Protocol;
use crate::run::RunError;

/// One run of the grid.
#[derive(Clone, Copy)]
pub struct Cell {
    pub task: &'static dyn Task,
    pub algo: Algo,
    pub seed: u64,
}

impl Cell {
    pub fn dir(&self, root: &Path) -> PathBuf {
        root.join(self.task.spec().name).join(format!("{}-s{}", self.algo.name(), self.seed))
    }

    /// Iterations that spend `budget` env steps at the algorithm's pairs per iteration
    /// (Figure 2's protocol).
    pub fn iterations(&self, budget: usize) -> usize {
        self.iterations_under(Protocol::Figure2, budget)
    }

    /// The cell's length under `protocol`: Figure 2's spends `budget` env steps; Table 1's is
    /// the GAIL paper's iteration count, whatever the budget.
    pub fn iterations_under(&self, protocol: Protocol, budget: usize) -> usize {
        let preset = crate::preset::preset(self.task.spec().id);
        if self.algo.is_off_policy() {
            return budget.div_ceil(preset.offpolicy_config(self.algo).steps_per_iteration).max(1);
        }
        let config = preset.protocol_config(self.algo, protocol);
        match protocol {
            Protocol::Figure2 => budget.div_ceil(config.batch).max(1),
            Protocol::Table1 => config.iterations,
        }
    }

    pub fn label(&self) -> String {
        format!("{} {} s{}", self.task.spec().name, self.algo.name(), self.seed)
    }
}

/// Tasks × algorithms × seeds, in that nesting order (which `--index` counts in).
pub struct Grid {
    pub tasks: Vec<&'static dyn Task>,
    pub algos: Vec<Algo>,
    pub seeds: Vec<u64>,
}

impl Grid {
    pub fn new(tasks: Vec<&'static dyn Task>, algos: Vec<Algo>, seeds: Vec<u64>) -> Result<Self> {
        if let Some(bc) = algos.iter().find(|a| matches!(a, Algo::Bc | Algo::ExpertSac)) {
            bail!(
                "the grid runs the adversarial algorithms (bgail, gail, gail-vanilla, bgail-sac, gail-sac); train {} \
                 with `zoo train`",
                bc.name()
            );
        }
        if tasks.is_empty() || algos.is_empty() || seeds.is_empty() {
            bail!("the grid is empty: give at least one task, one algorithm and one seed");
        }
        Ok(Self { tasks, algos, seeds })
    }

    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for &task in &self.tasks {
            for &algo in &self.algos {
                for &seed in &self.seeds {
                    cells.push(Cell { task, algo, seed });
                }
            }
        }
        cells
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellState {
    /// Trained to (at least) the budget and evaluated: `eval.json` is there.
    Done,
    /// Trained and evaluated, but for fewer iterations than the budget now asks: it is lengthened.
    Shorter {
        trained: usize,
    },
    /// Started: it resumes from `last.safetensors`.
    Started,
    Fresh,
}

impl std::fmt::Display for CellState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CellState::Done => write!(f, "Done"),
            CellState::Shorter { trained } => write!(f, "Shorter (trained {trained} iters)"),
            CellState::Started => write!(f, "Started"),
            CellState::Fresh => write!(f, "Fresh"),
        }
    }
}

/// The state of the cell in `dir` for a run of `iterations` iterations.
pub fn cell_state(dir: &Path, iterations: usize) -> CellState {
    let evaluated = std::fs::read_to_string(dir.join("eval.json"))
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .is_some_and(|v| v["mean"].is_number());
    if evaluated {
        match trained_iterations(&dir.join("metrics.csv")) {
            Some(trained) if trained < iterations => CellState::Shorter { trained },
            _ => CellState::Done,
        }
    } else if dir.join("last.safetensors").exists() {
        CellState::Started
    } else {
        CellState::Fresh
    }
}

/// The iteration of a `metrics.csv`'s last row: how far the run was trained.
fn trained_iterations(metrics: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(metrics).ok()?;
    text.lines().skip(1).last()?.split(',').next()?.parse().ok()
}

/// How the grid's cells are run.
pub struct Runner {
    /// The `zoo` binary the cells run (this one, from the command line).
    pub zoo: PathBuf,
    pub root: PathBuf,
    /// The experiment the cells belong to.
    pub protocol: Protocol,
    /// Env steps per run (Figure 2's protocol; Table 1's fixes its iterations).
    pub budget: usize,
    /// Trajectories of each run's final evaluation (and the expert's).
    pub episodes: usize,
    /// Where the experts are (`<task>.safetensors`, whose evaluation is each task's reference)
    /// and the demonstrations every run of the task imitates (`<task>-demos.safetensors`).
    pub experts: PathBuf,
    /// Print progress lines.
    pub verbose: bool,
}

impl Runner {
    /// Trains and evaluates one cell, or finishes what an earlier, interrupted call started.
    /// The number of iterations a cell runs for.
    pub fn iterations(&self, cell: &Cell) -> usize {
        cell.iterations_under(self.protocol, self.budget)
    }

    pub fn run_cell(&self, cell: &Cell) -> Result<CellState> {
        let dir = cell.dir(&self.root);
        let iterations = self.iterations(cell);
        let before = cell_state(&dir, iterations);
        if before == CellState::Done {
            return Ok(before);
        }
        let demos = self.experts.join(format!("{}-demos.safetensors", cell.task.spec().name));
        if !demos.exists() {
            bail!("no demonstrations for {} at {}: record them with `zoo demos`", cell.task.spec().id, demos.display());
        }
        let demos = demos.display().to_string();
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        // A cell another process is training is left as it is, log and all. (Its `zoo train`
        // takes the lock itself; this only keeps a busy cell's folder untouched.)
        drop(crate::run::RunLock::acquire(&dir)?);
        let iters = iterations.to_string();
        let seed = cell.seed.to_string();
        let out = dir.display().to_string();
        let mut args = vec![
            "train",
            "--env",
            cell.task.spec().name,
            "--algo",
            cell.algo.name(),
            "--seed",
            &seed,
            "--iters",
            &iters,
            "--workers",
            "1",
            "--out",
            &out,
            "--demos",
            &demos,
        ];
        if !cell.algo.is_off_policy() {
            args.extend(["--protocol", self.protocol.name()]);
        }
        // `--resume --iters N` also carries a finished run on to N iterations. Without a checkpoint
        // (results copied without them, or a run killed before its first one) the run is
        // retrained from its seed, which ends the same.
        args.push(if dir.join("last.safetensors").exists() { "--resume" } else { "--overwrite" });
        let log = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("train.log"))?;
        let mut child = crate::run::run_child(&self.zoo)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting {}", self.zoo.display()))?;
        let status = crate::run::wait_passing_stop(&mut child)?;
        let stopped = |signal: i32| RunError::Stopped {
            signal,
            iteration: trained_iterations(&dir.join("metrics.csv")).unwrap_or(0),
        };
        match (status.code(), status.signal()) {
            (Some(0), _) => {}
            (Some(c), _) if c == i32::from(crate::run::EXIT_BUSY) => {
                return Err(RunError::Busy { dir: dir.display().to_string(), holder: None }.into());
            }
            (Some(c), _) if c > 128 => return Err(stopped(c - 128).into()),
            // Killed by the stop signal before it could stop cleanly (while loading, say): it
            // had nothing to save, and the cell resumes as it stands.
            (None, Some(signal)) if crate::run::stop_requested().is_some() => return Err(stopped(signal).into()),
            _ => bail!("{}: training failed ({status}); see {}", cell.label(), dir.join("train.log").display()),
        }
        self.evaluate(&dir.join("last.safetensors"), &dir.join("eval.json"))?;
        Ok(before)
    }

    /// Evaluates each task's expert once, into `<root>/<task>/expert.json`.
    pub fn evaluate_expert(&self, task: &'static dyn Task) -> Result<()> {
        let out = self.root.join(task.spec().name).join("expert.json");
        if out.exists() {
            return Ok(());
        }
        let ckpt = self.experts.join(format!("{}.safetensors", task.spec().name));
        if !ckpt.exists() {
            bail!(
                "no expert for {} at {}: train one with `zoo expert --env {}`, or pass --experts DIR",
                task.spec().id,
                ckpt.display(),
                task.spec().name
            );
        }
        self.evaluate(&ckpt, &out)
    }

    /// `zoo eval --json` of a checkpoint, its JSON line written atomically to `out`. A stop
    /// request is passed on to it, and ends the evaluation as a stop (the cell's checkpoint is
    /// written, so running the grid again evaluates it), not as a failure.
    fn evaluate(&self, checkpoint: &Path, out: &Path) -> Result<()> {
        let episodes = self.episodes.to_string();
        let ckpt = checkpoint.display().to_string();
        let mut command = crate::run::run_child(&self.zoo);
        command.args(["eval", "--checkpoint", &ckpt, "--episodes", &episodes, "--workers", "1", "--json"]);
        let output = crate::run::output_passing_stop(command.stdin(Stdio::null()))
            .with_context(|| format!("starting {}", self.zoo.display()))?;
        if let Some(signal) = crate::run::stop_requested() {
            let iteration = trained_iterations(&checkpoint.with_file_name("metrics.csv")).unwrap_or(0);
            return Err(RunError::Stopped { signal, iteration }.into());
        }
        let stdout = String::from_utf8_lossy(&output.stdout);
        let line = stdout.lines().last().unwrap_or_default();
        if !output.status.success() || serde_json::from_str::<serde_json::Value>(line).is_err() {
            bail!("evaluating {ckpt} failed ({}): {}", output.status, String::from_utf8_lossy(&output.stderr).trim());
        }
        write_atomic(out, format!("{line}\n").as_bytes()).with_context(|| format!("writing {}", out.display()))
    }

    /// Runs `cells` on `jobs` parallel processes; a failed cell does not stop the others.
    pub fn run(&self, cells: &[Cell], jobs: usize) -> Result<()> {
        let mut tasks: Vec<&'static dyn Task> = Vec::new();
        for cell in cells {
            if !tasks.iter().any(|t| t.spec().id == cell.task.spec().id) {
                tasks.push(cell.task);
            }
        }
        for task in tasks {
            {
                let _section = crate::run::clean_stop_section();
                match self.evaluate_expert(task) {
                    Err(e) if matches!(e.downcast_ref(), Some(RunError::Stopped { .. })) => {
                        let signal = crate::run::stop_requested().unwrap_or(libc::SIGTERM);
                        return Err(RunError::GridStopped { signal, stopped: 0 }.into());
                    }
                    other => other?,
                }
            }
            // Demonstrations shipped as a recipe are rebuilt once, before any cell needs them
            // (outside the clean-stop section: a stop signal ends the rebuild at once).
            let demos = self.experts.join(format!("{}-demos.safetensors", task.spec().name));
            crate::imitation::recipe::rebuild_if_missing(&demos)?;
        }
        let _section = crate::run::clean_stop_section();
        let queue = Mutex::new(cells.iter().enumerate().collect::<VecDeque<_>>());
        // `stopped`: the signal that stopped each cell stopped with its checkpoint written.
        let (failures, busy, stopped) = (Mutex::new(Vec::new()), Mutex::new(Vec::new()), Mutex::new(Vec::new()));
        let unsupported: Mutex<Option<anyhow::Error>> = Mutex::new(None);
        let start = Instant::now();
        std::thread::scope(|s| {
            for _ in 0..jobs.clamp(1, cells.len().max(1)) {
                s.spawn(|| {
                    loop {
                        if crate::run::stop_requested().is_some() || unsupported.lock().unwrap().is_some() {
                            break;
                        }
                        let Some((i, cell)) = queue.lock().unwrap().pop_front() else { break };
                        let t = Instant::now();
                        let result = self.run_cell(cell);
                        let status = match &result {
                            Ok(CellState::Done) => "finished earlier, skipped".to_string(),
                            Ok(CellState::Shorter { trained }) => format!(
                                "lengthened from {trained} to {} iterations in {:.0} s",
                                self.iterations(cell),
                                t.elapsed().as_secs_f64()
                            ),
                            Ok(CellState::Started) => {
                                format!("resumed and finished in {:.0} s", t.elapsed().as_secs_f64())
                            }
                            Ok(CellState::Fresh) => format!("finished in {:.0} s", t.elapsed().as_secs_f64()),
                            Err(e) => match e.downcast_ref::<RunError>() {
                                Some(RunError::Busy { .. }) => "busy: another process is training it".to_string(),
                                Some(RunError::Stopped { iteration, .. }) => {
                                    format!("stopped at iteration {iteration}, resumable")
                                }
                                _ => format!("FAILED: {}", crate::error_text(e)),
                            },
                        };
                        if self.verbose {
                            println!(
                                "[{}/{}] {} ({:.0} s elapsed): {status}",
                                i + 1,
                                cells.len(),
                                cell.label(),
                                start.elapsed().as_secs_f64()
                            );
                        }
                        if let Err(e) = result {
                            match e.downcast_ref::<RunError>() {
                                // Every cell would fail alike: the grid stops with the reason.
                                Some(RunError::LockUnsupported { .. }) => *unsupported.lock().unwrap() = Some(e),
                                Some(RunError::Busy { .. }) => busy.lock().unwrap().push(cell.label()),
                                Some(RunError::Stopped { signal, .. }) => stopped.lock().unwrap().push(*signal),
                                _ => failures.lock().unwrap().push(format!(
                                    "{}: {}",
                                    cell.label(),
                                    crate::error_text(&e)
                                )),
                            }
                        }
                    }
                });
            }
        });
        if let Some(e) = unsupported.into_inner().unwrap() {
            return Err(e);
        }
        let failures = failures.into_inner().unwrap();
        if !failures.is_empty() {
            bail!("{} of {} runs failed:\n  {}", failures.len(), cells.len(), failures.join("\n  "));
        }
        // A cell stopped by a signal to it alone is unfinished too: the grid does not end as done.
        let stopped = stopped.into_inner().unwrap();
        if let Some(signal) = crate::run::stop_requested().or(stopped.first().copied()) {
            return Err(RunError::GridStopped { signal, stopped: stopped.len() }.into());
        }
        let busy = busy.into_inner().unwrap();
        if !busy.is_empty() {
            let dirs = busy.join(", ");
            return Err(RunError::Busy { dir: format!("{} run folder(s) ({dirs})", busy.len()), holder: None }.into());
        }
        Ok(())
    }
}
