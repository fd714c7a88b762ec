//! Env behaviour beyond the traces: names, dimensions, reset noise, the time limit, bad input.

use zoo::envs::{ENV_IDS, Env, EnvError, make, task_by_name};

#[test]
fn names_resolve_and_unknown_names_list_the_valid_ones() {
    for (name, id) in [
        ("hopper", "Hopper-v5"),
        ("Hopper-v5", "Hopper-v5"),
        ("walker2d", "Walker2d-v5"),
        ("half_cheetah", "HalfCheetah-v5"),
        ("HalfCheetah-v5", "HalfCheetah-v5"),
        ("ANT", "Ant-v5"),
        ("humanoid-v5", "Humanoid-v5"),
    ] {
        assert_eq!(task_by_name(name).unwrap().spec().id, id, "{name}");
    }
    let err = task_by_name("hoper").err().unwrap();
    let message = err.to_string();
    assert!(matches!(err, EnvError::UnknownEnv { .. }));
    for valid in ["hopper", "walker2d", "halfcheetah", "ant", "humanoid"] {
        assert!(message.contains(valid), "{message}");
    }
    assert!(message.contains("'hoper'"), "{message}");
}

/// Dimensions, timing and bounds from ENV_SPECS §1 (read off Gymnasium's live objects).
#[test]
fn dimensions_timing_and_bounds_match_gymnasium() {
    let expected = [
        ("Hopper-v5", 11, 3, 0.008, 1.0, 6, 6),
        ("Walker2d-v5", 17, 6, 0.008, 1.0, 9, 9),
        ("HalfCheetah-v5", 17, 6, 0.05, 1.0, 9, 9),
        ("Ant-v5", 105, 8, 0.05, 1.0, 15, 14),
        ("Humanoid-v5", 348, 17, 0.015, 0.4f32 as f64, 24, 23),
    ];
    for (id, obs_dim, act_dim, dt, bound, nq, nv) in expected {
        let mut env = make(id).unwrap();
        assert_eq!(env.spec().obs_dim, obs_dim, "{id}");
        assert_eq!(env.spec().act_dim, act_dim, "{id}");
        assert!((env.dt() - dt).abs() < 1e-15, "{id}: dt {}", env.dt());
        assert_eq!(env.spec().max_episode_steps, 1000);
        assert!(env.action_low().iter().all(|&l| l == -bound), "{id}: {:?}", env.action_low());
        assert!(env.action_high().iter().all(|&h| h == bound), "{id}: {:?}", env.action_high());
        assert_eq!(env.data().qpos().len(), nq, "{id}");
        assert_eq!(env.data().qvel().len(), nv, "{id}");
        assert_eq!(env.reset(Some(3)).len(), obs_dim);
    }
}

/// Reset noise: qpos ~ init + U(-c, c); qvel ~ U(-c, c) or c·N(0, 1) (ENV_SPECS §6), checked
/// against the moments of those distributions over many resets.
#[test]
fn reset_noise_has_the_specified_distribution() {
    // (id, c, qvel noise is normal)
    for (id, c, normal) in [
        ("Hopper-v5", 5e-3, false),
        ("Walker2d-v5", 5e-3, false),
        ("HalfCheetah-v5", 0.1, true),
        ("Ant-v5", 0.1, true),
        ("Humanoid-v5", 1e-2, false),
    ] {
        let mut env = make(id).unwrap();
        let init: Vec<f64> = env.model().qpos0().to_vec();
        let resets = 400;
        let (mut pos, mut vel) = (Vec::new(), Vec::new());
        for r in 0..resets {
            env.reset(Some(1000 + r));
            pos.extend(env.data().qpos().iter().zip(&init).map(|(q, q0)| q - q0));
            vel.extend_from_slice(env.data().qvel());
        }
        assert!(pos.iter().all(|d| d.abs() <= c), "{id}: qpos noise outside [-c, c]");
        let moments = |v: &[f64]| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            (mean, v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64)
        };
        let (mean, var) = moments(&pos);
        let uniform_var = c * c / 3.0;
        // Standard errors: mean ~ sqrt(var/n), variance ~ var·sqrt(0.8/n) for a uniform.
        let n = pos.len() as f64;
        assert!(mean.abs() < 5.0 * (uniform_var / n).sqrt(), "{id}: qpos noise mean {mean}");
        assert!((var - uniform_var).abs() < 5.0 * uniform_var * (0.8 / n).sqrt(), "{id}: qpos var {var}");

        let (mean, var) = moments(&vel);
        let n = vel.len() as f64;
        let (expected_var, var_se) =
            if normal { (c * c, c * c * (2.0 / n).sqrt()) } else { (uniform_var, uniform_var * (0.8 / n).sqrt()) };
        assert!(mean.abs() < 5.0 * (expected_var / n).sqrt(), "{id}: qvel noise mean {mean}");
        assert!((var - expected_var).abs() < 5.0 * var_se, "{id}: qvel var {var}, expected {expected_var}");
        if !normal {
            assert!(vel.iter().all(|v| v.abs() <= c), "{id}: uniform qvel noise outside [-c, c]");
        } else {
            assert!(vel.iter().any(|v| v.abs() > 2.0 * c), "{id}: normal noise never leaves 2c");
        }
    }
}

