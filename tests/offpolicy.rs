//! The off-policy loop (SAC on the particles' predictive reward): a run killed after a
//! checkpoint, with transitions and rows written past it, resumes bit-identical to one never
//! stopped, its replay buffer included; and SAC on Hopper's true reward learns in a short run.

mod common;

use std::path::{Path, PathBuf};

use zoo::checkpoint::Checkpoint;
use zoo::envs::task_by_name;
use zoo::imitation::Demonstrations;
use zoo::imitation::offpolicy::{OffPolicyConfig, replay_path, train_offpolicy};
use zoo::imitation::trainer::Algo;
use zoo::run::RunDir;

fn demos() -> Demonstrations {
    Demonstrations::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/experts/hopper-demos.safetensors"))
        .unwrap()
}

/// `bgail-sac` at a test's size: 2 particles, small nets, a buffer that wraps.
fn small() -> OffPolicyConfig {
    let mut c = zoo::preset::preset("Hopper-v5").offpolicy_config(Algo::BgailSac);
    c.disc.particles = 2;
    c.sac.hidden = vec![32, 32];
    c.sac.batch = 32;
    c.sac.learning_starts = 300;
    c.sac.buffer = 700;
    c.total_steps = 1200;
    c.steps_per_iteration = 100;
    c.eval_every = 400;
    c.checkpoint_every = 2;
    c.disc_batch = 32;
    c
}

/// `zoo expert --algo sac` on Hopper at a test's size: 2×`hidden`, `total_steps` in rows of
/// `steps_per_iteration`.
fn sac_expert(
    hidden: usize,
    learning_starts: usize,
    total_steps: usize,
    steps_per_iteration: usize,
) -> OffPolicyConfig {
    let mut c = zoo::preset::preset("Hopper-v5").sac_expert_config();
    c.sac.hidden = vec![hidden, hidden];
    c.sac.learning_starts = learning_starts;
    c.total_steps = total_steps;
    c.steps_per_iteration = steps_per_iteration;
    c
}

fn last_checkpoint(dir: &Path) -> Checkpoint {
    Checkpoint::load(&zoo::run::last_path(dir)).unwrap()
}

/// Starts a fresh Hopper run in `dir`, stopped after `stop_after` iterations if given;
/// without `demos` it trains on the true reward.
fn train_fresh(
    dir: &Path,
    demos: Option<&Demonstrations>,
    config: OffPolicyConfig,
    seed: u64,
    stop_after: Option<usize>,
) {
    let task = task_by_name("hopper").unwrap();
    train_offpolicy(RunDir::open(dir, false, false).unwrap(), task, demos, config, seed, None, false, stop_after)
        .unwrap();
}

/// Resumes the run in `dir` to its end, with no settings (they come from its checkpoint).
fn resume_to_end(dir: &Path, demos: &Demonstrations) -> Checkpoint {
    let task = task_by_name("hopper").unwrap();
    train_offpolicy(RunDir::open(dir, true, false).unwrap(), task, Some(demos), small(), 0, None, false, None).unwrap();
    last_checkpoint(dir)
}

fn without_wall(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 2).map(|(_, v)| v).collect::<Vec<_>>().join(","))
        .collect()
}

/// Each metrics row without its last column, `eval_return`: a run stopped or ended early also
/// evaluated where it stopped.
fn without_eval(rows: &[String]) -> Vec<String> {
    rows.iter().map(|r| r.rsplit_once(',').map_or(r.clone(), |(head, _)| head.to_string())).collect()
}

/// Two checkpoints hold the same tensors, bit for bit, and the same metadata but `wall_s`.
fn assert_same_checkpoint(a: &Checkpoint, b: &Checkpoint) {
    assert_eq!(a.tensors.keys().collect::<Vec<_>>(), b.tensors.keys().collect::<Vec<_>>());
    for (name, t) in &a.tensors {
        assert!(t == &b.tensors[name], "{name} differs");
    }
    for (key, value) in &a.metadata {
        if key != "wall_s" {
            assert_eq!(Some(value.as_str()), b.meta(key), "{key}");
        }
    }
}

