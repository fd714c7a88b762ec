//! `zoo report`: the median-run table, the steps-to-90%-of-expert table and the learning curves
//! of each protocol's grid (Figure 2's and Table 1's), all from the files a grid leaves behind (`metrics.csv`, `eval.json`, `expert.json`), so they
//! regenerate from a commit without any checkpoint.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::checkpoint::write_atomic;
use crate::envs::{self, Task};
use crate::eval::{median_by_mean, ordinal};

/// The columns of the tables, in the paper's order, then the off-policy ones.
pub const ALGOS: [&str; 5] = ["gail-vanilla", "gail", "bgail", "gail-sac", "bgail-sac"];

/// A 50-trajectory evaluation (`zoo eval --json`).
#[derive(Debug, Clone, Deserialize)]
pub struct EvalSummary {
    pub mean: f64,
    pub std: f64,
    pub episodes: usize,
}

/// One run's record.
#[derive(Debug, Clone)]
pub struct Run {
    pub algo: String,
    pub seed: u64,
    /// (env steps, deterministic return) at each checkpoint: the `eval_return` column.
    pub curve: Vec<(f64, f64)>,
    pub env_steps: f64,
    pub wall_s: f64,
    /// The final evaluation; absent while the run is unfinished.
    pub eval: Option<EvalSummary>,
}

pub struct TaskResults {
    pub task: &'static dyn Task,
    pub expert: Option<EvalSummary>,
    pub runs: Vec<Run>,
}

impl TaskResults {
    /// This algorithm's finished (evaluated) runs, by seed. Unfinished ones are left out of
    /// every table and curve, so a report made while a grid runs compares like with like.
    pub fn runs_of(&self, algo: &str) -> Vec<&Run> {
        let mut runs: Vec<&Run> = self.runs.iter().filter(|r| r.algo == algo && r.eval.is_some()).collect();
        runs.sort_by_key(|r| r.seed);
        runs
    }

    fn algos(&self) -> Vec<&'static str> {
        ALGOS.into_iter().filter(|a| !self.runs_of(a).is_empty()).collect()
    }

    fn unfinished(&self) -> impl Iterator<Item = &Run> {
        self.runs.iter().filter(|r| r.eval.is_none())
    }
}

/// Reads `<root>/<task>/<algo>-s<seed>/` for every task that has a folder.
pub fn load(root: &Path) -> Result<Vec<TaskResults>> {
    let mut results = Vec::new();
    for id in envs::ENV_IDS {
        let task = envs::task_by_name(id)?;
        let dir = root.join(task.spec().name);
        if !dir.is_dir() {
            continue;
        }
        let expert_path = dir.join("expert.json");
        let expert = if expert_path.exists() { Some(read_eval(&expert_path)?) } else { None };
        let mut runs = Vec::new();
        for entry in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
            let path = entry?.path();
            let Some((algo, seed)) = parse_run_name(&path) else { continue };
            let metrics = path.join("metrics.csv");
            if !metrics.exists() {
                continue;
            }
            let Metrics { curve, env_steps, wall_s } = read_metrics(&metrics)?;
            let eval_path = path.join("eval.json");
            let eval = if eval_path.exists() { Some(read_eval(&eval_path)?) } else { None };
            runs.push(Run { algo, seed, curve, env_steps, wall_s, eval });
        }
        results.push(TaskResults { task, expert, runs });
    }
    if results.is_empty() {
        bail!("{} holds no results: run `zoo experiment --results {}` first", root.display(), root.display());
    }
    Ok(results)
}

/// `bgail-s3` → ("bgail", 3); anything else is not a run folder.
fn parse_run_name(path: &Path) -> Option<(String, u64)> {
    if !path.is_dir() {
        return None;
    }
    let name = path.file_name()?.to_str()?;
    let (algo, seed) = name.rsplit_once("-s")?;
    ALGOS.contains(&algo).then_some(())?;
    Some((algo.to_string(), seed.parse().ok()?))
}

fn read_eval(path: &Path) -> Result<EvalSummary> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(text.trim()).with_context(|| format!("{} is not a `zoo eval --json` result", path.display()))
}

/// What the report needs of a `metrics.csv`.
pub struct Metrics {
    /// (env steps, `eval_return`) where it was evaluated.
    pub curve: Vec<(f64, f64)>,
    pub env_steps: f64,
    pub wall_s: f64,
}

pub fn read_metrics(path: &Path) -> Result<Metrics> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let column = |name: &str| {
        header.iter().position(|h| *h == name).with_context(|| format!("{} has no {name} column", path.display()))
    };
    let (steps_col, wall_col, eval_col) = (column("env_steps")?, column("wall_s")?, column("eval_return")?);
    let (mut curve, mut env_steps, mut wall_s) = (Vec::new(), 0.0, 0.0);
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let field = |c: usize| -> Result<f64> {
            let f = fields.get(c).with_context(|| format!("{} line {}: too few fields", path.display(), i + 2))?;
            f.parse().with_context(|| format!("{} line {}: {f:?} is not a number", path.display(), i + 2))
        };
        env_steps = field(steps_col)?;
        wall_s = field(wall_col)?;
        let eval = field(eval_col)?;
        if eval.is_finite() {
            curve.push((env_steps, eval));
        }
    }
    Ok(Metrics { curve, env_steps, wall_s })
}

