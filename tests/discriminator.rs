//! The discriminator particles against direct computations from their logits, and their
//! gradients against finite differences.

use candle_core::DType;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use zoo::imitation::discriminator::{DiscConfig, Discriminator, Likelihood, Pairs};
use zoo::nn::inference::MlpWeights;

fn disc(k: usize, likelihood: Likelihood, entropy_bonus: f64) -> Discriminator {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let config = DiscConfig { particles: k, hidden: vec![16, 16], likelihood, entropy_bonus, ..DiscConfig::default() };
    Discriminator::new(3, 2, config, DType::F64, &mut rng).unwrap()
}

/// The largest absolute difference between a and b, as a fraction of b's largest magnitude.
fn max_relative_error(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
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
            MlpWeights::new(layers, vec![5, 16, 16, 1]).forward(&rows)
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

/// The mean Bernoulli entropy of each particle's σ(l) over every pair, written from
/// H(p) = −p ln p − (1 − p) ln(1 − p).
fn mean_entropy(logits: &[f64]) -> f64 {
    let h = |l: f64| {
        let p = 1.0 / (1.0 + (-l).exp());
        -p * p.ln() - (1.0 - p) * (1.0 - p).ln()
    };
    logits.iter().map(|&l| h(l)).sum::<f64>() / logits.len() as f64
}

/// Vanilla GAIL's per-class means: each class's log-likelihood is averaged over its pairs, so
/// 40 agent pairs weigh as much as 4 expert pairs (the summed form lets the agent class
/// outweigh the expert's 10 to 1). The entropy bonus is the Bernoulli entropy's mean over all
/// pairs.
#[test]
fn class_means_balance_unequal_classes_and_the_entropy_bonus_is_the_bernoulli_entropy() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let bonus = 0.1;
    let mut d = disc(2, Likelihood::Surrogate, bonus);
    d.config.class_means = true;
    let (ao, aa) = blob(40, -0.5, &mut rng);
    let (eo, ea) = blob(4, 0.5, &mut rng);
    d.update_norm(&ao, &aa);
    d.update_norm(&eo, &ea);
    let (sa, se) = (vec![(0..40).collect::<Vec<_>>()], vec![(0..4).collect::<Vec<_>>()]);
    let (agent, expert) = (Pairs::new(&ao, &aa, &sa), Pairs::new(&eo, &ea, &se));
    let ours = zoo::nn::to_f64(&d.objective(&agent, &expert).unwrap().0).unwrap();
    let (la, le) = (particle_logits(&d, &ao, &aa), particle_logits(&d, &eo, &ea));
    for k in 0..2 {
        let mean_agent = la[k].iter().map(|&l| -softplus(l)).sum::<f64>() / 40.0;
        let mean_expert = le[k].iter().map(|&l| -softplus(-l)).sum::<f64>() / 4.0;
        let all: Vec<f64> = la[k].iter().chain(&le[k]).copied().collect();
        let direct = mean_agent + mean_expert + bonus * mean_entropy(&all);
        assert!((ours[k] - direct).abs() < 1e-10, "particle {k}: {} vs {direct}", ours[k]);
        let summed = 40.0 * mean_agent + 4.0 * mean_expert + bonus * mean_entropy(&all);
        assert!((ours[k] - summed).abs() > 1.0, "the class means must not be the sums");
    }
    // Repeating the agent's pairs leaves the likelihood under class means as it was (the
    // entropy's mean over all pairs shifts with the mix, so it is left out here).
    d.config.entropy_bonus = 0.0;
    let once = zoo::nn::to_f64(&d.objective(&agent, &expert).unwrap().0).unwrap();
    let (ao2, aa2) = ([ao.clone(), ao.clone()].concat(), [aa.clone(), aa.clone()].concat());
    let sa2 = vec![(0..80).collect::<Vec<_>>()];
    let twice = zoo::nn::to_f64(&d.objective(&Pairs::new(&ao2, &aa2, &sa2), &expert).unwrap().0).unwrap();
    for k in 0..2 {
        assert!((twice[k] - once[k]).abs() < 1e-10);
    }
    // The presets: per-class means for vanilla GAIL only.
    for id in zoo::envs::ENV_IDS {
        let p = zoo::preset::preset(id);
        assert!(p.imitation_config(zoo::imitation::trainer::Algo::GailVanilla).disc.class_means, "{id}");
        assert!(!p.imitation_config(zoo::imitation::trainer::Algo::Bgail).disc.class_means, "{id}");
        assert!(!p.imitation_config(zoo::imitation::trainer::Algo::Gail).disc.class_means, "{id}");
    }
}

