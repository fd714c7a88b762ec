//! TRPO's pieces against independent references: the Fisher-vector product against the
//! Gauss-Newton form Jᵀ M J v with J v by central finite differences, CG on an SPD system, KL
//! at θ_old, the line search, and a short run on Hopper.

use candle_core::{DType, Module, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use zoo::nn::policy::Dist;
use zoo::nn::{GaussianPolicy, Params, check_second_order_autodiff, matrix, to_f64};
use zoo::rl::{conjugate_gradient, fisher_vector_product, line_search};

fn random(n: usize, rng: &mut impl Rng) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// The policy head's raw outputs per row: [μ, log σ].
fn outputs(policy: &GaussianPolicy, obs: &Tensor) -> Tensor {
    let d = policy.dist(obs).unwrap();
    Tensor::cat(&[&d.mean, &d.log_std], 1).unwrap()
}

fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    num / den
}

/// For a Gaussian, the Fisher information in the head's outputs is diagonal: 1/σ² for each
/// mean and 2 for each log σ. So F = (1/B) Σ_b J_bᵀ M_b J_b, which we form without second-order
/// autodiff: J v by central differences, then Jᵀ (M J v) by one ordinary backward pass.
fn gauss_newton_product(policy: &GaussianPolicy, params: &Params, obs: &Tensor, v: &[f64]) -> Vec<f64> {
    let theta = params.flatten().unwrap();
    let eps = 1e-5;
    let shifted = |sign: f64| {
        let t: Vec<f64> = theta.iter().zip(v).map(|(t, d)| t + sign * eps * d).collect();
        params.set_flat(&t).unwrap();
        to_f64(&outputs(policy, obs)).unwrap()
    };
    let (plus, minus) = (shifted(1.0), shifted(-1.0));
    params.set_flat(&theta).unwrap();
    let jv: Vec<f64> = plus.iter().zip(&minus).map(|(p, m)| (p - m) / (2.0 * eps)).collect();

    let out = outputs(policy, obs);
    let (rows, width) = out.dims2().unwrap();
    let a = width / 2;
    let log_std = to_f64(&policy.dist(obs).unwrap().log_std).unwrap();
    let mut w = vec![0.0; rows * width];
    for r in 0..rows {
        for j in 0..a {
            w[r * width + j] = jv[r * width + j] / (2.0 * log_std[r * a + j]).exp() / rows as f64;
            w[r * width + a + j] = 2.0 * jv[r * width + a + j] / rows as f64;
        }
    }
    let w = matrix(&w, rows, width, DType::F64).unwrap();
    let grads = (out * w).unwrap().sum_all().unwrap().backward().unwrap();
    params.flat_grad(&grads).unwrap()
}

#[test]
fn fisher_vector_product_matches_gauss_newton_in_f64() {
    for state_dependent in [true, false] {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let policy = GaussianPolicy::new(5, 3, &[16, 16], state_dependent, DType::F64, &mut rng).unwrap();
        let params = Params::new(policy.named_vars());
        // Move away from the near-constant initial head so the test sees real curvature.
        let theta: Vec<f64> = params.flatten().unwrap().iter().map(|t| t + rng.random_range(-0.3..0.3)).collect();
        params.set_flat(&theta).unwrap();
        let obs = matrix(&random(40 * 5, &mut rng), 40, 5, DType::F64).unwrap();
        let old = policy.dist(&obs).unwrap().detach();
        for trial in 0..3 {
            let v = random(params.len(), &mut rng);
            let fvp = fisher_vector_product(&policy, &params, &obs, &old, &v).unwrap();
            let reference = gauss_newton_product(&policy, &params, &obs, &v);
            let err = relative_error(&fvp, &reference);
            println!("state-dependent {state_dependent}, trial {trial}: relative error {err:.3e}");
            assert!(err <= 1e-6, "relative error {err}");
            assert!(fvp.iter().map(|x| x.abs()).sum::<f64>() > 1e-3, "FVP must not vanish");
        }
    }
}

#[test]
fn fisher_vector_product_in_f32_is_close() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let policy64 = GaussianPolicy::new(4, 2, &[8], true, DType::F64, &mut rng).unwrap();
    let params64 = Params::new(policy64.named_vars());
    let theta: Vec<f64> = params64.flatten().unwrap().iter().map(|t| t + rng.random_range(-0.3..0.3)).collect();
    params64.set_flat(&theta).unwrap();
    let policy32 = GaussianPolicy::new(4, 2, &[8], true, DType::F32, &mut rng).unwrap();
    let params32 = Params::new(policy32.named_vars());
    params32.set_flat(&theta).unwrap();
    let obs_data = random(30 * 4, &mut rng);
    let v = random(params64.len(), &mut rng);
    let fvp = |policy: &GaussianPolicy, params: &Params, dtype| {
        let obs = matrix(&obs_data, 30, 4, dtype).unwrap();
        let old = policy.dist(&obs).unwrap().detach();
        fisher_vector_product(policy, params, &obs, &old, &v).unwrap()
    };
    let err = relative_error(&fvp(&policy32, &params32, DType::F32), &fvp(&policy64, &params64, DType::F64));
    assert!(err < 1e-5, "F32 relative error {err}");
}

