//! Every committed Gymnasium trace replays within 1e-6 (absolute) on our envs, with termination
//! and truncation agreeing step for step.

use std::path::{Path, PathBuf};

use zoo::envs::ENV_IDS;
use zoo::envs::trace::{Trace, replay, replay_file};

const TOL: f64 = 1e-6;

fn traces() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/traces");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    paths
}

#[test]
fn every_trace_replays_within_tolerance() {
    let paths = traces();
    assert!(paths.len() >= 20, "expected the committed traces, found {}", paths.len());
    let mut failures = Vec::new();
    for path in &paths {
        let report = replay_file(path).unwrap_or_else(|e| panic!("{e}"));
        let worst = report.fields.iter().map(|f| f.max_abs).fold(0.0, f64::max);
        println!("{}: {} steps, worst deviation {worst:.3e}", path.display(), report.steps);
        if !report.passed(TOL) {
            failures.push(format!("{}\n  {}", path.display(), report.lines(TOL).join("\n  ")));
        }
        // Observations, rewards and termination are never skipped.
        for field in ["obs0", "obs", "reward"] {
            assert!(report.fields.iter().any(|f| f.field == field), "{field} not compared");
        }
        assert!(report.skipped_info_keys.is_empty(), "{}: skipped {:?}", path.display(), report.skipped_info_keys);
    }
    assert!(failures.is_empty(), "traces out of tolerance:\n{}", failures.join("\n"));
}

/// The fixtures exercise what the issue asks for: several seeds per task, contacts for 200+
/// steps, bipeds crossing the healthy bounds, and the time limit.
#[test]
fn traces_cover_every_task_falls_and_the_time_limit() {
    let loaded: Vec<Trace> = traces().iter().map(|p| Trace::load(p).unwrap()).collect();
    for id in ENV_IDS {
        let of_task: Vec<&Trace> = loaded.iter().filter(|t| t.env == id).collect();
        let seeds: std::collections::BTreeSet<i64> = of_task.iter().map(|t| t.seed).collect();
        assert!(seeds.len() >= 3, "{id}: only seeds {seeds:?}");
        let longest = of_task.iter().map(|t| t.actions.len()).max().unwrap();
        assert!(longest >= 200, "{id}: longest trace {longest} steps");
        let terminates = of_task.iter().any(|t| t.terminated.iter().any(|&x| x));
        if id == "HalfCheetah-v5" {
            assert!(!terminates, "HalfCheetah never terminates");
        } else {
            assert!(terminates, "{id}: no trace crosses the healthy bounds");
        }
        if id != "Humanoid-v5" {
            let truncated_at: Vec<usize> = of_task
                .iter()
                .flat_map(|t| t.truncated.iter().enumerate().filter(|(_, x)| **x).map(|(i, _)| i))
                .collect();
            assert_eq!(truncated_at, vec![999], "{id}: truncation must come exactly at the 1000th step");
        }
    }
}

/// Replay can fail: a perturbed observation, reward or termination flag is caught.
#[test]
fn replay_detects_deviations() {
    let path = traces().into_iter().find(|p| p.ends_with("hopper-v5-uniform-seed0.json")).unwrap();
    let clean = Trace::load(&path).unwrap();

    let mut trace = clean.clone();
    trace.obs[50][3] += 2e-6;
    let report = replay(&trace).unwrap();
    assert!(!report.passed(TOL));
    let obs = report.fields.iter().find(|f| f.field == "obs").unwrap();
    assert_eq!(obs.worst_step, Some(50));
    assert!((obs.max_abs - 2e-6).abs() < 1e-9);

    let mut trace = clean.clone();
    trace.rewards[7] -= 1e-3;
    assert!(!replay(&trace).unwrap().passed(TOL));

    let mut trace = clean.clone();
    trace.terminated[3] = !trace.terminated[3];
    let report = replay(&trace).unwrap();
    assert_eq!(report.terminated_mismatches, vec![3]);
    assert!(!report.passed(TOL));

    let mut trace = clean;
    trace.obs0[0] += 1.0;
    assert!(!replay(&trace).unwrap().passed(TOL));
}

/// An info key the env does not report is listed as skipped, not failed.
#[test]
fn unknown_info_keys_are_skipped() {
    let path = traces().into_iter().find(|p| p.ends_with("hopper-v5-uniform-seed0.json")).unwrap();
    let mut trace = Trace::load(&path).unwrap();
    let steps = trace.actions.len();
    trace.info_keys_numeric.insert("not_a_key".into(), vec![zoo::envs::trace::InfoValue::Scalar(1.0); steps]);
    let report = replay(&trace).unwrap();
    assert_eq!(report.skipped_info_keys, vec!["not_a_key".to_string()]);
    assert!(report.passed(TOL));
    assert!(report.lines(TOL).iter().any(|l| l.contains("not_a_key") && l.contains("skipped")));
}
