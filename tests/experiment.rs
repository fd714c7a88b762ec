//! `zoo experiment` and `zoo report`: the grid's folders, skipping and resuming, `--index`, and
//! the report's tables against hand-computed figures.

mod common;

use common::zoo;

use std::path::{Path, PathBuf};

use zoo::envs::task_by_name;
use zoo::experiment::{Cell, CellState, Runner, cell_state};
use zoo::imitation::Demonstrations;
use zoo::imitation::trainer::{Algo, TrainOptions, train};

fn scratch(name: &str) -> PathBuf {
    common::fresh_dir("experiment", name)
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// metrics.csv without the wall-clock column.
fn metrics_without_wall(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines()
        .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 2).map(|(_, f)| f).collect::<Vec<_>>().join(","))
        .collect()
}

/// Those rows without their last column, `eval_return`: a run that ended (or checkpointed) at a
/// row evaluated there, where a longer straight run did not.
fn without_eval(rows: &[String]) -> Vec<String> {
    rows.iter().map(|r| r.rsplit_once(',').unwrap().0.to_string()).collect()
}

fn eval_json(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("eval.json")).unwrap()
}

/// A grid runner over `root` at `budget` env steps per run, on the shipped experts.
fn runner(root: &Path, budget: usize) -> Runner {
    Runner {
        zoo: PathBuf::from(env!("CARGO_BIN_EXE_zoo")),
        root: root.to_path_buf(),
        protocol: zoo::preset::Protocol::Figure2,
        budget,
        episodes: 2,
        experts: repo("checkpoints/experts"),
        verbose: false,
    }
}