#[test]
fn kl_is_zero_with_zero_gradient_at_theta_old() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let policy = GaussianPolicy::new(6, 2, &[10, 10], true, DType::F64, &mut rng).unwrap();
    let params = Params::new(policy.named_vars());
    let obs = matrix(&random(25 * 6, &mut rng), 25, 6, DType::F64).unwrap();
    let old: Dist = policy.dist(&obs).unwrap().detach();
    let kl = old.kl(&policy.dist(&obs).unwrap()).unwrap().mean_all().unwrap();
    assert!(kl.to_scalar::<f64>().unwrap().abs() < 1e-15);
    let grad = params.flat_grad(&kl.backward().unwrap()).unwrap();
    assert!(grad.iter().all(|g| g.abs() < 1e-14), "max |grad| {}", grad.iter().fold(0.0f64, |m, g| m.max(g.abs())));
}

/// KL against the closed form for two 1-D Gaussians.
#[test]
fn kl_and_log_prob_match_closed_forms() {
    let t = |v: &[f64]| Tensor::from_slice(v, (1, v.len()), &candle_core::Device::Cpu).unwrap();
    let p = Dist { mean: t(&[0.3, -1.0]), log_std: t(&[0.1, -0.5]) };
    let q = Dist { mean: t(&[-0.2, 0.5]), log_std: t(&[-0.3, 0.2]) };
    let closed =
        |m1: f64, s1: f64, m2: f64, s2: f64| (s2 / s1).ln() + (s1 * s1 + (m1 - m2).powi(2)) / (2.0 * s2 * s2) - 0.5;
    let expected = closed(0.3, 0.1f64.exp(), -0.2, (-0.3f64).exp()) + closed(-1.0, (-0.5f64).exp(), 0.5, 0.2f64.exp());
    let kl = to_f64(&p.kl(&q).unwrap()).unwrap()[0];
    assert!((kl - expected).abs() < 1e-12, "{kl} vs {expected}");

    let a = t(&[0.0, 0.0]);
    let logp = to_f64(&p.log_prob(&a).unwrap()).unwrap()[0];
    let normal =
        |x: f64, m: f64, s: f64| -0.5 * ((x - m) / s).powi(2) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
    let expected = normal(0.0, 0.3, 0.1f64.exp()) + normal(0.0, -1.0, (-0.5f64).exp());
    assert!((logp - expected).abs() < 1e-12);
}

#[test]
fn conjugate_gradient_solves_a_random_spd_system() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 30;
    let b_mat: Vec<f64> = random(n * n, &mut rng);
    // A = BᵀB + I is SPD.
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] =
                (0..n).map(|k| b_mat[k * n + i] * b_mat[k * n + j]).sum::<f64>() + if i == j { 1.0 } else { 0.0 };
        }
    }
    let x_true = random(n, &mut rng);
    let mul = |v: &[f64]| -> Vec<f64> { (0..n).map(|i| (0..n).map(|j| a[i * n + j] * v[j]).sum()).collect() };
    let rhs = mul(&x_true);
    let x = conjugate_gradient(|v| Ok(mul(v)), &rhs, 200, 1e-20).unwrap();
    assert!(relative_error(&x, &x_true) < 1e-8, "{}", relative_error(&x, &x_true));
}

#[test]
fn line_search_rejects_steps_that_break_the_kl_bound() {
    let theta_old = vec![1.0, 2.0];
    let step = vec![1.0, 1.0];
    // KL grows with the step; even the smallest fraction tried (2^-9) breaks 1.5·max_kl.
    let mut tried = Vec::new();
    let result = line_search(&theta_old, &step, 0.0, 1e-6, 10, |theta| {
        let frac = theta[0] - 1.0;
        tried.push(frac);
        Ok((1.0, frac))
    })
    .unwrap();
    assert!(result.is_none());
    assert_eq!(tried.len(), 10);
    assert_eq!(tried[9], 0.5f64.powi(9));

    // Within the bound but no improvement: also rejected. A NaN surrogate too.
    assert!(line_search(&theta_old, &step, 5.0, 1.0, 10, |_| Ok((4.0, 0.0))).unwrap().is_none());
    assert!(line_search(&theta_old, &step, 0.0, 1.0, 10, |_| Ok((f64::NAN, 0.0))).unwrap().is_none());

    // The first fraction that satisfies both is taken: here KL = frac², bound 1.5·0.1.
    let zoo::rl::trpo::Accepted { fraction: frac, theta, kl, .. } =
        line_search(&theta_old, &step, 0.0, 0.1, 10, |t| Ok((1.0, (t[0] - 1.0).powi(2)))).unwrap().unwrap();
    assert_eq!(frac, 0.25);
    assert_eq!(theta, vec![1.25, 2.25]);
    assert_eq!(kl, 0.0625);
}

