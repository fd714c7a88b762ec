//! Demonstrations from files no one vouches for: every hostile dataset is refused with
//! `error: …` and exit status 1, with no panic, in under 5 s and under 1 GB, whichever command
//! reads it. The datasets are made by tests/fixtures/make_hostile_demos.py with h5py and numpy,
//! as a user's tools would write them.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// What a run of the zoo binary did: exit status, stderr, wall time and peak resident memory.
struct Measured {
    code: Option<i32>,
    stderr: String,
    took: Duration,
    max_rss_bytes: u64,
}

#[allow(clippy::zombie_processes)] // reaped by wait4, which std does not see
fn run_measured(args: &[&str]) -> Measured {
    let stderr_path =
        std::env::temp_dir().join(format!("zoo-hostile-{}-{}.stderr", std::process::id(), args.join("_").len()));
    let start = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_zoo"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: wait4 on a child this test started; it reaps it and fills `usage`.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as libc::pid_t);
    let took = start.elapsed();
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    let stderr = std::fs::read_to_string(&stderr_path).unwrap();
    let _ = std::fs::remove_file(&stderr_path);
    Measured { code, stderr, took, max_rss_bytes: usage.ru_maxrss as u64 * 1024 }
}

/// Exit 1 with `error: …` naming `expected`, no panic, quickly and in little memory.
fn assert_refused(m: &Measured, expected: &str, what: &str) {
    assert_eq!(m.code, Some(1), "{what}: {}", m.stderr);
    assert!(m.stderr.starts_with("error: "), "{what}: {}", m.stderr);
    assert!(!m.stderr.contains("panicked"), "{what}: {}", m.stderr);
    assert!(m.stderr.contains(expected), "{what}: expected `{expected}` in: {}", m.stderr);
    assert!(m.took < Duration::from_secs(5), "{what}: took {:?}", m.took);
    assert!(m.max_rss_bytes < 1 << 30, "{what}: peaked at {} MB", m.max_rss_bytes >> 20);
}

#[test]
fn hostile_minari_datasets_are_refused_by_convert_and_by_train() {
    let scratch = common::fresh_dir("hostile", "minari");
    std::fs::create_dir_all(&scratch).unwrap();
    let cases = [
        ("scalar-rewards", "episode_0/rewards has shape []; Minari stores it as [T]"),
        ("huge-shape", "episode_0 claims 1000000000 steps, more data than its 4400-byte main_data.hdf5 can hold"),
        ("rewards-2d", "episode_0/rewards has shape [10, 2]"),
        ("nan-observation", "episode_1 has a non-finite observation (NaN) at step 4, element 7"),
        ("inf-action", "episode_0 has a non-finite action (inf) at step 2, element 1"),
    ];
    for (name, expected) in cases {
        let dataset = fixture("hostile-minari").join(name);
        let dataset = dataset.to_str().unwrap();
        let converted = scratch.join(format!("{name}.safetensors"));
        let m = run_measured(&["demos", "convert", dataset, converted.to_str().unwrap()]);
        assert_refused(&m, expected, &format!("convert {name}"));
        assert!(!converted.exists(), "convert {name} wrote its output");

        let out = scratch.join(format!("run-{name}"));
        let m = run_measured(&[
            "train",
            "--demos",
            dataset,
            "--iters",
            "1",
            "--batch",
            "200",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_refused(&m, expected, &format!("train {name}"));
        assert!(!out.exists(), "train {name} left its refused run folder behind");
    }
}

/// The same finite check holds for zoo's own safetensors files and for baselines' `.npz`.
#[test]
fn non_finite_demonstrations_are_refused_in_every_format() {
    let scratch = common::fresh_dir("hostile", "formats");
    std::fs::create_dir_all(&scratch).unwrap();
    let m = run_measured(&[
        "demos",
        "convert",
        fixture("hostile-nan.npz").to_str().unwrap(),
        scratch.join("npz.safetensors").to_str().unwrap(),
        "--env",
        "hopper",
    ]);
    assert_refused(&m, "episode 1 has a non-finite action (NaN) at step 3, element 0", "npz");

    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/experts/hopper-demos.safetensors");
    let demos = zoo::imitation::Demonstrations::load(&shipped).unwrap();
    let first = demos.episode_lengths[0];
    let mut poisoned = demos.clone();
    // Episode 1, step 7, element 4 of its observation.
    poisoned.obs[(first + 7) * poisoned.obs_dim + 4] = f64::NEG_INFINITY;
    let file = scratch.join("inf.safetensors");
    poisoned.save(&file, "test", 0).unwrap();
    let m = run_measured(&[
        "train",
        "--demos",
        file.to_str().unwrap(),
        "--iters",
        "1",
        "--batch",
        "200",
        "--out",
        scratch.join("run").to_str().unwrap(),
    ]);
    assert_refused(&m, "episode 1 has a non-finite observation (-inf) at step 7, element 4", "safetensors");

    // Episode lengths that are not positive whole numbers are refused, not cast.
    for bad in [-1.0, 0.5, f64::NAN, 1e300] {
        let mut ckpt = zoo::checkpoint::Checkpoint::load_as(&shipped, zoo::imitation::demos::FORMAT).unwrap();
        let lengths = &mut ckpt.tensors.get_mut("episode_lengths").unwrap().data;
        lengths[0] = bad;
        let file = scratch.join("lengths.safetensors");
        ckpt.save(&file).unwrap();
        let err = zoo::imitation::Demonstrations::load(&file).unwrap_err();
        assert!(zoo::error_text(&err).contains("episode 0 has length"), "{bad}: {err:#}");
    }
}
