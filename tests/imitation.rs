//! SVGD and the trainer against independent references (the particles' own checks are in
//! tests/discriminator.rs).

mod common;

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use zoo::envs::task_by_name;
use zoo::imitation::svgd::svgd_direction;
use zoo::imitation::trainer::{Algo, TrainOptions, train};
use zoo::imitation::{Demonstrations, Svgd};

/// Runs SVGD with plain steps on a Gaussian target and returns the particles.
fn svgd_on_gaussian(mean: &[f64], precision: &[Vec<f64>], k: usize, steps: usize, eps: f64) -> Vec<Vec<f64>> {
    let d = mean.len();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Start far from the target, tightly bunched.
    let mut x: Vec<Vec<f64>> =
        (0..k).map(|_| (0..d).map(|_| -3.0 + 0.1 * rng.sample::<f64, _>(StandardNormal)).collect()).collect();
    for _ in 0..steps {
        let grads: Vec<Vec<f64>> = x
            .iter()
            .map(|xi| (0..d).map(|a| -(0..d).map(|b| precision[a][b] * (xi[b] - mean[b])).sum::<f64>()).collect())
            .collect();
        let (phi, _) = svgd_direction(&x, &grads);
        for (xi, p) in x.iter_mut().zip(&phi) {
            xi.iter_mut().zip(p).for_each(|(v, s)| *v += eps * s);
        }
    }
    x
}

fn moments(x: &[Vec<f64>], dim: usize) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().map(|v| v[dim]).sum::<f64>() / n;
    (m, (x.iter().map(|v| (v[dim] - m).powi(2)).sum::<f64>() / n).sqrt())
}

/// Particles on N(2, 0.5²) settle at its mean and spread: |mean − 2| < 0.05 and the sample
/// std within 15% of 0.5.
#[test]
fn svgd_recovers_a_1d_gaussian() {
    let x = svgd_on_gaussian(&[2.0], &[vec![4.0]], 50, 4000, 0.05);
    let (m, s) = moments(&x, 0);
    println!("1-D: mean {m:.4}, std {s:.4}");
    assert!((m - 2.0).abs() < 0.05, "mean {m}");
    assert!((s - 0.5).abs() < 0.075, "std {s}");
}

/// A 2-D Gaussian with mean (1, −1) and std (1, 0.5) (precision diag(1, 4)).
#[test]
fn svgd_recovers_a_2d_gaussian() {
    let x = svgd_on_gaussian(&[1.0, -1.0], &[vec![1.0, 0.0], vec![0.0, 4.0]], 60, 4000, 0.05);
    let (m0, s0) = moments(&x, 0);
    let (m1, s1) = moments(&x, 1);
    println!("2-D: mean ({m0:.4}, {m1:.4}), std ({s0:.4}, {s1:.4})");
    assert!((m0 - 1.0).abs() < 0.1 && (m1 + 1.0).abs() < 0.05, "mean ({m0}, {m1})");
    assert!((s0 - 1.0).abs() < 0.15 && (s1 - 0.5).abs() < 0.075, "std ({s0}, {s1})");
}

/// With K = 1 an SVGD step is an Adam step of gradient ascent, checked against Adam written
/// from Kingma & Ba's closed form: after t steps m̂ = Σ_i (1−β1) β1^(t−i) g_i / (1 − β1^t), v̂
/// likewise with β2 and g², and each step adds lr · m̂ / (√v̂ + ε).
#[test]
fn one_particle_svgd_step_is_adam_ascent() {
    let (lr, b1, b2, eps) = (0.01, 0.9_f64, 0.999_f64, 1e-8);
    let grads = [vec![0.5, -2.0, 1e-3], vec![-0.25, -1.0, 4.0], vec![1.5, 0.0, -3.0], vec![0.1, 2.0, 1e-6]];
    let mut svgd = Svgd::new(1, 3, lr);
    let mut ours = vec![vec![1.0, 2.0, 3.0]];
    let mut reference = vec![1.0, 2.0, 3.0];
    for t in 1..=grads.len() {
        svgd.svgd_step(&mut ours, std::slice::from_ref(&grads[t - 1]));
        for (j, x) in reference.iter_mut().enumerate() {
            let m: f64 = (1..=t).map(|i| (1.0 - b1) * b1.powi((t - i) as i32) * grads[i - 1][j]).sum();
            let v: f64 = (1..=t).map(|i| (1.0 - b2) * b2.powi((t - i) as i32) * grads[i - 1][j].powi(2)).sum();
            let (m_hat, v_hat) = (m / (1.0 - b1.powi(t as i32)), v / (1.0 - b2.powi(t as i32)));
            *x += lr * m_hat / (v_hat.sqrt() + eps);
        }
        for (a, b) in ours[0].iter().zip(&reference) {
            assert!((a - b).abs() < 1e-13, "step {t}: {a} vs {b}");
        }
    }
    // Adam's first step is lr along each gradient's sign, whatever its size (m̂ = g, v̂ = g²).
    let mut first = Svgd::new(1, 3, lr);
    let mut x = vec![vec![1.0, 2.0, 3.0]];
    first.svgd_step(&mut x, std::slice::from_ref(&grads[0]));
    for (j, (moved, g)) in x[0].iter().zip(&grads[0]).enumerate() {
        let start = [1.0, 2.0, 3.0][j];
        let expected = lr * g / (g.abs() + eps);
        assert!((moved - start - expected).abs() < 1e-15, "coordinate {j}: moved {} for {expected}", moved - start);
    }
}