#[test]
fn reset_is_deterministic_per_seed() {
    let mut env = make("ant").unwrap();
    let a = env.reset(Some(7)).to_vec();
    let b = env.reset(Some(8)).to_vec();
    let c = env.reset(Some(7)).to_vec();
    assert_eq!(a, c);
    assert_ne!(a, b);
    // Without a seed the generator continues, so two unseeded resets differ.
    let d = env.reset(None).to_vec();
    let e = env.reset(None).to_vec();
    assert_ne!(d, e);
}

/// HalfCheetah never terminates, so its episode ends only by the 1000-step time limit.
#[test]
fn time_limit_truncates_at_step_1000() {
    let mut env = make("halfcheetah").unwrap();
    env.reset(Some(0));
    let zero = vec![0.0; 6];
    for t in 1..=1000 {
        let step = env.step(&zero).unwrap();
        assert!(!step.terminated);
        assert_eq!(step.truncated, t == 1000, "step {t}");
    }
    env.reset(Some(1));
    assert!(!env.step(&zero).unwrap().truncated, "reset restarts the time limit");
}

/// Like Gymnasium, the env applies an out-of-range action unclipped to data.ctrl (MuJoCo clamps
/// the force) and charges its full control cost.
#[test]
fn out_of_range_actions_are_not_clipped() {
    let mut env = make("hopper").unwrap();
    env.reset(Some(0));
    env.step(&[2.0, -3.0, 0.5]).unwrap();
    assert_eq!(env.data().ctrl(), &[2.0, -3.0, 0.5]);
    let ctrl = env.info().get("reward_ctrl")[0];
    assert!((ctrl + 1e-3 * (4.0 + 9.0 + 0.25)).abs() < 1e-15);
}

#[test]
fn bad_actions_are_rejected_and_leave_the_env_unchanged() {
    for id in ENV_IDS {
        let mut env = make(id).unwrap();
        let act_dim = env.spec().act_dim;
        env.reset(Some(0));
        let before = env.obs().to_vec();
        let err = env.step(&vec![0.0; act_dim + 1]).unwrap_err();
        assert_eq!(err, EnvError::ActionLength { env: env.spec().id, expected: act_dim, got: act_dim + 1 });
        assert!(err.to_string().contains(&format!("expected {act_dim}")), "{err}");
        assert!(env.step(&[]).is_err());
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut action = vec![0.0; act_dim];
            action[act_dim - 1] = bad;
            let err = env.step(&action).unwrap_err();
            assert!(matches!(err, EnvError::ActionNotFinite { index, .. } if index == act_dim - 1), "{err}");
            assert!(err.to_string().contains("finite"), "{err}");
        }
        assert_eq!(env.obs(), &before[..], "{id}: a rejected action moved the env");
        assert_eq!(env.elapsed_steps(), 0);
    }
}

#[test]
fn reset_to_state_rejects_wrong_lengths() {
    let mut env = make("hopper").unwrap();
    let err = env.reset_to_state(&[0.0; 5], &[0.0; 6]).unwrap_err();
    assert!(err.to_string().contains("qpos has 5 elements, expected 6"), "{err}");
    let err = env.reset_to_state(&[0.0; 6], &[0.0; 7]).unwrap_err();
    assert!(err.to_string().contains("qvel has 7 elements, expected 6"), "{err}");
}