/// The first env step count at which the curve reaches `target`.
pub fn steps_to(curve: &[(f64, f64)], target: f64) -> Option<f64> {
    curve.iter().find(|(_, r)| *r >= target).map(|(s, _)| *s)
}

fn fmt_steps(steps: f64) -> String {
    if steps >= 1e6 { format!("{:.2}M", steps / 1e6) } else { format!("{:.0}k", steps / 1e3) }
}

/// A task as Table 1 and the plots name it: its id and (obs dim, act dim).
/// Figure 2's panels: per task, each algorithm's mean deterministic return over its seeds.
fn panels(results: &[TaskResults]) -> Vec<super::plot::Panel> {
    results
        .iter()
        .map(|t| super::plot::Panel {
            title: title(t.task),
            expert: expert_mean(t),
            series: ALGOS
                .iter()
                .enumerate()
                .map(|(i, algo)| {
                    let runs = t.runs_of(algo);
                    let curves: Vec<&[(f64, f64)]> = runs.iter().map(|r| r.curve.as_slice()).collect();
                    (*algo, i, super::plot::mean_band(&curves))
                })
                .collect(),
        })
        .collect()
}

pub fn title(task: &dyn Task) -> String {
    let s = task.spec();
    format!("{} ({}, {})", s.id, s.obs_dim, s.act_dim)
}

fn expert_mean(t: &TaskResults) -> Option<f64> {
    t.expert.as_ref().map(|e| e.mean)
}

/// Table 1: each algorithm's median run by mean return (the 3rd best of 5), its mean ± std over
/// the evaluation's trajectories and its ratio to the expert.
pub fn table1(results: &[TaskResults]) -> String {
    let mut md = String::from("| task (obs, act) | expert |");
    let mut rule = String::from("|---|---|");
    for algo in ALGOS {
        let _ = write!(md, " {algo} |");
        rule.push_str("---|");
    }
    let _ = writeln!(md, "\n{rule}");
    for t in results {
        let expert = t.expert.as_ref().map_or("—".into(), |e| format!("{:.2} ± {:.2}", e.mean, e.std));
        let _ = write!(md, "| {} | {expert} |", title(t.task));
        for algo in ALGOS {
            let evaluated: Vec<(&Run, &EvalSummary)> =
                t.runs_of(algo).into_iter().filter_map(|r| r.eval.as_ref().map(|e| (r, e))).collect();
            if evaluated.is_empty() {
                md.push_str(" — |");
                continue;
            }
            let (rank, (run, e)) = median_by_mean(&evaluated, |(_, e)| e.mean);
            let ratio = expert_mean(t).map_or(String::new(), |x| format!(", {:.2}× expert", e.mean / x));
            let _ = write!(
                md,
                " {:.2} ± {:.2} ({} of {}: seed {}{ratio}) |",
                e.mean,
                e.std,
                ordinal(rank),
                evaluated.len(),
                run.seed
            );
        }
        md.push('\n');
    }
    md
}

/// Env steps each run needed for its deterministic return (`eval_return`) to reach
/// `fraction` of the expert's: per seed, and the median run (∞ for one that never did).
pub fn steps_table(results: &[TaskResults], fraction: f64) -> String {
    let mut md =
        String::from("| task | algorithm | target | per seed | median run | reached |\n|---|---|---|---|---|---|\n");
    for t in results {
        let Some(expert) = expert_mean(t) else { continue };
        let target = fraction * expert;
        for algo in t.algos() {
            let runs = t.runs_of(algo);
            let steps: Vec<Option<f64>> = runs.iter().map(|r| steps_to(&r.curve, target)).collect();
            let per_seed: Vec<String> = runs
                .iter()
                .zip(&steps)
                .map(|(r, s)| format!("s{}: {}", r.seed, s.map_or(format!("> {}", fmt_steps(r.env_steps)), fmt_steps)))
                .collect();
            let (_, median) = median_by_mean(&steps, |s| -s.unwrap_or(f64::INFINITY));
            let reached = steps.iter().filter(|s| s.is_some()).count();
            let _ = writeln!(
                md,
                "| {} | {algo} | {target:.1} | {} | {} | {reached} of {} |",
                t.task.spec().id,
                per_seed.join(", "),
                median.map_or("not reached".into(), fmt_steps),
                runs.len()
            );
        }
    }
    md
}