/// Eq. 19 on the agent's segments of a batch: each one's summed log-likelihood is weighed by
/// length / |segment|, so a 2-step and a 50-step segment of identical pairs count alike. A plain
/// sum would make the 2-step one dominate the log-sum-exp (log Σ exp ≈ its sum, 25 times less
/// negative than the other's).
///
/// The trainer weighs every agent segment, complete episodes too. Say the 2-step segment is an
/// episode that fell and ended inside the batch, and the 50-step one a piece cut at the batch's
/// edge: weighing only the piece would set the fall's raw sum against a piece standing for a whole
/// episode, and the fall would decide the log-sum-exp as surely as with no weights at all. Weighed
/// alike, the two count by their per-step likelihood, which is what tells agent from expert.
#[test]
fn eq19_weighs_pieces_of_episodes_so_their_length_does_not_decide() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let d = disc(2, Likelihood::LogSumExp, 0.0);
    let (one_o, one_a) = blob(1, -0.3, &mut rng);
    let (ao, aa) = (one_o.repeat(52), one_a.repeat(52));
    let (eo, ea) = blob(6, 0.4, &mut rng);
    let agent_segments = vec![(0..2).collect::<Vec<_>>(), (2..52).collect()];
    let expert_segments = vec![vec![0, 1, 2], vec![3, 4, 5]];
    let length = 10.0;
    let agent = Pairs { piece_length: Some(length), ..Pairs::new(&ao, &aa, &agent_segments) };
    let expert = Pairs::new(&eo, &ea, &expert_segments);
    let ours = zoo::nn::to_f64(&d.objective(&agent, &expert).unwrap().0).unwrap();
    let (la, le) = (particle_logits(&d, &ao, &aa), particle_logits(&d, &eo, &ea));
    let lse = |v: &[f64]| v.iter().map(|x| x.exp()).sum::<f64>().ln();
    for k in 0..2 {
        let per_step = -softplus(la[k][0]);
        let fe: Vec<f64> = expert_segments.iter().map(|s| s.iter().map(|&i| -softplus(-le[k][i])).sum()).collect();
        // Both pieces stand for a 10-step episode at the same per-step likelihood.
        let direct = (2.0f64).ln() + length * per_step + lse(&fe);
        assert!((ours[k] - direct).abs() < 1e-10, "particle {k}: {} vs {direct}", ours[k]);
        let biased = lse(&[2.0 * per_step, 50.0 * per_step]) + lse(&fe);
        assert!((ours[k] - biased).abs() > 1e-3, "particle {k}: the pieces' raw sums decide");
        // Weighing only the cut piece: the complete 2-step episode still takes nearly all of the
        // log-sum-exp's weight, as with raw sums.
        let pieces_only = [2.0 * per_step, length * per_step];
        let weight_of_fall = (pieces_only[0] - lse(&pieces_only)).exp();
        assert!(weight_of_fall > 0.9, "particle {k}: the fall weighs {weight_of_fall} (per step {per_step})");
    }
}

/// Each particle's ∇ log p(φ | data) against central differences of its objective plus the
/// log prior, in F64, with the entropy bonus on: for the surrogate, its class means, and eq. 19
/// over pieces.
#[test]
fn grad_log_posterior_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (ao, aa) = blob(12, -0.4, &mut rng);
    let (eo, ea) = blob(9, 0.4, &mut rng);
    let agent_segments = vec![(0..3).collect::<Vec<_>>(), (3..12).collect()];
    let expert_segments = vec![(0..4).collect::<Vec<_>>(), (4..9).collect()];
    let agent = Pairs { piece_length: Some(6.0), ..Pairs::new(&ao, &aa, &agent_segments) };
    let expert = Pairs::new(&eo, &ea, &expert_segments);
    let sigma = 1.5;
    // The last case adds a gradient penalty, whose gradient goes through a second backward pass.
    for (likelihood, class_means, penalty) in [
        (Likelihood::Surrogate, false, None),
        (Likelihood::Surrogate, true, None),
        (Likelihood::LogSumExp, false, None),
        (Likelihood::Surrogate, false, Some(0.7)),
    ] {
        let mut d = disc(3, likelihood, 0.2);
        d.config.class_means = class_means;
        d.config.gradient_penalty = penalty;
        d.config.prior_std = Some(sigma);
        d.update_norm(&ao, &aa);
        d.update_norm(&eo, &ea);
        let (grads, _) = d.grad_log_posterior(&agent, &expert).unwrap();
        let base = d.nets.particles().unwrap();
        let log_posterior = |d: &mut Discriminator, particles: &[Vec<f64>], k: usize| -> f64 {
            d.nets.set_particles(particles).unwrap();
            let objective = zoo::nn::to_f64(&d.objective(&agent, &expert).unwrap().0).unwrap()[k];
            objective - particles[k].iter().map(|p| p * p).sum::<f64>() / (2.0 * sigma * sigma)
        };
        let h = 1e-5;
        let mut worst: f64 = 0.0;
        for k in 0..3 {
            for i in (0..base[k].len()).step_by(7) {
                let mut plus = base.clone();
                plus[k][i] += h;
                let mut minus = base.clone();
                minus[k][i] -= h;
                let fd = (log_posterior(&mut d, &plus, k) - log_posterior(&mut d, &minus, k)) / (2.0 * h);
                let err = (fd - grads[k][i]).abs() / (1.0 + fd.abs());
                worst = worst.max(err);
                assert!(
                    err < 1e-6,
                    "{likelihood:?} class_means={class_means} penalty={penalty:?} particle {k} coord {i}: fd {fd} vs {}",
                    grads[k][i]
                );
            }
        }
        println!("{likelihood:?} class_means={class_means} penalty={penalty:?}: worst relative error {worst:.2e}");
    }
}