fn demos() -> Demonstrations {
    Demonstrations::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/experts/hopper-demos.safetensors"))
        .unwrap()
}

fn scratch(name: &str) -> PathBuf {
    common::fresh_dir("imitation", name)
}

fn small_config(algo: Algo, iterations: usize) -> zoo::imitation::trainer::ImitationConfig {
    let preset = zoo::preset::preset("Hopper-v5");
    let mut config = preset.imitation_config(algo);
    config.iterations = iterations;
    config.batch = 200;
    config.n_envs = 4;
    config.checkpoint_every = 1;
    config.disc.updates = 2;
    config
}

/// Interrupted after 2 iterations and resumed, a run ends bit-identical to an uninterrupted one.
#[test]
fn resume_ends_identical_to_an_uninterrupted_run() {
    let task = task_by_name("hopper").unwrap();
    let demos = demos();
    for algo in [Algo::Bgail, Algo::Gail] {
        let (a, b) = (scratch(&format!("straight-{}", algo.name())), scratch(&format!("resumed-{}", algo.name())));
        let opts = |out: &PathBuf, resume, stop_after| TrainOptions {
            seed: 3,
            out: out.clone(),
            resume,
            overwrite: false,
            demos_source: None,
            workers: 2,
            progress: false,
            stop_after,
            extend_to: None,
        };
        train(task, &demos, small_config(algo, 4), &opts(&a, false, None)).unwrap();
        train(task, &demos, small_config(algo, 4), &opts(&b, false, Some(2))).unwrap();
        train(task, &demos, small_config(algo, 4), &opts(&b, true, None)).unwrap();
        let ca = zoo::checkpoint::Checkpoint::load(&a.join("last.safetensors")).unwrap();
        let cb = zoo::checkpoint::Checkpoint::load(&b.join("last.safetensors")).unwrap();
        assert_eq!(ca.meta("iteration"), Some("4"));
        assert_eq!(ca.tensors.keys().collect::<Vec<_>>(), cb.tensors.keys().collect::<Vec<_>>());
        for (name, t) in &ca.tensors {
            assert!(t == &cb.tensors[name], "{}: tensor {name} differs after resuming", algo.name());
        }
        // The metrics agree too, but for the wall-clock column.
        let strip = |p: &Path| -> Vec<String> {
            std::fs::read_to_string(p.join("metrics.csv"))
                .unwrap()
                .lines()
                .map(|l| {
                    l.split(',').enumerate().filter(|(i, _)| *i != 2).map(|(_, v)| v).collect::<Vec<_>>().join(",")
                })
                .collect()
        };
        assert_eq!(strip(&a), strip(&b));
        assert_eq!(strip(&a).len(), 5);

        // A finished 2-iteration run, lengthened to 4 on resume, ends where the 4-iteration run
        // does; it cannot be shortened below where it stands.
        let c = scratch(&format!("extended-{}", algo.name()));
        train(task, &demos, small_config(algo, 2), &opts(&c, false, None)).unwrap();
        let shorten = TrainOptions { extend_to: Some(1), ..opts(&c, true, None) };
        let err = train(task, &demos, small_config(algo, 2), &shorten).unwrap_err().to_string();
        assert!(err.contains("at iteration 2") && err.contains("--iters 2 or more"), "{err}");
        let extend = TrainOptions { extend_to: Some(4), ..opts(&c, true, None) };
        train(task, &demos, small_config(algo, 2), &extend).unwrap();
        let cc = zoo::checkpoint::Checkpoint::load(&c.join("last.safetensors")).unwrap();
        assert_eq!(cc.meta("iteration"), Some("4"));
        for (name, t) in &ca.tensors {
            assert!(t == &cc.tensors[name], "{}: tensor {name} differs after extending", algo.name());
        }
        assert_eq!(strip(&a), strip(&c));
    }
}

