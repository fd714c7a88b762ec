//! Generalised advantage estimation (Schulman et al. 2016).

/// GAE with `(γ, λ)` over a time-major batch of `n_envs` parallel streams (index `t * n_envs + i`).
///
/// `next_values[k]` is V of the state that followed step k: the next observation, the final
/// observation of an episode cut by the time limit, or the state at the end of the batch.
/// A `terminated` step has no future (its next value is ignored); a `done` step (terminated or
/// truncated) stops the advantage from flowing back across the episode boundary.
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    next_values: &[f64],
    terminated: &[bool],
    done: &[bool],
    n_envs: usize,
    (gamma, lambda): (f64, f64),
) -> Vec<f64> {
    let n = rewards.len();
    assert!(values.len() == n && next_values.len() == n && terminated.len() == n && done.len() == n);
    assert_eq!(n % n_envs, 0, "the batch must hold the same number of steps for every env");
    let mut adv = vec![0.0; n];
    for i in 0..n_envs {
        let mut running = 0.0;
        for t in (0..n / n_envs).rev() {
            let k = t * n_envs + i;
            let future = if terminated[k] { 0.0 } else { gamma * next_values[k] };
            let delta = rewards[k] + future - values[k];
            if done[k] {
                running = 0.0;
            }
            running = delta + gamma * lambda * running;
            adv[k] = running;
        }
    }
    adv
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One env, five steps: an episode that terminates at step 1, then one cut by the time limit
    /// at step 3 (bootstrapped from its final observation's value 10), then a step at the batch
    /// end (bootstrapped from the next state's value 4). Worked by hand with γ = 0.5, λ = 0.5.
    #[test]
    fn hand_computed_boundaries_and_bootstrapping() {
        let rewards = [1.0, 2.0, 3.0, 4.0, 5.0];
        let values = [0.5, 1.0, 1.5, 2.0, 2.5];
        // next value of step 0 is V(s1) = 1.0; step 1 terminates (ignored, 99);
        // step 2 -> V(s3) = 2.0; step 3 truncated -> V(final) = 10; step 4 -> V(s_end) = 4.
        let next_values = [1.0, 99.0, 2.0, 10.0, 4.0];
        let terminated = [false, true, false, false, false];
        let done = [false, true, false, true, false];
        let adv = gae(&rewards, &values, &next_values, &terminated, &done, 1, (0.5, 0.5));
        // deltas: d0 = 1 + 0.5·1 − 0.5 = 1; d1 = 2 − 1 = 1; d2 = 3 + 0.5·2 − 1.5 = 2.5;
        //         d3 = 4 + 0.5·10 − 2 = 7; d4 = 5 + 0.5·4 − 2.5 = 4.5
        // A4 = 4.5; A3 = 7 (episode ends); A2 = 2.5 + 0.25·7 = 4.25; A1 = 1; A0 = 1 + 0.25·1 = 1.25
        let expected = [1.25, 1.0, 4.25, 7.0, 4.5];
        for (a, e) in adv.iter().zip(expected) {
            assert!((a - e).abs() < 1e-12, "{adv:?}");
        }
    }

    /// Two interleaved envs give the same advantages as each env alone.
    #[test]
    fn streams_are_independent() {
        let r = [1.0, -1.0, 2.0, -2.0, 3.0, -3.0];
        let v = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        let nv = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
        let term = [false, false, false, true, false, false];
        let adv = gae(&r, &v, &nv, &term, &term, 2, (0.9, 0.8));
        for i in 0..2 {
            let pick = |x: &[f64]| x.iter().skip(i).step_by(2).copied().collect::<Vec<_>>();
            let pick_b = |x: &[bool]| x.iter().skip(i).step_by(2).copied().collect::<Vec<_>>();
            let alone = gae(&pick(&r), &pick(&v), &pick(&nv), &pick_b(&term), &pick_b(&term), 1, (0.9, 0.8));
            assert_eq!(pick(&adv), alone);
        }
    }
}
