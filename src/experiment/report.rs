//! `zoo report`: the median-run table, the steps-to-90%-of-expert table and the learning curves
//! of each protocol's grid (Figure 2's and Table 1's) and of the off-policy runs, all from the
//! files a grid leaves behind (`metrics.csv`, `eval.json`, `expert.json`), so they regenerate
//! from a commit without any checkpoint.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::checkpoint::write_atomic;
use crate::envs::{self, Task};
use crate::eval::{median_by_mean, ordinal};

/// Every algorithm a run folder can hold, in the paper's order, then the off-policy ones. A
/// curve's colour is its algorithm's place here, the same in every figure.
pub const ALGOS: [&str; 5] = ["gail-vanilla", "gail", "bgail", "gail-sac", "bgail-sac"];
/// The paper's columns, which both of its protocols compare.
pub const ON_POLICY: [&str; 3] = ["gail-vanilla", "gail", "bgail"];
/// The off-policy columns.
pub const OFF_POLICY: [&str; 2] = ["gail-sac", "bgail-sac"];
/// What the off-policy runs are measured against: themselves and Figure 2's tuned GAIL and BGAIL.
const OFF_POLICY_AGAINST: [&str; 4] = ["gail", "bgail", "gail-sac", "bgail-sac"];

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

    /// Those of `algos` with a finished run here.
    fn algos_run(&self, algos: &[&'static str]) -> Vec<&'static str> {
        algos.iter().copied().filter(|a| !self.runs_of(a).is_empty()).collect()
    }

    fn unfinished<'a>(&'a self, algos: &'a [&'static str]) -> impl Iterator<Item = &'a Run> {
        self.runs.iter().filter(|r| r.eval.is_none() && algos.contains(&r.algo.as_str()))
    }

    /// The most env steps of any finished run of `algos`: their budget on this task.
    fn budget(&self, algos: &[&'static str]) -> Option<f64> {
        algos.iter().flat_map(|a| self.runs_of(a)).map(|r| r.env_steps).reduce(f64::max)
    }
}

/// Reads `<root>/<task>/<algo>-s<seed>/` for every task that has a folder. Any file there that
/// does not read is an error naming it, so that no protocol's part of a report goes missing
/// without a word.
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