#[test]
fn a_killed_run_resumes_bit_identical_replay_buffer_included() {
    let demos = demos();
    let (straight, killed): (PathBuf, PathBuf) =
        (common::fresh_dir("offpolicy", "straight"), common::fresh_dir("offpolicy", "killed"));
    train_fresh(&straight, Some(&demos), small(), 7, None);
    // Stopped at iteration 5 with its checkpoint written...
    train_fresh(&killed, Some(&demos), small(), 7, Some(5));
    // ...then killed later: more transitions and rows written past that checkpoint.
    let replay = replay_path(&killed);
    let mut bytes = std::fs::read(&replay).unwrap();
    bytes.extend(std::iter::repeat_n(0x5a, 100 * (2 * 12 + 3 + 2) * 4));
    std::fs::write(&replay, bytes).unwrap();
    let mut csv = std::fs::read_to_string(killed.join("metrics.csv")).unwrap();
    csv.push_str("6,600,1.0,0,0,0,0,0,0,0,0,0,0,NaN\n");
    std::fs::write(killed.join("metrics.csv"), csv).unwrap();
    // A resume needs no settings: they come from the checkpoint.
    let (a, b) = (last_checkpoint(&straight), resume_to_end(&killed, &demos));
    assert_eq!(a.meta("env_steps"), Some("1200"));
    assert_same_checkpoint(&a, &b);
    // Row 5 of the stopped run also holds the evaluation made when it checkpointed there.
    let (a_rows, b_rows) = (without_wall(&straight), without_wall(&killed));
    assert_eq!(without_eval(&a_rows), without_eval(&b_rows), "rows lost or repeated");
    for (i, (x, y)) in a_rows.iter().zip(&b_rows).enumerate() {
        if i != 5 {
            assert_eq!(x, y);
        }
    }
    assert_eq!(without_wall(&straight).len(), 13);
    assert_eq!(
        std::fs::read(replay_path(&straight)).unwrap(),
        std::fs::read(&replay).unwrap(),
        "the replay files differ"
    );
}

/// A finished run lengthened by a resume with a larger budget (what `zoo experiment` does to a
/// shorter cell, and what Hopper's two-step cells were) ends as a run never stopped.
#[test]
fn a_finished_run_lengthened_by_a_resume_ends_bit_identical() {
    let demos = demos();
    let (straight, short): (PathBuf, PathBuf) =
        (common::fresh_dir("offpolicy", "straight-long"), common::fresh_dir("offpolicy", "short"));
    train_fresh(&straight, Some(&demos), small(), 3, None);
    let finished_early = OffPolicyConfig { total_steps: 700, ..small() };
    train_fresh(&short, Some(&demos), finished_early, 3, None);
    assert_eq!(last_checkpoint(&short).meta("env_steps"), Some("700"));
    let (a, b) = (last_checkpoint(&straight), resume_to_end(&short, &demos));
    assert_eq!(b.meta("env_steps"), Some("1200"));
    assert_same_checkpoint(&a, &b);
    // The short run also evaluated where it ended (row 7): the rows agree but for that column.
    assert_eq!(without_eval(&without_wall(&straight)), without_eval(&without_wall(&short)), "rows differ");
    assert_eq!(std::fs::read(replay_path(&straight)).unwrap(), std::fs::read(replay_path(&short)).unwrap());
}

