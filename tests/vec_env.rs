//! The vectorised env: auto-reset as independent envs would do it, and bit-identical rollouts
//! whatever the number of workers.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use zoo::envs::{Env, VecEnv, make, task_by_name};

fn actions(rows: usize, act_dim: usize, bound: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..rows * act_dim).map(|_| rng.random_range(-bound..bound)).collect()
}

/// Everything a rollout exposes, for one step of the whole batch.
type Snapshot = (Vec<f64>, Vec<f64>, Vec<(f64, bool, bool, Option<(f64, usize)>)>);

fn rollout(env: &str, n: usize, workers: usize, steps: usize) -> Vec<Snapshot> {
    rollout_switching(env, n, workers, steps, None)
}

/// As [`rollout`]; with `solo_until = Some(t)`, the calling thread steps every env alone for the
/// first t steps (as beside the trainer's SVGD thread), and the helpers join in after that.
fn rollout_switching(env: &str, n: usize, workers: usize, steps: usize, solo_until: Option<usize>) -> Vec<Snapshot> {
    let task = task_by_name(env).unwrap();
    let mut vec_env = VecEnv::new(task, n, workers, 42).unwrap();
    assert_eq!(vec_env.num_workers(), workers.min(n));
    let busy = Arc::new(AtomicBool::new(solo_until.is_some()));
    vec_env.solo_while(solo_until.map(|_| busy.clone()));
    let act_dim = task.spec().act_dim;
    let all = actions(steps * n, act_dim, 1.0, 9);
    let mut out = Vec::new();
    for (t, batch) in all.chunks(n * act_dim).enumerate() {
        if solo_until == Some(t) {
            busy.store(false, Ordering::Release);
        }
        let steps = vec_env.step(batch).unwrap().to_vec();
        let flags = steps.iter().map(|s| (s.reward, s.terminated, s.truncated, s.episode)).collect();
        let done_final: Vec<f64> = steps
            .iter()
            .enumerate()
            .filter(|(_, s)| s.done())
            .flat_map(|(i, _)| vec_env.final_obs()[i * task.spec().obs_dim..(i + 1) * task.spec().obs_dim].to_vec())
            .collect();
        out.push((vec_env.obs().to_vec(), done_final, flags));
    }
    out
}

#[test]
fn rollouts_are_bit_identical_for_any_number_of_workers() {
    for env in ["hopper", "ant"] {
        let one = rollout(env, 5, 1, 300);
        for workers in [2, 3, 5, 8] {
            let many = rollout(env, 5, workers, 300);
            assert!(one == many, "{env}: {workers} workers diverge from 1");
        }
        // Solo beside another thread for a while, then with the helpers: still the same.
        let switched = rollout_switching(env, 5, 3, 300, Some(137));
        assert!(one == switched, "{env}: a rollout that takes the helpers back mid-way diverges");
        let episodes: usize = one.iter().map(|(_, _, f)| f.iter().filter(|x| x.3.is_some()).count()).sum();
        assert!(episodes > 5, "{env}: the rollout should cross several auto-resets, saw {episodes}");
    }
}

/// Env i of a VecEnv seeded s behaves exactly like a lone env reset with seed s + i, stepped
/// with the same actions and reset (unseeded) whenever its episode ends.
#[test]
fn auto_reset_matches_independent_envs() {
    let (n, steps, seed) = (3, 400, 42);
    let task = task_by_name("hopper").unwrap();
    let act_dim = task.spec().act_dim;
    let obs_dim = task.spec().obs_dim;
    let mut vec_env = VecEnv::new(task, n, 2, seed).unwrap();
    let mut lone: Vec<_> = (0..n)
        .map(|i| {
            let mut env = make("hopper").unwrap();
            env.reset(Some(seed + i as u64));
            env
        })
        .collect();
    for (row, env) in vec_env.obs().chunks(obs_dim).zip(&lone) {
        assert_eq!(row, env.obs());
    }
    let all = actions(steps * n, act_dim, 1.0, 3);
    let mut resets = 0;
    let mut returns = vec![0.0; n];
    for batch in all.chunks(n * act_dim) {
        let vec_steps = vec_env.step(batch).unwrap().to_vec();
        for (i, env) in lone.iter_mut().enumerate() {
            let step = env.step(&batch[i * act_dim..(i + 1) * act_dim]).unwrap();
            returns[i] += step.reward;
            assert_eq!(vec_steps[i].reward, step.reward);
            assert_eq!(vec_steps[i].terminated, step.terminated);
            assert_eq!(vec_steps[i].truncated, step.truncated);
            if step.done() {
                assert_eq!(&vec_env.final_obs()[i * obs_dim..(i + 1) * obs_dim], env.obs());
                let (ret, _len) = vec_steps[i].episode.expect("a finished episode reports its return");
                assert_eq!(ret, returns[i]);
                returns[i] = 0.0;
                env.reset(None);
                resets += 1;
            } else {
                assert_eq!(vec_steps[i].episode, None);
            }
            assert_eq!(&vec_env.obs()[i * obs_dim..(i + 1) * obs_dim], env.obs());
        }
    }
    assert!(resets > 10, "expected many falls with random actions, saw {resets}");
}

#[test]
fn bad_batches_are_rejected_before_any_env_moves() {
    let task = task_by_name("walker2d").unwrap();
    let mut vec_env = VecEnv::new(task, 4, 2, 0).unwrap();
    let before = vec_env.obs().to_vec();
    let err = vec_env.step(&[0.0; 6 * 4 - 1]).unwrap_err();
    assert!(err.to_string().contains("expected 24"), "{err}");
    let mut batch = vec![0.0; 24];
    batch[20] = f64::NAN;
    let err = vec_env.step(&batch).unwrap_err();
    assert!(err.to_string().contains("element 20"), "{err}");
    assert_eq!(vec_env.obs(), &before[..]);
    // It still steps normally afterwards.
    vec_env.step(&[0.0; 24]).unwrap();
    assert_ne!(vec_env.obs(), &before[..]);
}