#[test]
fn trpo_step_keeps_the_policy_when_it_cannot_improve() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let policy = GaussianPolicy::new(3, 2, &[8], true, DType::F64, &mut rng).unwrap();
    let params = Params::new(policy.named_vars());
    let before = params.flatten().unwrap();
    let obs = matrix(&random(50 * 3, &mut rng), 50, 3, DType::F64).unwrap();
    let actions = matrix(&random(50 * 2, &mut rng), 50, 2, DType::F64).unwrap();
    let zero_adv = Tensor::zeros(50, DType::F64, &candle_core::Device::Cpu).unwrap();
    let stats = zoo::rl::trpo_step(&policy, &obs, &actions, &zero_adv, &Default::default()).unwrap();
    assert_eq!(stats.step_fraction, None);
    assert_eq!(params.flatten().unwrap(), before);

    // With real advantages it steps, within the KL bound.
    let adv = Tensor::from_vec(random(50, &mut rng), 50, &candle_core::Device::Cpu).unwrap();
    let stats = zoo::rl::trpo_step(&policy, &obs, &actions, &adv, &Default::default()).unwrap();
    assert!(stats.step_fraction.is_some());
    assert!(stats.kl > 0.0 && stats.kl <= 0.015, "kl {}", stats.kl);
    assert!(stats.surrogate_gain > 0.0);
    assert_ne!(params.flatten().unwrap(), before);
    let _ = policy.net.forward(&obs).unwrap();
}

#[test]
fn second_order_autodiff_is_enabled_for_the_tests() {
    check_second_order_autodiff().expect("cargo test must run with CANDLE_GRAD_DO_NOT_DETACH=1 (.cargo/config.toml)");
}

/// Run in a child process without CANDLE_GRAD_DO_NOT_DETACH: the FVP refuses to return a
/// silently wrong (zero) product.
#[test]
fn fvp_reports_missing_second_order_autodiff() {
    if std::env::var("ZOO_FVP_CHILD").is_ok() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let policy = GaussianPolicy::new(2, 1, &[4], true, DType::F64, &mut rng).unwrap();
        let params = Params::new(policy.named_vars());
        let obs = matrix(&[0.1, 0.2, 0.3, 0.4], 2, 2, DType::F64).unwrap();
        let old = policy.dist(&obs).unwrap().detach();
        let err = fisher_vector_product(&policy, &params, &obs, &old, &vec![1.0; params.len()]).unwrap_err();
        assert!(err.to_string().contains("CANDLE_GRAD_DO_NOT_DETACH"), "{err}");
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "fvp_reports_missing_second_order_autodiff", "--nocapture"])
        .env("ZOO_FVP_CHILD", "1")
        .env_remove("CANDLE_GRAD_DO_NOT_DETACH")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "child failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("1 passed"), "{stdout}");
}

/// The fused value fit takes the same Adam steps, bit for bit, as the same fit written with
/// candle's own ops through the net's variables (the code it replaced).
#[test]
fn value_fit_is_bit_identical_to_the_candle_op_fit() {
    use rand::seq::SliceRandom;
    let net = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        zoo::nn::Mlp::new(11, &[100, 100], 1, 1.0, DType::F32, &mut rng).unwrap()
    };
    let obs: Vec<f64> = (0..300 * 11).map(|i| ((i as f64) * 0.37).sin()).collect();
    let targets: Vec<f64> = (0..300).map(|i| ((i as f64) * 0.11).cos() * 3.0).collect();
    let x = zoo::nn::matrix(&obs, 300, 11, DType::F32).unwrap();

    let fused = net(4);
    let mut adam = zoo::nn::Adam::new(zoo::nn::Params::new(fused.named_vars()).len(), 1e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    zoo::rl::value::fit_value(&fused, &mut adam, &x, &targets, 3, 64, &mut rng).unwrap();

    let reference = net(4);
    let params = zoo::nn::Params::new(reference.named_vars());
    let mut adam = zoo::nn::Adam::new(params.len(), 1e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let t = Tensor::from_slice(&targets, (300, 1), &zoo::nn::DEVICE).unwrap().to_dtype(DType::F32).unwrap();
    let mut order: Vec<u32> = (0..300).collect();
    for _ in 0..3 {
        order.shuffle(&mut rng);
        for chunk in order.chunks(64) {
            let idx = Tensor::new(chunk, &zoo::nn::DEVICE).unwrap();
            let pred = reference.forward(&x.index_select(&idx, 0).unwrap()).unwrap();
            let loss = (pred - t.index_select(&idx, 0).unwrap()).unwrap().sqr().unwrap().mean_all().unwrap();
            let grad = params.flat_grad(&loss.backward().unwrap()).unwrap();
            let mut theta = params.flatten().unwrap();
            adam.descend(&mut theta, &grad);
            params.set_flat(&theta).unwrap();
        }
    }
    let got = zoo::nn::Params::new(fused.named_vars()).flatten().unwrap();
    assert_eq!(got, params.flatten().unwrap());
    assert_ne!(got, zoo::nn::Params::new(net(4).named_vars()).flatten().unwrap(), "the fit moved the net");
}