/// Collecting the next rollout beside the SVGD steps changes nothing: BGAIL and GAIL runs with
/// the overlap end bit-identical to serial runs, at every iteration's checkpoint, including a
/// checkpoint taken while a rollout collected ahead is pending.
#[test]
fn overlapped_iterations_end_bit_identical_to_serial_ones() {
    let task = task_by_name("hopper").unwrap();
    let demos = demos();
    for algo in [Algo::Bgail, Algo::Gail] {
        use zoo::imitation::trainer::Lookahead;
        let run = |lookahead: Lookahead| -> Vec<zoo::checkpoint::Checkpoint> {
            let mut t = zoo::imitation::trainer::Trainer::new(task, &demos, small_config(algo, 4), 6, 2).unwrap();
            t.lookahead = lookahead;
            (0..4)
                .map(|_| {
                    t.iterate().unwrap();
                    t.checkpoint().unwrap()
                })
                .collect()
        };
        let (overlapped, serial) = (run(Lookahead::Always), run(Lookahead::Never));
        for (i, (a, b)) in overlapped.iter().zip(&serial).enumerate() {
            assert_eq!(a.tensors.keys().collect::<Vec<_>>(), b.tensors.keys().collect::<Vec<_>>());
            for (name, t) in &a.tensors {
                assert!(t == &b.tensors[name], "{} iteration {}: {name} differs", algo.name(), i + 1);
            }
            for key in ["sampler_rng_word_pos", "rng_word_pos", "disc_rng_word_pos", "env_steps"] {
                assert_eq!(a.meta(key), b.meta(key), "{} iteration {}: {key}", algo.name(), i + 1);
            }
        }
    }
}

#[test]
fn resuming_from_a_corrupt_checkpoint_fails_clearly() {
    let task = task_by_name("hopper").unwrap();
    let out = scratch("corrupt");
    let opts = TrainOptions {
        seed: 1,
        out: out.clone(),
        resume: false,
        overwrite: false,
        demos_source: None,
        workers: 1,
        progress: false,
        stop_after: None,
        extend_to: None,
    };
    train(task, &demos(), small_config(Algo::Gail, 1), &opts).unwrap();
    let last = out.join("last.safetensors");
    let bytes = std::fs::read(&last).unwrap();
    std::fs::write(&last, &bytes[..bytes.len() / 3]).unwrap();
    let err = train(task, &demos(), small_config(Algo::Gail, 2), &TrainOptions { resume: true, ..opts }).unwrap_err();
    assert!(format!("{err:#}").contains("truncated or corrupt"), "{err:#}");
}

#[test]
fn demonstrations_of_another_task_are_refused() {
    let task = task_by_name("walker2d").unwrap();
    let opts = TrainOptions {
        seed: 1,
        out: scratch("wrong-task"),
        resume: false,
        overwrite: false,
        demos_source: None,
        workers: 1,
        progress: false,
        stop_after: None,
        extend_to: None,
    };
    let mut config = small_config(Algo::Gail, 1);
    config.n_envs = 2;
    let err = train(task, &demos(), config, &opts).unwrap_err();
    assert!(err.to_string().contains("demonstrations are of Hopper-v5"), "{err}");
}