/// The gradient penalty, where agent and expert pairs coincide so that every point between
/// them is the pair itself: the objective falls by λ·n·mean_i (‖∇ₓ l_k(x_i)‖ − 1)² for each
/// particle, with the input gradient taken by finite differences of the logits.
#[test]
fn gradient_penalty_is_the_input_gradients_distance_from_unit_norm() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (obs, act) = blob(10, 0.2, &mut rng);
    let segments = vec![(0..10).collect::<Vec<_>>()];
    let pairs = Pairs::new(&obs, &act, &segments);
    let lambda = 2.5;
    let mut d = disc(3, Likelihood::Surrogate, 0.0);
    // An identity normaliser (std = sqrt(var + 1e-8) = 1), so raw and normalised gradients agree.
    d.norm.mean = vec![0.0; 5];
    d.norm.var = vec![1.0 - 1e-8; 5];
    let plain = zoo::nn::to_f64(&d.objective(&pairs, &pairs).unwrap().0).unwrap();
    d.config.gradient_penalty = Some(lambda);
    let penalised = zoo::nn::to_f64(&d.objective(&pairs, &pairs).unwrap().0).unwrap();
    let h = 1e-6;
    let mut penalty = [0.0; 3];
    for i in 0..10 {
        let mut grad = [[0.0; 5]; 3];
        for j in 0..5 {
            let at = |delta: f64| {
                let (mut o, mut a) = (obs[i * 3..i * 3 + 3].to_vec(), act[i * 2..i * 2 + 2].to_vec());
                if j < 3 {
                    o[j] += delta
                } else {
                    a[j - 3] += delta
                }
                d.particle_logits(&o, &a).unwrap()
            };
            let (plus, minus) = (at(h), at(-h));
            for k in 0..3 {
                grad[k][j] = (plus[k] - minus[k]) / (2.0 * h);
            }
        }
        for k in 0..3 {
            let norm = grad[k].iter().map(|g| g * g).sum::<f64>().sqrt();
            penalty[k] += (norm - 1.0).powi(2) / 10.0;
        }
    }
    for k in 0..3 {
        let expected = plain[k] - lambda * 10.0 * penalty[k];
        println!("particle {k}: penalty {:.6}, objective {:.6} vs {:.6}", penalty[k], penalised[k], expected);
        assert!(penalty[k] > 1e-3, "a penalty this small would not tell anything: {}", penalty[k]);
        assert!((penalised[k] - expected).abs() < 1e-6 * (1.0 + expected.abs()), "{} vs {expected}", penalised[k]);
    }
}

/// The fused forward and backward of the stacked particles against candle's own ops in F32
/// and against F64, at the real size (K = 5, 2×100 tanh on Hopper's 14 inputs): outputs and
/// gradients agree within f32 tolerance. (The F64 gradients meet finite differences in
/// `grad_log_posterior_matches_finite_differences`.)
#[test]
fn fused_particles_match_candle_ops_and_f64_within_f32_tolerance() {
    use zoo::nn::StackedMlp;
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (b, d) = (300, 14);
    let x: Vec<f64> = (0..b * d).map(|_| rng.sample::<f64, _>(StandardNormal)).collect();
    let c: Vec<f64> = (0..5 * b).map(|_| rng.sample::<f64, _>(StandardNormal)).collect();
    let run = |dtype: DType, fused: bool, particles: Option<&[Vec<f64>]>| {
        let mut r = ChaCha8Rng::seed_from_u64(11);
        let mut mlp = StackedMlp::new(5, d, &[100, 100], 1, 2f64.sqrt(), dtype, &mut r).unwrap();
        if let Some(p) = particles {
            mlp.set_particles(p).unwrap();
        }
        mlp.fused = fused;
        let xt = zoo::nn::matrix(&x, b, d, dtype).unwrap();
        let out = mlp.forward_shared(&xt).unwrap();
        assert_eq!(out.dims(), &[5, b, 1]);
        let weights =
            candle_core::Tensor::from_vec(c.clone(), (5, b, 1), &zoo::nn::DEVICE).unwrap().to_dtype(dtype).unwrap();
        let grads = (out.clone() * weights).unwrap().sum_all().unwrap().backward().unwrap();
        (zoo::nn::to_f64(&out).unwrap(), mlp.particle_grads(&grads).unwrap().concat(), mlp.particles().unwrap())
    };
    let (out32, g32, particles) = run(DType::F32, true, None);
    let (out_ref, g_ref, _) = run(DType::F32, false, Some(&particles));
    let (out64, g64, _) = run(DType::F64, true, Some(&particles));
    let report = [
        ("outputs vs candle ops", max_relative_error(&out32, &out_ref)),
        ("outputs vs f64", max_relative_error(&out32, &out64)),
        ("gradients vs candle ops", max_relative_error(&g32, &g_ref)),
        ("gradients vs f64", max_relative_error(&g32, &g64)),
    ];
    for (what, err) in report {
        println!("{what}: max error {err:.2e} of the largest magnitude");
        assert!(err < 1e-5, "{what}: {err}");
    }
    assert!(g32.iter().any(|&g| g != 0.0));
}