#[test]
fn grid_writes_one_folder_per_cell_and_skips_finished_ones() {
    let out = scratch("grid");
    let o = out.display().to_string();
    let args = ["experiment", "--tasks", "hopper", "--algos", "gail,bgail", "--seeds", "2", "--budget", "2000"];
    let (code, stdout, stderr) = zoo(&[&args[..], &["--episodes", "2", "--out", &o]].concat());
    assert_eq!(code, 0, "{stdout}{stderr}");
    let cells = ["gail-s0", "gail-s1", "bgail-s0", "bgail-s1"];
    for cell in cells {
        let dir = out.join("hopper").join(cell);
        assert_eq!(cell_state(&dir, 2), CellState::Done, "{cell}");
        // Two iterations of 1000 pairs, a header line.
        let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        assert_eq!(metrics.lines().count(), 3, "{metrics}");
        assert!(metrics.lines().last().unwrap().starts_with("2,2000,"), "{metrics}");
        let eval: serde_json::Value = serde_json::from_str(&eval_json(&dir)).unwrap();
        assert_eq!(eval["episodes"], 2);
    }
    let expert: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("hopper/expert.json")).unwrap()).unwrap();
    assert!(expert["mean"].as_f64().unwrap() > 3000.0, "{expert}");
    // Seeds differ.
    assert_ne!(metrics_without_wall(&out.join("hopper/gail-s0")), metrics_without_wall(&out.join("hopper/gail-s1")));

    // A second call finds everything finished and leaves it alone.
    let before = std::fs::read_to_string(out.join("hopper/bgail-s1/metrics.csv")).unwrap();
    let (code, stdout, stderr) = zoo(&[&args[..], &["--episodes", "2", "--out", &o]].concat());
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(stdout.matches("finished earlier, skipped").count(), 4, "{stdout}");
    assert_eq!(std::fs::read_to_string(out.join("hopper/bgail-s1/metrics.csv")).unwrap(), before);

    // --list numbers the cells tasks × algorithms × seeds.
    let (code, stdout, _) = zoo(&[&args[..], &["--list", "--out", &o]].concat());
    assert_eq!(code, 0);
    let listed: Vec<&str> = stdout.lines().collect();
    assert_eq!(listed.len(), 4, "{stdout}");
    assert!(listed[2].trim_start().starts_with("2  hopper bgail s0") && listed[2].ends_with("Done"), "{stdout}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn index_runs_exactly_one_cell() {
    let out = scratch("index");
    let o = out.display().to_string();
    let args = ["experiment", "--tasks", "hopper", "--algos", "gail,bgail", "--seeds", "2", "--budget", "1000"];
    let (code, stdout, stderr) = zoo(&[&args[..], &["--episodes", "1", "--out", &o, "--index", "3"]].concat());
    assert_eq!(code, 0, "{stdout}{stderr}");
    let runs: Vec<String> = std::fs::read_dir(out.join("hopper"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "expert.json")
        .collect();
    assert_eq!(runs, ["bgail-s1"]);
    let (code, _, stderr) = zoo(&[&args[..], &["--out", &o, "--index", "4"]].concat());
    assert_ne!(code, 0);
    assert!(stderr.contains("--index 4 is outside the grid's 4 cells"), "{stderr}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// An interrupted cell resumes, and ends as the uninterrupted one does.
#[test]
fn interrupted_cell_resumes_to_the_uninterrupted_result() {
    let (straight, interrupted) = (scratch("straight"), scratch("interrupted"));
    let task = task_by_name("hopper").unwrap();
    let cell = Cell { task, algo: Algo::Bgail, seed: 5 };
    assert_eq!(runner(&straight, 3000).run_cell(&cell).unwrap(), CellState::Fresh);

    // The first iteration of the same run, as `zoo train` would have left it when killed.
    let demos = Demonstrations::load_for(&repo("checkpoints/experts/hopper-demos.safetensors"), "Hopper-v5").unwrap();
    let mut config = zoo::preset::preset("Hopper-v5").imitation_config(Algo::Bgail);
    config.iterations = cell.iterations(3000);
    let dir = cell.dir(&interrupted);
    let opts = TrainOptions {
        seed: 5,
        out: dir.clone(),
        resume: false,
        overwrite: false,
        demos_source: None,
        workers: 1,
        progress: false,
        stop_after: Some(1),
        extend_to: None,
    };
    train(task, &demos, config, &opts).unwrap();
    assert_eq!(cell_state(&dir, 3), CellState::Started);
    assert_eq!(runner(&interrupted, 3000).run_cell(&cell).unwrap(), CellState::Started);

    let (a, b) = (metrics_without_wall(&cell.dir(&straight)), metrics_without_wall(&dir));
    assert_eq!(a.len(), 4);
    // Row 1 of the interrupted run also holds the evaluation made when it checkpointed.
    assert_eq!(without_eval(&a), without_eval(&b));
    assert_eq!(a[3], b[3]);
    assert_eq!(eval_json(&cell.dir(&straight)), eval_json(&dir));
    std::fs::remove_dir_all(&straight).unwrap();
    std::fs::remove_dir_all(&interrupted).unwrap();
}

/// A finished cell is lengthened when the budget grows, and ends as a run made at that budget
/// from the start does: resumed from its checkpoint, or retrained where the checkpoint is gone.
#[test]
fn finished_cell_lengthens_when_the_budget_grows() {
    let roots = [scratch("long"), scratch("lengthened"), scratch("rebuilt")];
    let cell = Cell { task: task_by_name("hopper").unwrap(), algo: Algo::Gail, seed: 3 };
    assert_eq!(runner(&roots[0], 3000).run_cell(&cell).unwrap(), CellState::Fresh);
    for root in &roots[1..] {
        assert_eq!(runner(root, 2000).run_cell(&cell).unwrap(), CellState::Fresh);
        let dir = cell.dir(root);
        assert_eq!(cell_state(&dir, 2), CellState::Done);
        assert_eq!(cell_state(&dir, 3), CellState::Shorter { trained: 2 });
        // A smaller budget leaves a longer run alone.
        assert_eq!(runner(root, 1000).run_cell(&cell).unwrap(), CellState::Done);
    }
    // As results are shipped: metrics and evaluation, no checkpoints.
    for entry in std::fs::read_dir(cell.dir(&roots[2])).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "safetensors") {
            std::fs::remove_file(path).unwrap();
        }
    }
    let short_eval = eval_json(&cell.dir(&roots[1]));
    let long = metrics_without_wall(&cell.dir(&roots[0]));
    assert_eq!(long.len(), 4);
    for root in &roots[1..] {
        assert_eq!(runner(root, 3000).run_cell(&cell).unwrap(), CellState::Shorter { trained: 2 });
        let dir = cell.dir(root);
        assert_eq!(cell_state(&dir, 3), CellState::Done);
        let lengthened = metrics_without_wall(&dir);
        // Row 2 of the shorter run also holds the evaluation it made when it ended there.
        assert_eq!(without_eval(&lengthened), without_eval(&long));
        assert_eq!(lengthened[3], long[3]);
        assert_eq!(eval_json(&dir), eval_json(&cell.dir(&roots[0])));
    }
    assert_ne!(short_eval, eval_json(&cell.dir(&roots[0])), "the evaluation was redone after lengthening");
    for root in &roots {
        std::fs::remove_dir_all(root).unwrap();
    }
}

#[test]
fn grid_refuses_bad_input() {
    let (code, _, stderr) = zoo(&["experiment", "--tasks", "hoppr", "--list"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("hoppr") && stderr.contains("Hopper-v5"), "{stderr}");
    let (code, _, stderr) = zoo(&["experiment", "--algos", "bc", "--list"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("train bc with `zoo train`"), "{stderr}");
    let empty = scratch("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (code, _, stderr) = zoo(&["report", "--results", &empty.display().to_string()]);
    assert_ne!(code, 0);
    assert!(stderr.contains("holds no results"), "{stderr}");

    // An experts folder without the task's demonstrations: the cell says what is missing and
    // leaves no run behind.
    let experts = empty.join("experts");
    std::fs::create_dir_all(&experts).unwrap();
    std::fs::copy(repo("checkpoints/experts/hopper.safetensors"), experts.join("hopper.safetensors")).unwrap();
    let runner = Runner {
        zoo: PathBuf::from(env!("CARGO_BIN_EXE_zoo")),
        root: empty.join("results"),
        protocol: zoo::preset::Protocol::Figure2,
        budget: 1000,
        episodes: 1,
        experts: experts.clone(),
        verbose: false,
    };
    let cell = Cell { task: task_by_name("hopper").unwrap(), algo: Algo::Gail, seed: 0 };
    let err = format!("{:#}", runner.run_cell(&cell).unwrap_err());
    assert!(err.contains("no demonstrations for Hopper-v5") && err.contains("zoo demos"), "{err}");
    assert!(!cell.dir(&empty.join("results")).exists());
    std::fs::remove_dir_all(&empty).unwrap();
}

/// A results folder written by hand, so every figure of the report is known in advance.
fn write_run(root: &Path, name: &str, curve: &[(u64, f64)], wall_s: f64, eval_mean: Option<f64>) {
    let dir = root.join("hopper").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from(zoo::imitation::trainer::METRICS_HEADER);
    csv.push('\n');
    for (i, (steps, ret)) in curve.iter().enumerate() {
        csv.push_str(&format!(
            "{},{steps},{:.3},0,0,0,0,0,1,0,0,{ret}\n",
            i + 1,
            wall_s * (i + 1) as f64 / curve.len() as f64
        ));
    }
    std::fs::write(dir.join("metrics.csv"), csv).unwrap();
    if let Some(m) = eval_mean {
        std::fs::write(
            dir.join("eval.json"),
            format!(r#"{{"env":"Hopper-v5","episodes":50,"mean":{m},"std":1.5,"min":0,"max":0,"mean_length":1000}}"#),
        )
        .unwrap();
    }
}

#[test]
fn report_tables_match_hand_computed_figures() {
    let root = scratch("report");
    std::fs::create_dir_all(root.join("hopper")).unwrap();
    std::fs::write(
        root.join("hopper/expert.json"),
        r#"{"env":"Hopper-v5","episodes":50,"mean":1000,"std":2,"min":0,"max":0,"mean_length":1000}"#,
    )
    .unwrap();
    // Five BGAIL seeds; 90% of the expert is 900.
    let nan = f64::NAN;
    write_run(&root, "bgail-s0", &[(1000, nan), (2000, 950.0), (3000, 990.0)], 60.0, Some(990.0));
    write_run(&root, "bgail-s1", &[(1000, 100.0), (2000, 200.0), (3000, 300.0)], 60.0, Some(300.0));
    write_run(&root, "bgail-s2", &[(1000, 920.0), (2000, 950.0), (3000, 960.0)], 60.0, Some(960.0));
    write_run(&root, "bgail-s3", &[(1000, 500.0), (2000, 880.0), (3000, 901.0)], 60.0, Some(901.0));
    write_run(&root, "bgail-s4", &[(1000, 850.0), (2000, 800.0), (3000, 899.0)], 60.0, Some(899.0));
    // Tuned GAIL, one seed still running (no eval.json).
    write_run(&root, "gail-s0", &[(1000, 10.0), (2000, 20.0)], 30.0, Some(20.0));
    write_run(&root, "gail-s1", &[(1000, 910.0)], 15.0, None);
    let (code, stdout, stderr) = zoo(&["report", "--results", &root.display().to_string()]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let md = std::fs::read_to_string(root.join("report.md")).unwrap();

    // Evaluated means 990, 300, 960, 901, 899: the 3rd best is seed 3's 901.
    let table1 = md.lines().find(|l| l.starts_with("| Hopper-v5 (11, 3) |")).unwrap_or_else(|| panic!("{md}"));
    let cells: Vec<&str> = table1.split('|').map(str::trim).collect();
    assert_eq!(cells[2], "1000.00 ± 2.00");
    assert_eq!(cells[3], "—", "no vanilla runs");
    assert_eq!(cells[4], "20.00 ± 1.50 (1st of 1: seed 0, 0.02× expert)");
    assert_eq!(cells[5], "901.00 ± 1.50 (3rd of 5: seed 3, 0.90× expert)");

    // Steps to 900: 2k, never, 1k, 3k, never; the 3rd best is 3k.
    let bgail = md.lines().find(|l| l.starts_with("| Hopper-v5 | bgail | 900.0 |")).unwrap_or_else(|| panic!("{md}"));
    assert_eq!(bgail, "| Hopper-v5 | bgail | 900.0 | s0: 2k, s1: > 3k, s2: 1k, s3: 3k, s4: > 3k | 3k | 3 of 5 |");
    // The unfinished GAIL seed is left out of every table, and named.
    let gail = md.lines().find(|l| l.starts_with("| Hopper-v5 | gail | 900.0 |")).unwrap();
    assert_eq!(gail, "| Hopper-v5 | gail | 900.0 | s0: > 2k | not reached | 0 of 1 |");
    assert!(md.contains("Left out, not finished yet: hopper gail s1."), "{md}");

    // Compute: 5 × 60 s of BGAIL, 30 s of GAIL.
    assert!(md.contains("| Hopper-v5 | bgail | 5 | 3k | 1.0 min | 0.08 h |"), "{md}");
    assert!(md.contains("| Hopper-v5 | gail | 1 | 2k | 0.5 min | 0.01 h |"), "{md}");
    assert!(md.contains("| all | | 6 | | | 0.09 h |"), "{md}");

    // The plots: a PNG of one 560×420 panel, and an SVG titled with the task's dimensions.
    let png = std::fs::read(root.join("curves.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let (w, h) =
        (u32::from_be_bytes(png[16..20].try_into().unwrap()), u32::from_be_bytes(png[20..24].try_into().unwrap()));
    assert_eq!((w, h), (560, 420));
    let svg = std::fs::read_to_string(root.join("curves.svg")).unwrap();
    assert!(svg.contains("Hopper-v5 (11, 3)") && svg.contains("bgail") && svg.contains("expert"));
    assert!(md.contains("## Figure 2's protocol") && !md.contains("## Table 1's protocol"), "{md}");

    // Table 1's grid beside it, in table1/: the report gives both, each under its protocol.
    let table1 = root.join("table1");
    std::fs::create_dir_all(table1.join("hopper")).unwrap();
    std::fs::copy(root.join("hopper/expert.json"), table1.join("hopper/expert.json")).unwrap();
    write_run(&table1, "gail-vanilla-s0", &[(50_000, 400.0), (100_000, 700.0)], 90.0, Some(650.0));
    let (code, stdout, stderr) = zoo(&["report", "--results", &root.display().to_string()]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let md = std::fs::read_to_string(root.join("report.md")).unwrap();
    let (figure2, table1_part) = md.split_once("## Table 1's protocol").unwrap_or_else(|| panic!("{md}"));
    assert!(figure2.contains("## Figure 2's protocol") && figure2.contains("901.00 ± 1.50 (3rd of 5"), "{md}");
    assert!(!figure2.contains("650.00"), "{md}");
    assert!(table1_part.contains("| 650.00 ± 1.50 (1st of 1: seed 0, 0.65× expert) |"), "{md}");
    assert!(table1_part.contains("curves-table1.png") && root.join("curves-table1.png").exists());

    // A Figure 2 file that does not read (two lines of `zoo eval`'s stdout, not its JSON line) is
    // an error naming it, even beside Table 1's folder, and the last report stays as it was.
    let bad = root.join("hopper/bgail-s0/eval.json");
    let good = std::fs::read_to_string(&bad).unwrap();
    std::fs::write(&bad, format!("evaluated 50 episodes\n{good}")).unwrap();
    let (code, stdout, stderr) = zoo(&["report", "--results", &root.display().to_string()]);
    assert_ne!(code, 0, "{stdout}{stderr}");
    assert!(stderr.contains("bgail-s0/eval.json"), "{stderr}");
    assert_eq!(std::fs::read_to_string(root.join("report.md")).unwrap(), md);
    std::fs::remove_dir_all(&root).unwrap();
}

/// Table 1's grid runs every column at 50 000 pairs for the GAIL paper's iteration counts, in
/// its own folder, and its length is not a budget to set.
#[test]
fn table1_protocol_lists_the_papers_iteration_counts_in_its_own_folder() {
    let root = scratch("table1-list");
    let results = root.join("results");
    std::fs::create_dir_all(&root).unwrap();
    let (code, stdout, stderr) = zoo(&[
        "experiment",
        "--protocol",
        "table1",
        "--env",
        "hopper,humanoid",
        "--algo",
        "bgail,gail-vanilla",
        "--seeds",
        "1",
        "--results",
        results.to_str().unwrap(),
        "--list",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 4, "{stdout}");
    assert!(lines[0].contains("hopper bgail s0") && lines[0].contains(" 501 iters"), "{stdout}");
    assert!(lines[1].contains("hopper gail-vanilla s0") && lines[1].contains(" 501 iters"), "{stdout}");
    assert!(lines[2].contains("humanoid bgail s0") && lines[2].contains(" 1501 iters"), "{stdout}");
    let (code, _, stderr) = zoo(&["experiment", "--protocol", "table1", "--steps", "1000", "--list"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--protocol table1 fixes each run's length"), "{stderr}");
    // Figure 2's default is unchanged: 1.5 M steps, each algorithm at its own pairs.
    let (code, stdout, _) =
        zoo(&["experiment", "--env", "hopper", "--algo", "bgail,gail-vanilla", "--seeds", "1", "--list"]);
    assert_eq!(code, 0);
    assert!(stdout.contains("1500 iters") && stdout.contains("  30 iters"), "{stdout}");
}