/// What each algorithm's runs cost: env steps per run and wall time in all.
pub fn compute_table(results: &[TaskResults]) -> String {
    let mut md = String::from(
        "| task | algorithm | runs | env steps per run | wall time per run | wall time in all |\n|---|---|---|---|---|---|\n",
    );
    let (mut all_s, mut all_runs) = (0.0, 0);
    for t in results {
        for algo in t.algos() {
            let runs = t.runs_of(algo);
            let wall: f64 = runs.iter().map(|r| r.wall_s).sum();
            let steps = runs.iter().map(|r| r.env_steps).fold(0.0, f64::max);
            let _ = writeln!(
                md,
                "| {} | {algo} | {} | {} | {:.1} min | {:.2} h |",
                t.task.spec().id,
                runs.len(),
                fmt_steps(steps),
                wall / 60.0 / runs.len() as f64,
                wall / 3600.0
            );
            all_s += wall;
            all_runs += runs.len();
        }
    }
    let _ = writeln!(md, "| all | | {all_runs} | | | {:.2} h |", all_s / 3600.0);
    md
}

/// One protocol's part of the report: its median-run table, steps to 90% of the expert, curves
/// and compute, with `curves` (a file name in the report's folder) drawn.
fn protocol_section(heading: &str, about: &str, results: &[TaskResults], curves: &str) -> String {
    let unfinished: Vec<String> = results
        .iter()
        .flat_map(|t| t.unfinished().map(|r| format!("{} {} s{}", t.task.spec().name, r.algo, r.seed)))
        .collect();
    let left_out = if unfinished.is_empty() {
        String::new()
    } else {
        format!("\nLeft out, not finished yet: {}.\n", unfinished.join(", "))
    };
    format!(
        "## {heading}\n\n{about}\n\n\
         ### The median run by mean return, mean ± std over its evaluation trajectories\n\n{}\n\
         ### Env steps to 90% of the expert's return\n\n\
         First checkpoint whose deterministic return (mean of 5 episodes) reaches 90% of the expert's 50-episode mean.\n\n{}\n\
         ### Learning curves\n\n\
         Deterministic return at each checkpoint; the line is the mean over seeds, the band ± one std.\n\n\
         ![learning curves]({curves})\n\n\
         ### Compute\n\n{}{left_out}\n",
        table1(results),
        steps_table(results, 0.9),
        compute_table(results)
    )
}

/// Where Table 1's protocol keeps its cells, inside a results folder.
pub const TABLE1_FOLDER: &str = "table1";

/// Writes `report.md` into `out`, with a part per protocol found under `root`: Figure 2's
/// (`root/<task>/…`) and Table 1's (`root/table1/<task>/…`), and each part's curves as PNG and
/// SVG (`curves.*`, `curves-table1.*`). Returns the paths written.
pub fn write_report(root: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let table1_root = root.join(TABLE1_FOLDER);
    let figure2 = load(root);
    let table1 = if table1_root.is_dir() { Some(load(&table1_root)?) } else { None };
    let mut parts = Vec::new();
    match (&figure2, &table1) {
        (Err(_), None) => return figure2.map(|_| Vec::new()),
        (Ok(results), _) => parts.push((
            "Figure 2's protocol",
            "Each algorithm at its own pairs per iteration (1000; 5000 on Ant and Humanoid; 50 000 for vanilla \
             GAIL) for a budget of env steps: `zoo experiment`.",
            results,
            "curves",
        )),
        _ => {}
    }
    if let Some(results) = &table1 {
        parts.push((
            "Table 1's protocol",
            "Every algorithm at 50 000 pairs per iteration for the GAIL paper's 501 iterations (1501 on Humanoid): \
             `zoo experiment --protocol table1`, in `table1/`.",
            results,
            "curves-table1",
        ));
    }
    let mut md = String::from(
        "# Results\n\nWritten by `zoo report` from the `metrics.csv`, `eval.json` and `expert.json` files under this folder.\n\n",
    );
    let mut written = Vec::new();
    for (heading, about, results, curves) in parts {
        md.push_str(&protocol_section(heading, about, results, &format!("{curves}.png")));
        let (png, svg) = (out.join(format!("{curves}.png")), out.join(format!("{curves}.svg")));
        super::plot::learning_curves(&panels(results), &png, &svg)?;
        written.extend([png, svg]);
    }
    let report = out.join("report.md");
    write_atomic(&report, md.as_bytes()).with_context(|| format!("writing {}", report.display()))?;
    written.insert(0, report);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_to_is_the_first_crossing() {
        let curve = [(25e3, 100.0), (50e3, 3300.0), (75e3, 2000.0), (100e3, 3400.0)];
        assert_eq!(steps_to(&curve, 3212.7), Some(50e3));
        assert_eq!(steps_to(&curve, 3350.0), Some(100e3));
        assert_eq!(steps_to(&curve, 4000.0), None);
    }

    #[test]
    fn run_folders_parse() {
        let dir = std::env::temp_dir().join(format!("zoo-report-names-{}", std::process::id()));
        for name in ["gail-vanilla-s12", "bgail-s0", "bc-s0", "bgail-sx", "notes"] {
            std::fs::create_dir_all(dir.join(name)).unwrap();
        }
        assert_eq!(parse_run_name(&dir.join("gail-vanilla-s12")), Some(("gail-vanilla".into(), 12)));
        assert_eq!(parse_run_name(&dir.join("bgail-s0")), Some(("bgail".into(), 0)));
        for name in ["bc-s0", "bgail-sx", "notes", "missing-s1"] {
            assert_eq!(parse_run_name(&dir.join(name)), None, "{name}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