/// The gradient penalty's hand-written second-order op against candle's own ops differentiated
/// twice, in F32 at the off-policy size (K = 5, 2×100 tanh on Hopper's 15 inputs with the
/// absorbing indicator, 256 pairs a side, λ = 10), and against F64: the penalised objective and
/// ∇ log p(φ | data) agree within f32 tolerance.
#[test]
fn fused_gradient_penalty_matches_candle_ops_and_f64_within_f32_tolerance() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let (n, obs_dim, act_dim) = (256, 12, 3);
    let draw = |rng: &mut ChaCha8Rng, len: usize, centre: f64| -> Vec<f64> {
        (0..len).map(|_| centre + rng.sample::<f64, _>(StandardNormal)).collect()
    };
    let (ao, aa) = (draw(&mut rng, n * obs_dim, -0.3), draw(&mut rng, n * act_dim, -0.3));
    let (eo, ea) = (draw(&mut rng, n * obs_dim, 0.3), draw(&mut rng, n * act_dim, 0.3));
    let segments = vec![(0..n).collect::<Vec<_>>()];
    let (agent, expert) = (Pairs::new(&ao, &aa, &segments), Pairs::new(&eo, &ea, &segments));
    let run = |dtype: DType, fused: bool, particles: Option<&[Vec<f64>]>| {
        let mut r = ChaCha8Rng::seed_from_u64(14);
        let config = DiscConfig { gradient_penalty: Some(10.0), class_means: true, ..DiscConfig::default() };
        let mut d = Discriminator::new(obs_dim, act_dim, config, dtype, &mut r).unwrap();
        if let Some(p) = particles {
            d.nets.set_particles(p).unwrap();
        }
        d.nets.fused = fused;
        d.update_norm(&ao, &aa);
        d.update_norm(&eo, &ea);
        let objective = zoo::nn::to_f64(&d.objective(&agent, &expert).unwrap().0).unwrap();
        let (grads, _) = d.grad_log_posterior(&agent, &expert).unwrap();
        (objective, grads.concat(), d.nets.particles().unwrap())
    };
    let (obj32, g32, particles) = run(DType::F32, true, None);
    let (obj_ref, g_ref, _) = run(DType::F32, false, Some(&particles));
    let (obj64, g64, _) = run(DType::F64, true, Some(&particles));
    // Without the penalty the gradient differs by more than the tolerance: the test sees it.
    let g_plain = {
        let mut r = ChaCha8Rng::seed_from_u64(14);
        let mut d = Discriminator::new(
            obs_dim,
            act_dim,
            DiscConfig { class_means: true, ..DiscConfig::default() },
            DType::F64,
            &mut r,
        )
        .unwrap();
        d.nets.set_particles(&particles).unwrap();
        d.update_norm(&ao, &aa);
        d.update_norm(&eo, &ea);
        d.grad_log_posterior(&agent, &expert).unwrap().0.concat()
    };
    let report = [
        ("objective vs candle ops", max_relative_error(&obj32, &obj_ref)),
        ("objective vs f64", max_relative_error(&obj32, &obj64)),
        ("gradients vs candle ops", max_relative_error(&g32, &g_ref)),
        ("gradients vs f64", max_relative_error(&g32, &g64)),
    ];
    for (what, err) in report {
        println!("{what}: max error {err:.2e} of the largest magnitude");
        assert!(err < 1e-5, "{what}: {err}");
    }
    let penalty_share = max_relative_error(&g_plain, &g64);
    println!("the penalty moves the gradient by {penalty_share:.2e} of its largest magnitude");
    assert!(penalty_share > 1e-2, "{penalty_share}");
}