/// A short seeded GAIL run (K = 1) on Hopper moves forward faster than the same generator
/// trained for as long on a survival-only reward (1 per step). Hopper's reward is 1 per step
/// alive plus forward speed, less a small control cost, so its return per step is about
/// 1 + mean forward speed. Surviving longer raises the return (after 25 iterations the survival
/// run's is the larger, 407 against GAIL's 194, measured), but not the return per step: only a
/// cost that points at the expert's forward hopping raises that.
#[test]
fn short_gail_run_on_hopper_hops_forward_faster_than_a_survival_only_reward() {
    const ITERS: usize = 25;
    let task = task_by_name("hopper").unwrap();
    let demos = demos();
    let preset = zoo::preset::preset("Hopper-v5");
    let mut config = preset.imitation_config(Algo::Gail);
    config.iterations = ITERS;
    let score = |agent: &zoo::rl::Agent| {
        let actor = zoo::eval::PolicyActor { policy: agent.policy_weights().unwrap(), norm: agent.obs_norm.clone() };
        let r = zoo::eval::evaluate(task, &actor, 10, 77, true, 2).unwrap();
        (r.mean, r.mean_length)
    };
    let mut gail = zoo::imitation::trainer::Trainer::new(task, &demos, config.clone(), 0, 2).unwrap();
    let before = score(&gail.agent);
    for _ in 0..ITERS {
        gail.iterate().unwrap();
    }
    let after = score(&gail.agent);

    // The survival baseline: the same agent, sampler and seed, rewarded 1 per step.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut agent = zoo::rl::Agent::new(11, 3, config.agent.clone(), candle_core::DType::F32, &mut rng).unwrap();
    let mut sampler = zoo::rl::Sampler::new(task, config.n_envs, 2, 0).unwrap();
    for _ in 0..ITERS {
        let rollout = sampler.collect(&agent.policy_weights().unwrap(), &agent.obs_norm, config.batch).unwrap();
        agent.update(&rollout, &vec![1.0; rollout.len()], &mut rng).unwrap();
    }
    let survival = score(&agent);
    let per_step = |(ret, len): (f64, f64)| ret / len;
    println!(
        "over 10 stochastic episodes, true return (mean length) and return per step: start {:.1} ({:.0}) {:.2}; \
         GAIL {:.1} ({:.0}) {:.2}; survival-only {:.1} ({:.0}) {:.2}",
        before.0,
        before.1,
        per_step(before),
        after.0,
        after.1,
        per_step(after),
        survival.0,
        survival.1,
        per_step(survival)
    );
    assert!(after.0 > before.0 + 50.0 && after.1 > 3.0 * before.1, "GAIL {before:?} -> {after:?}");
    assert!(per_step(after) > per_step(survival) + 0.4, "GAIL {after:?} against survival-only {survival:?}");
}

/// baselines-style `.npz` expert data imports with its padding skipped, stored or compressed.
#[test]
fn baselines_npz_imports() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    for file in ["baselines-hopper-padded.npz", "baselines-hopper-flat.npz"] {
        let d = Demonstrations::load_for(&dir.join(file), "hopper").unwrap();
        assert_eq!(d.env, "Hopper-v5");
        assert_eq!(d.episode_lengths, vec![5, 3], "{file}");
        assert_eq!(d.episode_returns, vec![3500.5, 1200.25]);
        assert_eq!(d.obs.len(), 8 * 11);
        for (i, v) in d.obs.iter().enumerate() {
            assert!((v - i as f64 / 100.0).abs() < 1e-6, "{file}: obs[{i}] = {v}");
        }
        for (i, v) in d.actions.iter().enumerate() {
            assert!((v + i as f64 / 100.0).abs() < 1e-6, "{file}: acs[{i}] = {v}");
        }
    }
    // Wrong task dimensions and a truncated archive get clear errors.
    let err = Demonstrations::load_for(&dir.join("baselines-hopper-padded.npz"), "walker2d").unwrap_err();
    assert!(format!("{err:#}").contains("do not end in (17) and (6)"), "{err:#}");
    let bytes = std::fs::read(dir.join("baselines-hopper-flat.npz")).unwrap();
    let cut = scratch("npz").join("cut.npz");
    std::fs::create_dir_all(cut.parent().unwrap()).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = Demonstrations::load_for(&cut, "hopper").unwrap_err();
    assert!(format!("{err:#}").contains("truncated or corrupt"), "{err:#}");
}

/// With `true_reward` the policy learns from the env's reward alone: changing the discriminator's
/// learning rate leaves the policy untouched, while on the predictive cost it changes it.
#[test]
fn true_reward_policy_ignores_the_discriminator() {
    let task = task_by_name("hopper").unwrap();
    let demos = demos();
    let policy_after = |true_reward: bool, disc_lr: f64| -> Vec<f64> {
        let mut config = small_config(Algo::Gail, 3);
        config.true_reward = true_reward;
        config.disc.lr = disc_lr;
        let mut trainer = zoo::imitation::trainer::Trainer::new(task, &demos, config, 4, 2).unwrap();
        for _ in 0..3 {
            trainer.iterate().unwrap();
        }
        let rollout = trainer.last_rollout().unwrap();
        // The mean actions of the latest batch's observations fingerprint the policy.
        let actor = zoo::eval::PolicyActor {
            policy: trainer.agent.policy_weights().unwrap(),
            norm: trainer.agent.obs_norm.clone(),
        };
        use zoo::eval::Actor;
        rollout.obs.chunks(11).take(50).flat_map(|o| actor.act(o, None).unwrap()).collect()
    };
    assert_eq!(policy_after(true, 0.01), policy_after(true, 0.001));
    assert_ne!(policy_after(false, 0.01), policy_after(false, 0.001));
}
