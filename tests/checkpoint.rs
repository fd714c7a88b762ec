//! Checkpoints: round trip, atomic writes, and clear errors for corrupt, truncated or
//! mismatched files.

use std::path::PathBuf;

use candle_core::{DType, Module};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use zoo::checkpoint::{Checkpoint, CheckpointError};
use zoo::nn::inference::PolicyWeights;
use zoo::nn::{matrix, to_f64};
use zoo::rl::{Agent, AgentConfig};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zoo-ckpt-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn agent(seed: u64) -> Agent {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Agent::new(11, 3, AgentConfig::default(), DType::F32, &mut rng).unwrap()
}

fn saved(dir: &std::path::Path) -> PathBuf {
    let mut a = agent(1);
    a.obs_norm.update(&(0..110).map(|i| i as f64 * 0.1).collect::<Vec<_>>());
    a.value_adam.t = 7;
    let mut ckpt = Checkpoint::new("Hopper-v5", "expert");
    a.write_to(&mut ckpt).unwrap();
    ckpt.set_meta("iteration", 12);
    let path = dir.join("a.safetensors");
    ckpt.save(&path).unwrap();
    path
}

#[test]
fn round_trip_restores_every_tensor_and_the_metadata() {
    let dir = scratch("roundtrip");
    let path = saved(&dir);
    let ckpt = Checkpoint::load(&path).unwrap();
    assert_eq!(ckpt.meta("env"), Some("Hopper-v5"));
    assert_eq!(ckpt.meta("iteration"), Some("12"));
    for name in ["policy.l0.weight", "policy.l2.bias", "value.l1.weight", "obs_norm.mean", "value_adam.m"] {
        assert!(ckpt.tensors.contains_key(name), "{name}");
    }
    let original = agent(1);
    let restored = Agent::read_from(&ckpt, 11, 3, DType::F32, "a").unwrap();
    let obs = matrix(&(0..33).map(|i| (i as f64).sin()).collect::<Vec<_>>(), 3, 11, DType::F32).unwrap();
    assert_eq!(
        to_f64(&original.policy.net.forward(&obs).unwrap()).unwrap(),
        to_f64(&restored.policy.net.forward(&obs).unwrap()).unwrap()
    );
    assert_eq!(restored.value_adam.t, 7);
    assert_eq!(restored.obs_norm.count, 10.0);
    // No temporary files are left beside it.
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
    assert_eq!(names, vec!["a.safetensors".to_string()]);
}

#[test]
fn truncated_and_corrupt_files_get_clear_errors() {
    let dir = scratch("corrupt");
    let path = saved(&dir);
    let bytes = std::fs::read(&path).unwrap();
    for (name, data) in [
        ("truncated", bytes[..bytes.len() - 100].to_vec()),
        ("header-only", bytes[..20].to_vec()),
        ("empty", Vec::new()),
        ("garbage", b"not a checkpoint at all, just text".to_vec()),
    ] {
        let p = dir.join(format!("{name}.safetensors"));
        std::fs::write(&p, data).unwrap();
        let err = Checkpoint::load(&p).unwrap_err();
        assert!(matches!(err, CheckpointError::Corrupt { .. }), "{name}: {err}");
        assert!(err.to_string().contains("truncated or corrupt"), "{err}");
    }
    let err = Checkpoint::load(&dir.join("missing.safetensors")).unwrap_err();
    assert!(err.to_string().contains("cannot read checkpoint"), "{err}");
}

#[test]
fn mismatched_checkpoints_are_refused() {
    let dir = scratch("mismatch");
    let path = saved(&dir);
    let ckpt = Checkpoint::load(&path).unwrap();
    // Walker2d has 17-dim observations.
    let err = Agent::read_from(&ckpt, 17, 6, DType::F32, "a").err().unwrap();
    assert!(err.to_string().contains("expected"), "{err}");

    let mut broken = ckpt.clone();
    broken.tensors.get_mut("policy.l0.weight").unwrap().data[5] = f64::NAN;
    let err = Agent::read_from(&broken, 11, 3, DType::F32, "a").err().unwrap();
    assert!(err.to_string().contains("non-finite"), "{err}");

    let mut other = ckpt.clone();
    other.set_meta("format", "something-else");
    other.save(&dir.join("other.safetensors")).unwrap();
    let err = Checkpoint::load(&dir.join("other.safetensors")).unwrap_err();
    assert!(matches!(err, CheckpointError::NotZoo { .. }), "{err}");
}

#[test]
fn a_failed_write_leaves_the_old_file_intact() {
    let dir = scratch("atomic");
    let path = saved(&dir);
    let before = std::fs::read(&path).unwrap();
    // Writing where the target is a directory fails at the rename; the old file is untouched
    // and no temporary is left.
    let blocked = dir.join("blocked.safetensors");
    std::fs::create_dir_all(blocked.join("inside")).unwrap();
    let err = Checkpoint::load(&path).unwrap().save(&blocked).unwrap_err();
    assert!(matches!(err, CheckpointError::Write { .. }), "{err}");
    assert!(err.to_string().contains("nothing was replaced"));
    assert_eq!(std::fs::read(&path).unwrap(), before);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

/// The plain-Rust policy used for acting equals candle's forward pass.
#[test]
fn inference_weights_match_the_candle_policy() {
    for state_dependent in [true, false] {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let policy = zoo::nn::GaussianPolicy::new(7, 4, &[20, 20], state_dependent, DType::F64, &mut rng).unwrap();
        let params = zoo::nn::Params::new(policy.named_vars());
        let theta: Vec<f64> =
            params.flatten().unwrap().iter().enumerate().map(|(i, t)| t + (i as f64 * 0.37).sin() * 0.2).collect();
        params.set_flat(&theta).unwrap();
        let obs: Vec<f64> = (0..35).map(|i| (i as f64 * 0.7).cos()).collect();
        let dist = policy.dist(&matrix(&obs, 5, 7, DType::F64).unwrap()).unwrap();
        let weights = PolicyWeights::from_policy(&policy).unwrap();
        let (mean, log_std) = weights.dist(&obs);
        for (a, b) in mean.iter().zip(to_f64(&dist.mean).unwrap()) {
            assert!((a - b).abs() < 1e-12);
        }
        for (a, b) in log_std.iter().zip(to_f64(&dist.log_std).unwrap()) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
