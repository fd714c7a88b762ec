//! SVGD, the discriminator particles and the trainer against independent references.

mod common;

use std::path::{Path, PathBuf};

use candle_core::DType;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use zoo::envs::task_by_name;
use zoo::imitation::discriminator::{DiscConfig, Discriminator, Likelihood, Pairs};
use zoo::imitation::svgd::svgd_direction;
use zoo::imitation::trainer::{Algo, TrainOptions, train};
use zoo::imitation::{Demonstrations, Svgd};
use zoo::nn::Adam;
use zoo::nn::inference::MlpWeights;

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

/// With K = 1 an SVGD step is exactly an Adam step of gradient ascent.
#[test]
fn one_particle_svgd_step_is_adam_ascent() {
    let grad = vec![0.5, -2.0, 1e-3];
    let mut svgd = Svgd::new(1, 3, 0.01);
    let mut adam = Adam::new(3, 0.01);
    let mut a = vec![vec![1.0, 2.0, 3.0]];
    let mut b = vec![1.0, 2.0, 3.0];
    for _ in 0..5 {
        svgd.svgd_step(&mut a, std::slice::from_ref(&grad));
        adam.descend(&mut b, &grad.iter().map(|g| -g).collect::<Vec<_>>());
    }
    assert_eq!(a[0], b);
}

fn disc(k: usize, likelihood: Likelihood, entropy_bonus: f64) -> Discriminator {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let config = DiscConfig { particles: k, hidden: vec![16, 16], likelihood, entropy_bonus, ..DiscConfig::default() };
    Discriminator::new(3, 2, config, DType::F64, &mut rng).unwrap()
}

fn blob(n: usize, centre: f64, rng: &mut impl Rng) -> (Vec<f64>, Vec<f64>) {
    let obs = (0..n * 3).map(|_| centre + 0.3 * rng.sample::<f64, _>(StandardNormal)).collect();
    let act = (0..n * 2).map(|_| centre + 0.3 * rng.sample::<f64, _>(StandardNormal)).collect();
    (obs, act)
}

#[test]
fn discriminator_loss_falls_on_separable_data() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut d = disc(3, Likelihood::Surrogate, 1e-3);
    let (ao, aa) = blob(200, -1.0, &mut rng);
    let (eo, ea) = blob(200, 1.0, &mut rng);
    d.update_norm(&ao, &aa);
    d.update_norm(&eo, &ea);
    let seg: Vec<Vec<usize>> = vec![(0..200).collect()];
    let agent = Pairs::new(&ao, &aa, &seg);
    let expert = Pairs::new(&eo, &ea, &seg);
    let first = d.svgd_step(&agent, &expert).unwrap();
    let mut last = first;
    for _ in 0..30 {
        last = d.svgd_step(&agent, &expert).unwrap();
    }
    println!(
        "loss {:.4} -> {:.4}, accuracy {:.3}/{:.3}",
        first.loss, last.loss, last.expert_accuracy, last.agent_accuracy
    );
    assert!(last.loss < 0.2 * first.loss, "{} -> {}", first.loss, last.loss);
    assert!(last.expert_accuracy > 0.9 && last.agent_accuracy > 0.9);
    // The learned cost is low on expert-like pairs and high on agent-like pairs.
    let ce = d.predictive_cost(&eo, &ea).unwrap().cost.iter().sum::<f64>() / 200.0;
    let ca = d.predictive_cost(&ao, &aa).unwrap().cost.iter().sum::<f64>() / 200.0;
    assert!(ce < ca - 1.0, "expert cost {ce}, agent cost {ca}");
}

/// Each particle's logit recomputed from its saved tensors by a plain forward pass.
fn particle_logits(d: &Discriminator, obs: &[f64], act: &[f64]) -> Vec<Vec<f64>> {
    let tensors = d.nets.named_particle_tensors().unwrap();
    let mut rows = Vec::new();
    for (o, a) in obs.chunks(3).zip(act.chunks(2)) {
        rows.extend_from_slice(o);
        rows.extend_from_slice(a);
    }
    d.norm.normalize_in_place(&mut rows);
    (0..d.k())
        .map(|k| {
            let layers: Vec<(Vec<f64>, Vec<f64>)> = (0..3)
                .map(|i| {
                    let find = |s: &str| tensors.iter().find(|t| t.0 == format!("{k}.l{i}.{s}")).unwrap().2.clone();
                    (find("weight"), find("bias"))
                })
                .collect();
            MlpWeights { layers, sizes: vec![5, 16, 16, 1] }.forward(&rows)
        })
        .collect()
}

fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

#[test]
fn predictive_cost_is_the_mean_of_the_particles_costs() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut d = disc(4, Likelihood::Surrogate, 0.0);
    let (o, a) = blob(30, 0.2, &mut rng);
    d.update_norm(&o, &a);
    let cost = d.predictive_cost(&o, &a).unwrap();
    let logits = particle_logits(&d, &o, &a);
    for i in 0..30 {
        let per: Vec<f64> = logits.iter().map(|l| -softplus(l[i])).collect();
        let mean = per.iter().sum::<f64>() / 4.0;
        let std = (per.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 4.0).sqrt();
        assert!((cost.cost[i] - mean).abs() < 1e-12);
        assert!((cost.std[i] - std).abs() < 1e-12);
        assert!((cost.reward()[i] + mean).abs() < 1e-12);
        for (k, p) in per.iter().enumerate() {
            assert!((cost.particles[i * 4 + k] - p).abs() < 1e-12);
        }
    }
    // One particle has no spread.
    let single = disc(1, Likelihood::Surrogate, 0.0);
    assert!(single.predictive_cost(&o, &a).unwrap().std.iter().all(|&s| s == 0.0));
}

