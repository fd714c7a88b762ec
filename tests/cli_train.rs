//! `zoo train`, `zoo eval` and `zoo demos` from the command line.

mod common;

use common::zoo;

use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    common::fresh_dir("cli-train", name)
}

fn expert() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/experts/hopper.safetensors").display().to_string()
}

#[test]
fn eval_json_has_the_documented_shape() {
    let (code, stdout, stderr) = zoo(&["eval", "--checkpoint", &expert(), "--episodes", "3", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let last = stdout.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v.as_object().unwrap().len(), 7, "{last}");
    // The keys come in the documented order.
    let positions: Vec<usize> = ["env", "episodes", "mean", "std", "min", "max", "mean_length"]
        .iter()
        .map(|k| last.find(&format!("\"{k}\":")).unwrap_or_else(|| panic!("{k} missing: {last}")))
        .collect();
    assert!(positions.windows(2).all(|w| w[0] < w[1]), "{last}");
    assert_eq!(v["env"], "Hopper-v5");
    assert_eq!(v["episodes"], 3);
    // The shipped expert hops to the time limit.
    assert!(v["mean"].as_f64().unwrap() > 3000.0 && v["mean_length"].as_f64().unwrap() == 1000.0, "{last}");
}

#[test]
fn eval_reports_bad_checkpoints_clearly() {
    let dir = scratch("bad-ckpt");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.safetensors");
    std::fs::write(&bad, b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\":").unwrap();
    let (code, _, stderr) = zoo(&["eval", "--checkpoint", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(stderr.contains("truncated or corrupt"), "{stderr}");
    let (code, _, stderr) = zoo(&["eval"]);
    assert_eq!(code, 2, "{stderr}");
}

#[test]
fn train_writes_metrics_and_checkpoints_then_eval_aggregates_runs() {
    let (a, b) = (scratch("run-a"), scratch("run-b"));
    for (dir, seed) in [(&a, "0"), (&b, "1")] {
        let (code, stdout, stderr) = zoo(&[
            "train",
            "--algo",
            "gail",
            "--iters",
            "2",
            "--batch",
            "200",
            "--seed",
            seed,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{stdout}\n{stderr}");
    }
    let metrics = std::fs::read_to_string(a.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    assert_eq!(
        &header[..8],
        ["iteration", "env_steps", "wall_s", "mean_return", "disc_loss", "mean_kl", "entropy", "cost_disagreement"]
    );
    assert_eq!(metrics.lines().count(), 3);
    assert!(a.join("ckpt-2.safetensors").exists() && a.join("last.safetensors").exists());

    let (code, stdout, stderr) =
        zoo(&["eval", "--runs", a.to_str().unwrap(), b.to_str().unwrap(), "--episodes", "2", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 2);
    assert_eq!(v["rank"], 1);
    assert!(stdout.contains("1st best of 2 runs"), "{stdout}");
}

#[test]
fn train_rejects_bad_arguments() {
    let (code, _, stderr) = zoo(&["train", "--env", "cartpole", "--out", "/nonexistent/never-written"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("unknown environment 'cartpole'"), "{stderr}");
    let unused = scratch("refused");
    let unused = unused.to_str().unwrap();
    let (code, _, stderr) = zoo(&["train", "--particles", "0", "--iters", "1", "--out", unused]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--particles must be at least 1"), "{stderr}");
    let (code, _, stderr) = zoo(&["train", "--demos", "/nonexistent/demos.safetensors", "--out", unused]);
    assert_eq!(code, 1);
    assert!(stderr.contains("loading demonstrations"), "{stderr}");
    // Each cause is named once (the checkpoint error already includes its I/O error).
    assert_eq!(stderr.matches("os error 2").count(), 1, "{stderr}");
    // Walker2d with Hopper's demonstrations.
    let hopper_demos = Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/experts/hopper-demos.safetensors");
    let out = scratch("wrong-demos");
    let args = ["train", "--env", "walker2d", "--demos", hopper_demos.to_str().unwrap(), "--iters", "1"];
    let (code, _, stderr) = zoo(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    assert_eq!(code, 1);
    assert!(stderr.contains("demonstrations are of Hopper-v5"), "{stderr}");
    assert!(!out.exists(), "a refused run must not leave its output folder");
}

#[test]
fn demos_round_trip() {
    let out = scratch("demos").join("d.safetensors");
    let (code, stdout, stderr) =
        zoo(&["demos", "--checkpoint", &expert(), "--episodes", "2", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("2 trajectories, 2000 pairs"), "{stdout}");
    let demos = zoo::imitation::Demonstrations::load(&out).unwrap();
    assert_eq!(demos.episode_lengths, vec![1000, 1000]);
    assert_eq!(demos.obs.len(), 2000 * 11);
    assert!(demos.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
    assert!(demos.mean_return() > 3000.0);
}

/// A Hopper "policy" that pushes every joint to its stop, so the hopper falls.
struct Topple;

impl zoo::eval::Actor for Topple {
    fn act(&self, _obs: &[f64], _noise: Option<&mut rand_chacha::ChaCha8Rng>) -> Result<Vec<f64>, String> {
        Ok(vec![1.0, -1.0, 1.0])
    }
}

#[test]
fn complete_only_demos_are_the_unfiltered_recording_without_its_falls() {
    use zoo::imitation::Demonstrations;
    let (task, actor, _) = zoo::model::load_policy(Path::new(&expert())).unwrap();
    // The shipped Hopper expert falls in some episodes under its own noise.
    let all = Demonstrations::record(task, &actor, 8, 500, true, false).unwrap();
    let complete: Vec<usize> = (0..8).filter(|&j| all.episode_lengths[j] == 1000).collect();
    assert!(!complete.is_empty() && complete.len() < 8, "lengths {:?}", all.episode_lengths);
    // Filtering keeps exactly those episodes, in order, pair for pair.
    let kept = Demonstrations::record(task, &actor, complete.len(), 500, true, true).unwrap();
    assert_eq!(kept.episode_lengths, vec![1000; complete.len()]);
    let ranges = all.trajectories();
    let expected_obs: Vec<f64> =
        complete.iter().flat_map(|&j| all.obs[ranges[j].start * 11..ranges[j].end * 11].to_vec()).collect();
    assert_eq!(kept.obs, expected_obs);
    let expected_returns: Vec<f64> = complete.iter().map(|&j| all.episode_returns[j]).collect();
    assert_eq!(kept.episode_returns, expected_returns);

    // A policy that never completes an episode is refused with the reason, not looped on.
    let err = Demonstrations::record(task, &Topple, 2, 0, false, true).unwrap_err().to_string();
    assert!(err.contains("only 0 of 40 episodes") && err.contains("time limit"), "{err}");
}
