//! The README's recipe: a checkpoint loaded with `safetensors.numpy.load_file` gives the same
//! actions with numpy alone as the library (tests/fixtures/act_numpy.py).
//!
//! `make test` provides a Python with numpy and safetensors in ZOO_PYTHON; without it the test
//! uses `python3` if that has both, and otherwise says it skipped.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use zoo::eval::{Actor, load_policy};

fn python() -> Option<String> {
    if let Ok(p) = std::env::var("ZOO_PYTHON") {
        return Some(p);
    }
    let ok = Command::new("python3").args(["-c", "import numpy, safetensors"]).status().is_ok_and(|s| s.success());
    ok.then(|| "python3".to_string())
}

#[test]
fn numpy_recipe_reproduces_the_policy() {
    let Some(python) = python() else {
        println!("skipped: no Python with numpy and safetensors (make test provides one)");
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = root.join("tests/fixtures/act_numpy.py");
    let obs: Vec<Vec<f64>> = (0..6).map(|r| (0..11).map(|j| ((r * 11 + j) as f64 * 0.7).sin()).collect()).collect();
    // The expert (constant log-std) and a BGAIL checkpoint (state-dependent log-std).
    let dir = std::env::temp_dir().join(format!("zoo-interop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let demos =
        zoo::imitation::Demonstrations::load(&root.join("checkpoints/experts/hopper-demos.safetensors")).unwrap();
    let mut config = zoo::preset::preset("Hopper-v5").imitation_config(zoo::imitation::trainer::Algo::Bgail);
    config.batch = 100;
    config.n_envs = 2;
    let mut t = zoo::imitation::trainer::Trainer::new(zoo::envs::task_by_name("hopper").unwrap(), &demos, config, 1, 1)
        .unwrap();
    t.iterate().unwrap();
    let bgail = dir.join("bgail.safetensors");
    t.checkpoint().unwrap().save(&bgail).unwrap();
    for checkpoint in [root.join("checkpoints/experts/hopper.safetensors"), bgail] {
        let mut child = Command::new(&python)
            .arg(&script)
            .arg(&checkpoint)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
        child.stdin.take().unwrap().write_all(serde_json::to_string(&obs).unwrap().as_bytes()).unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let numpy: Vec<Vec<f64>> = serde_json::from_slice(&out.stdout).unwrap();
        let (_, actor, _) = load_policy(&checkpoint).unwrap();
        for (row, got) in obs.iter().zip(&numpy) {
            let expected = actor.act(row, None).unwrap();
            for (a, b) in got.iter().zip(&expected) {
                assert!((a - b).abs() < 1e-9, "{}: numpy {a} vs zoo {b}", checkpoint.display());
            }
        }
    }
}