/// Eq. 19 on a small example: log Σ_n exp(F_A^(n)) + log Σ_n exp(F_E^(n)), with F the summed
/// log-likelihood of a trajectory, computed directly from the particles' logits.
#[test]
fn eq19_objective_matches_a_direct_computation() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut d = disc(2, Likelihood::LogSumExp, 0.0);
    let (ao, aa) = blob(7, -0.5, &mut rng);
    let (eo, ea) = blob(6, 0.5, &mut rng);
    d.update_norm(&ao, &aa);
    d.update_norm(&eo, &ea);
    let agent_segments = vec![vec![0, 1, 2], vec![3, 4], vec![5, 6]];
    let expert_segments = vec![vec![0, 1, 2, 3], vec![4, 5]];
    let agent = Pairs::new(&ao, &aa, &agent_segments);
    let expert = Pairs::new(&eo, &ea, &expert_segments);
    let (objective, _) = d.objective(&agent, &expert).unwrap();
    let ours = zoo::nn::to_f64(&objective).unwrap();
    let la = particle_logits(&d, &ao, &aa);
    let le = particle_logits(&d, &eo, &ea);
    let lse = |v: Vec<f64>| v.iter().map(|x| x.exp()).sum::<f64>().ln();
    for k in 0..2 {
        let fa: Vec<f64> = agent_segments.iter().map(|s| s.iter().map(|&i| -softplus(la[k][i])).sum()).collect();
        let fe: Vec<f64> = expert_segments.iter().map(|s| s.iter().map(|&i| -softplus(-le[k][i])).sum()).collect();
        let direct = lse(fa) + lse(fe);
        assert!((ours[k] - direct).abs() < 1e-10, "particle {k}: {} vs {direct}", ours[k]);
    }
    // The surrogate is the plain sum.
    let mut s = disc(2, Likelihood::Surrogate, 0.0);
    s.norm = d.norm.clone();
    s.nets.set_particles(&d.nets.particles().unwrap()).unwrap();
    let (surrogate, _) = s.objective(&agent, &expert).unwrap();
    let direct: f64 =
        la[0].iter().map(|&l| -softplus(l)).sum::<f64>() + le[0].iter().map(|&l| -softplus(-l)).sum::<f64>();
    assert!((zoo::nn::to_f64(&surrogate).unwrap()[0] - direct).abs() < 1e-10);
}

/// A Gaussian prior adds −φ/σ² to each particle's gradient.
#[test]
fn gaussian_prior_adds_its_gradient() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let plain = disc(2, Likelihood::Surrogate, 0.0);
    let mut with_prior = disc(2, Likelihood::Surrogate, 0.0);
    with_prior.config.prior_std = Some(2.0);
    let (o, a) = blob(10, 0.0, &mut rng);
    let seg = vec![(0..10).collect::<Vec<_>>()];
    let pairs = Pairs::new(&o, &a, &seg);
    let (g0, _) = plain.grad_log_posterior(&pairs, &pairs).unwrap();
    let (g1, _) = with_prior.grad_log_posterior(&pairs, &pairs).unwrap();
    let phi = plain.nets.particles().unwrap();
    for k in 0..2 {
        for i in 0..phi[k].len() {
            assert!((g1[k][i] - (g0[k][i] - phi[k][i] / 4.0)).abs() < 1e-12);
        }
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

#[test]
fn resuming_from_a_corrupt_checkpoint_fails_clearly() {
    let task = task_by_name("hopper").unwrap();
    let out = scratch("corrupt");
    let opts = TrainOptions {
        seed: 1,
        out: out.clone(),
        resume: false,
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

/// A short seeded GAIL run (K = 1) on Hopper raises the true return.
#[test]
fn short_gail_run_on_hopper_raises_the_true_return() {
    let task = task_by_name("hopper").unwrap();
    let demos = demos();
    let preset = zoo::preset::preset("Hopper-v5");
    let mut config = preset.imitation_config(Algo::Gail);
    config.iterations = 25;
    let mut trainer = zoo::imitation::trainer::Trainer::new(task, &demos, config, 0, 2).unwrap();
    let score = |t: &zoo::imitation::trainer::Trainer| {
        let actor =
            zoo::eval::PolicyActor { policy: t.agent.policy_weights().unwrap(), norm: t.agent.obs_norm.clone() };
        zoo::eval::evaluate(task, &actor, 10, 77, true, 2).unwrap().mean
    };
    let before = score(&trainer);
    for _ in 0..25 {
        trainer.iterate().unwrap();
    }
    let after = score(&trainer);
    println!("true return over 10 stochastic episodes: {before:.1} -> {after:.1}");
    assert!(after > 2.0 * before && after > before + 50.0, "{before} -> {after}");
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