/// The panels of a part's figure: per task, each of `algos`' mean deterministic return over
/// its seeds; with `cut_at_budget_of`, only up to those algorithms' budget on the task.
fn panels(
    results: &[&TaskResults],
    algos: &[&'static str],
    cut_at_budget_of: Option<&[&'static str]>,
) -> Vec<super::plot::Panel> {
    results
        .iter()
        .map(|t| {
            let limit = cut_at_budget_of.and_then(|a| t.budget(a)).unwrap_or(f64::INFINITY);
            super::plot::Panel {
                title: title(t.task),
                expert: expert_mean(t),
                series: algos
                    .iter()
                    .map(|algo| {
                        let curves: Vec<Vec<(f64, f64)>> = t
                            .runs_of(algo)
                            .iter()
                            .map(|r| r.curve.iter().copied().take_while(|(s, _)| *s <= limit).collect())
                            .collect();
                        let curves: Vec<&[(f64, f64)]> = curves.iter().map(Vec::as_slice).collect();
                        let colour = ALGOS.iter().position(|a| a == algo).unwrap_or_default();
                        (*algo, colour, super::plot::mean_band(&curves))
                    })
                    .collect(),
            }
        })
        .collect()
}

/// A task as the tables and the plots name it: its id and (obs dim, act dim).
pub fn title(task: &dyn Task) -> String {
    let s = task.spec();
    format!("{} ({}, {})", s.id, s.obs_dim, s.act_dim)
}

fn expert_mean(t: &TaskResults) -> Option<f64> {
    t.expert.as_ref().map(|e| e.mean)
}

/// Table 1: each of `algos`' median run by mean return (the 3rd best of 5), its mean ± std over
/// the evaluation's trajectories and its ratio to the expert.
pub fn table1(results: &[&TaskResults], algos: &[&'static str]) -> String {
    let mut md = String::from("| task (obs, act) | expert |");
    let mut rule = String::from("|---|---|");
    for algo in algos {
        let _ = write!(md, " {algo} |");
        rule.push_str("---|");
    }
    let _ = writeln!(md, "\n{rule}");
    for t in results {
        let expert = t.expert.as_ref().map_or("—".into(), |e| format!("{:.2} ± {:.2}", e.mean, e.std));
        let _ = write!(md, "| {} | {expert} |", title(t.task));
        for algo in algos {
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
pub fn steps_table(results: &[&TaskResults], algos: &[&'static str], fraction: f64) -> String {
    let mut md =
        String::from("| task | algorithm | target | per seed | median run | reached |\n|---|---|---|---|---|---|\n");
    for t in results {
        let Some(expert) = expert_mean(t) else { continue };
        let target = fraction * expert;
        for algo in t.algos_run(algos) {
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

/// What each of `algos`' runs cost: env steps per run and wall time in all.
pub fn compute_table(results: &[&TaskResults], algos: &[&'static str]) -> String {
    let mut md = String::from(
        "| task | algorithm | runs | env steps per run | wall time per run | wall time in all |\n|---|---|---|---|---|---|\n",
    );
    let (mut all_s, mut all_runs) = (0.0, 0);
    for t in results {
        for algo in t.algos_run(algos) {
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

/// One part of the report: a protocol's grid, or the off-policy runs against Figure 2's.
struct Part<'a> {
    heading: &'static str,
    about: &'static str,
    results: Vec<&'a TaskResults>,
    /// The tasks whose unfinished runs it names: its own, and a task whose runs of its
    /// `columns` have none finished yet (the off-policy part leaves such a task out of its tables).
    pending: Vec<&'a TaskResults>,
    /// The algorithms of its median-run and compute tables.
    columns: &'static [&'static str],
    /// Those of its steps-to-90% table and its curves.
    compared: &'static [&'static str],
    /// Its figure's file name, without the extension, in the report's folder.
    curves: &'static str,
    /// Whether each panel stops at its `columns`' budget, so that runs with longer budgets
    /// share the axis of the shorter ones.
    clipped: bool,
}

impl Part<'_> {
    fn markdown(&self) -> String {
        let unfinished: Vec<String> = self
            .pending
            .iter()
            .flat_map(|t| t.unfinished(self.columns).map(|r| format!("{} {} s{}", t.task.spec().name, r.algo, r.seed)))
            .collect();
        let left_out = if unfinished.is_empty() {
            String::new()
        } else {
            format!("\nLeft out, not finished yet: {}.\n", unfinished.join(", "))
        };
        format!(
            "## {}\n\n{}\n\n\
             ### The median run by mean return, mean ± std over its evaluation trajectories\n\n{}\n\
             ### Env steps to 90% of the expert's return\n\n\
             First checkpoint whose deterministic return (mean of 5 episodes) reaches 90% of the expert's 50-episode mean.\n\n{}\n\
             ### Learning curves\n\n\
             Deterministic return at each checkpoint; the line is the mean over seeds, the band ± one std.\n\n\
             ![learning curves]({}.png)\n\n\
             ### Compute\n\n{}{left_out}\n",
            self.heading,
            self.about,
            table1(&self.results, self.columns),
            steps_table(&self.results, self.compared, 0.9),
            self.curves,
            compute_table(&self.results, self.columns)
        )
    }

    fn panels(&self) -> Vec<super::plot::Panel> {
        panels(&self.results, self.compared, self.clipped.then_some(self.columns))
    }
}

/// Where Table 1's protocol keeps its cells, inside a results folder.
pub const TABLE1_FOLDER: &str = "table1";

/// Writes `report.md` into `out`, with a part per protocol found under `root`: Figure 2's
/// (`root/<task>/…`), Table 1's (`root/table1/<task>/…`), and the off-policy runs (beside
/// Figure 2's, in `root/<task>/`) against Figure 2's tuned GAIL and BGAIL. Each part's curves go
/// in PNG and SVG (`curves.*`, `curves-table1.*`, `curves-offpolicy.*`). Returns the paths written.
pub fn write_report(root: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let table1_root = root.join(TABLE1_FOLDER);
    let figure2 = load(root)?;
    let table1 = if table1_root.is_dir() { load(&table1_root)? } else { Vec::new() };
    if figure2.is_empty() && table1.is_empty() {
        bail!("{} holds no results: run `zoo experiment --results {}` first", root.display(), root.display());
    }
    let mut parts = Vec::new();
    if !figure2.is_empty() {
        parts.push(Part {
            heading: "Figure 2's protocol",
            about: "Each algorithm at its own pairs per iteration (1000; 5000 on Ant and Humanoid; 50 000 for vanilla \
                    GAIL) for a budget of env steps: `zoo experiment`.",
            results: figure2.iter().collect(),
            pending: figure2.iter().collect(),
            columns: &ON_POLICY,
            compared: &ON_POLICY,
            curves: "curves",
            clipped: false,
        });
    }
    if !table1.is_empty() {
        parts.push(Part {
            heading: "Table 1's protocol",
            about: "Every algorithm at 50 000 pairs per iteration for the GAIL paper's 501 iterations (1501 on \
                    Humanoid): `zoo experiment --protocol table1`, in `table1/`.",
            results: table1.iter().collect(),
            pending: table1.iter().collect(),
            columns: &ON_POLICY,
            compared: &ON_POLICY,
            curves: "curves-table1",
            clipped: false,
        });
    }
    parts.extend(offpolicy_part(&figure2));
    let mut md = String::from(
        "# Results\n\nWritten by `zoo report` from the `metrics.csv`, `eval.json` and `expert.json` files under this folder.\n\n",
    );
    let mut written = Vec::new();
    for part in &parts {
        md.push_str(&part.markdown());
        let (png, svg) = (out.join(format!("{}.png", part.curves)), out.join(format!("{}.svg", part.curves)));
        super::plot::learning_curves(&part.panels(), &png, &svg)?;
        written.extend([png, svg]);
    }
    let report = out.join("report.md");
    write_atomic(&report, md.as_bytes()).with_context(|| format!("writing {}", report.display()))?;
    written.insert(0, report);
    Ok(written)
}

/// The off-policy runs (in Figure 2's folders) against Figure 2's tuned GAIL and BGAIL, up to
/// each task's off-policy budget: the tasks with a finished off-policy run, if any.
fn offpolicy_part(figure2: &[TaskResults]) -> Option<Part<'_>> {
    let with_runs: Vec<&TaskResults> = figure2.iter().filter(|t| t.budget(&OFF_POLICY).is_some()).collect();
    (!with_runs.is_empty()).then(|| Part {
        heading: "Off-policy BGAIL",
        about: "SAC generators on the particles' predictive reward (`bgail-sac`, K = 5; `gail-sac`, K = 1) \
                    for a budget of env steps: `zoo experiment --algo bgail-sac,gail-sac`. Figure 2's tuned GAIL \
                    and BGAIL are beside them in the steps table, and in the curves up to the off-policy budget.",
        results: with_runs,
        pending: figure2.iter().collect(),
        columns: &OFF_POLICY,
        compared: &OFF_POLICY_AGAINST,
        curves: "curves-offpolicy",
        clipped: true,
    })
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

    #[test]
    fn the_offpolicy_part_sets_figure_2_beside_its_runs_up_to_its_budget() {
        let evaluated = |mean: f64| Some(EvalSummary { mean, std: 0.0, episodes: 50 });
        let run = |algo: &str, curve: Vec<(f64, f64)>| Run {
            algo: algo.into(),
            seed: 0,
            env_steps: curve.last().unwrap().0,
            curve,
            wall_s: 60.0,
            eval: evaluated(1.0),
        };
        let hopper = TaskResults {
            task: envs::task_by_name("hopper").unwrap(),
            expert: evaluated(1000.0),
            runs: vec![
                run("bgail", vec![(100e3, 500.0), (200e3, 950.0), (400e3, 1000.0)]),
                run("bgail-sac", vec![(100e3, 920.0), (300e3, 990.0)]),
                run("gail-vanilla", vec![(300e3, 10.0)]),
            ],
        };
        assert_eq!(hopper.budget(&OFF_POLICY), Some(300e3));
        assert_eq!(hopper.budget(&["gail"]), None);

        let panels = panels(&[&hopper], &OFF_POLICY_AGAINST, Some(&OFF_POLICY));
        assert_eq!(
            panels[0].series,
            vec![
                ("gail", 1, vec![]),
                // Cut at the off-policy budget, and coloured as in Figure 2's plot.
                ("bgail", 2, vec![(100e3, 500.0, 0.0), (200e3, 950.0, 0.0)]),
                ("gail-sac", 3, vec![]),
                ("bgail-sac", 4, vec![(100e3, 920.0, 0.0), (300e3, 990.0, 0.0)]),
            ]
        );

        let steps = steps_table(&[&hopper], &OFF_POLICY_AGAINST, 0.9);
        assert!(steps.contains("| Hopper-v5 | bgail | 900.0 | s0: 200k | 200k | 1 of 1 |"), "{steps}");
        assert!(steps.contains("| Hopper-v5 | bgail-sac | 900.0 | s0: 100k | 100k | 1 of 1 |"), "{steps}");
        assert!(!steps.contains("gail-vanilla"), "{steps}");
        let medians = table1(&[&hopper], &OFF_POLICY);
        assert!(medians.starts_with("| task (obs, act) | expert | gail-sac | bgail-sac |"), "{medians}");

        // A task whose off-policy runs are all unfinished is out of the tables, but named.
        let unfinished = Run { eval: None, ..run("gail-sac", vec![(50e3, 400.0)]) };
        let cheetah = TaskResults {
            task: envs::task_by_name("halfcheetah").unwrap(),
            expert: evaluated(1000.0),
            runs: vec![unfinished, run("bgail", vec![(100e3, 500.0)])],
        };
        let results = [hopper, cheetah];
        let part = offpolicy_part(&results).unwrap();
        assert_eq!(part.results.len(), 1);
        let md = part.markdown();
        assert!(md.contains("Left out, not finished yet: halfcheetah gail-sac s0."), "{md}");
        assert!(!md.contains("| HalfCheetah-v5"), "{md}");
        assert!(offpolicy_part(&results[1..]).is_none());
    }
}