/// An unfinished run carried to another machine as its packed actions (`zoo buffer pack`), its
/// replay file rebuilt there (`zoo buffer unpack`, or the resume itself), resumes to the end
/// bit-identical to a run never stopped. A pack that does not rebuild the packed file is refused, leaving nothing in
/// the replay file's place.
#[test]
fn a_run_resumed_from_its_packed_replay_buffer_ends_bit_identical() {
    let demos = demos();
    let (straight, moved) = (common::fresh_dir("offpolicy", "pack-straight"), common::fresh_dir("offpolicy", "moved"));
    train_fresh(&straight, Some(&demos), small(), 7, None);
    // Stopped at iteration 6 (600 env steps, 300 of them the actor's), then 100 more
    // transitions written past its checkpoint before it was killed.
    train_fresh(&moved, Some(&demos), small(), 7, Some(6));
    let replay = replay_path(&moved);
    let at_checkpoint = std::fs::read(&replay).unwrap();
    let mut bytes = at_checkpoint.clone();
    bytes.extend(std::iter::repeat_n(0x5a, 100 * (2 * 12 + 3 + 2) * 4));
    std::fs::write(&replay, bytes).unwrap();

    let run = moved.display().to_string();
    let (code, stdout, stderr) = common::zoo(&["buffer", "pack", "--run", &run, "--json"]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let packed: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(packed["env_steps"], 600);
    assert_eq!(packed["replay_bytes"], at_checkpoint.len());
    // Each fall adds the absorbing state's loop, which no env step made.
    let transitions = packed["transitions"].as_u64().unwrap();
    assert_eq!(transitions as usize * (2 * 12 + 3 + 2) * 4, at_checkpoint.len());
    assert!(transitions > 600, "random actions make Hopper fall in 600 steps");
    // 300 actions of 3 f32s, and a header.
    assert!(packed["pack_bytes"].as_u64().unwrap() < 300 * 12 + 1000, "{packed}");

    // The other machine has the checkpoint and the pack, not the replay file.
    std::fs::remove_file(&replay).unwrap();
    let (code, stdout, stderr) = common::zoo(&["buffer", "unpack", "--run", &run]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(std::fs::read(&replay).unwrap() == at_checkpoint, "the rebuilt replay file differs");
    // A resume unpacks it too, where it finds only the pack.
    std::fs::remove_file(&replay).unwrap();
    let (a, b) = (last_checkpoint(&straight), resume_to_end(&moved, &demos));
    assert_eq!(b.meta("env_steps"), Some("1200"));
    assert!(a.tensors == b.tensors, "the moved run's checkpoint differs from the straight run's");
    assert!(std::fs::read(replay_path(&straight)).unwrap() == std::fs::read(&replay).unwrap());

    // A pack whose last action is one ulp off rebuilds another file: refused, nothing left behind.
    let pack = zoo::imitation::replay_pack::pack_path(&moved);
    let (code, stdout, stderr) = common::zoo(&["buffer", "pack", "--run", &run]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let good = std::fs::read(&pack).unwrap();
    let mut bad = good.clone();
    let last = bad.len() - 4;
    bad[last] ^= 1;
    std::fs::write(&pack, &bad).unwrap();
    std::fs::remove_file(&replay).unwrap();
    let (code, _, stderr) = common::zoo(&["buffer", "unpack", "--run", &run]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("do not reproduce the run's") && stderr.contains("resume the run where it was packed"),
        "{stderr}"
    );
    let left: Vec<_> = std::fs::read_dir(&moved).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(!left.iter().any(|n| n.to_string_lossy().contains("replay.bin")), "{left:?}");
    // A truncated pack is named as one.
    std::fs::write(&pack, &good[..good.len() / 2]).unwrap();
    let (code, _, stderr) = common::zoo(&["buffer", "unpack", "--run", &run]);
    assert_ne!(code, 0);
    assert!(stderr.contains("replay.actions.safetensors") && stderr.contains("truncated or corrupt"), "{stderr}");
    // Without a replay file there is nothing to pack.
    let (code, _, stderr) = common::zoo(&["buffer", "pack", "--run", &run]);
    assert_ne!(code, 0);
    assert!(stderr.contains("replay.bin"), "{stderr}");
    std::fs::remove_dir_all(&straight).unwrap();
    std::fs::remove_dir_all(&moved).unwrap();
}

/// Without absorbing states (SAC on the env's reward), a fall is a terminal transition of its
/// own, and the pack rebuilds those runs' replay files byte for byte too. Packed in chunks (of
/// 200 rows here, so that its 500 actor actions make two full chunks and a head of 100), it
/// rebuilds the same file; packing again leaves the full chunks' files as they were, and a
/// chunk that is missing, or another pack's, is refused by name.
#[test]
fn a_true_reward_runs_replay_buffer_unpacks_byte_for_byte() {
    use zoo::imitation::replay_pack::{chunk_path, pack, pack_in_chunks, unpack};
    let mut config = sac_expert(32, 300, 800, 100);
    assert!(!config.absorbing);
    config.sac.batch = 32;
    config.eval_every = 800;
    let dir = common::fresh_dir("offpolicy", "pack-true-reward");
    train_fresh(&dir, None, config, 2, None);
    let replay = replay_path(&dir);
    let made = std::fs::read(&replay).unwrap();
    let packed = pack(&dir).unwrap();
    assert_eq!((packed.env_steps, packed.transitions), (800, 800), "one transition a step");
    assert!(!chunk_path(&dir, 0).exists(), "500 rows fit in the head of a default pack");
    std::fs::remove_file(&replay).unwrap();
    unpack(&dir).unwrap();
    assert!(std::fs::read(&replay).unwrap() == made, "the rebuilt replay file differs");
    let record = 2 * 11 + 3 + 2;
    let terminal = made.chunks_exact(4).skip(record - 1).step_by(record).filter(|b| b == &1f32.to_le_bytes()).count();
    assert!(terminal > 0, "random actions make Hopper fall in 800 steps");

    // In chunks: two full ones and the head; the same file rebuilt from them.
    let single = packed.pack_bytes;
    let chunked = pack_in_chunks(&dir, 200).unwrap();
    assert!(chunk_path(&dir, 0).exists() && chunk_path(&dir, 1).exists() && !chunk_path(&dir, 2).exists());
    assert!(chunked.pack_bytes > single && chunked.pack_bytes < single + 2000, "{chunked:?} against {single}");
    let chunks: Vec<Vec<u8>> = (0..2).map(|i| std::fs::read(chunk_path(&dir, i)).unwrap()).collect();
    std::fs::remove_file(&replay).unwrap();
    assert_eq!(unpack(&dir).unwrap(), chunked);
    assert!(std::fs::read(&replay).unwrap() == made, "the file rebuilt from chunks differs");
    pack_in_chunks(&dir, 200).unwrap();
    for (i, bytes) in chunks.iter().enumerate() {
        assert!(&std::fs::read(chunk_path(&dir, i)).unwrap() == bytes, "packing again rewrote chunk {i}");
    }

    // Chunk 1 swapped for chunk 0 (the right run, the wrong rows), then cut short, then
    // missing: each refused, by name.
    std::fs::write(chunk_path(&dir, 1), &chunks[0]).unwrap();
    let err = format!("{:#}", unpack(&dir).unwrap_err());
    assert!(err.contains("chunk-001") && err.contains("is not the chunk"), "{err}");
    std::fs::write(chunk_path(&dir, 1), &chunks[1][..chunks[1].len() / 2]).unwrap();
    let err = format!("{:#}", unpack(&dir).unwrap_err());
    assert!(err.contains("chunk-001") && err.contains("truncated or corrupt"), "{err}");
    std::fs::remove_file(chunk_path(&dir, 1)).unwrap();
    let err = format!("{:#}", unpack(&dir).unwrap_err());
    assert!(err.contains("chunk-001") && err.contains("missing: carry it with the head"), "{err}");
    assert!(std::fs::read(&replay).unwrap() == made, "a refused unpack touched the replay file");
    // A pack in fewer chunks removes the ones it does not use.
    pack(&dir).unwrap();
    assert!(!chunk_path(&dir, 0).exists(), "the single-file pack left chunk 0 behind");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// SAC on Hopper's own reward (the `zoo expert --algo sac` loop, at 2×64 to keep it short)
/// learns to hop: 10 000 env steps, 9000 of them updated on, take the deterministic return from
/// the initial actor's to several times it.
#[test]
fn short_sac_run_on_hoppers_reward_learns() {
    let mut config = sac_expert(64, 1000, 10_000, 1000);
    config.eval_every = 1000;
    let dir = common::fresh_dir("offpolicy", "sac-expert");
    train_fresh(&dir, None, config, 0, None);
    let rows = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let curve: Vec<f64> = rows
        .lines()
        .skip(1)
        .filter_map(|l| l.rsplit(',').next()?.parse::<f64>().ok())
        .filter(|v| v.is_finite())
        .collect();
    println!("deterministic return every 1000 steps (the first before any update): {curve:?}");
    assert_eq!(curve.len(), 10);
    // Measured: 15 before any update; 161–184 from 2000 steps on at the presets' critic rate,
    // 3e-4 (180–300 from 3000 steps on at 1e-3), one update per env step; 163–722 from 3000
    // steps on at Hopper's two (215.9 at the end); one seed, noisy.
    let late = curve[7..].iter().copied().fold(f64::MIN, f64::max);
    assert!(curve[9] > 4.0 * curve[0] && late > 150.0, "{curve:?}");
}
