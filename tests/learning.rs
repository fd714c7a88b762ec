//! A short seeded TRPO run on Hopper's true reward improves the policy.

use candle_core::DType;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use zoo::envs::task_by_name;
use zoo::eval::{PolicyActor, evaluate};
use zoo::rl::{Agent, AgentConfig, Sampler};

#[test]
fn short_trpo_run_on_hopper_raises_the_return() {
    let task = task_by_name("hopper").unwrap();
    let spec = task.spec();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let config = AgentConfig { state_dependent_std: false, gamma: 0.99, ..AgentConfig::default() };
    let mut agent = Agent::new(spec.obs_dim, spec.act_dim, config, DType::F32, &mut rng).unwrap();
    let mut sampler = Sampler::new(task, 8, 2, 0).unwrap();
    let score = |agent: &Agent| {
        let actor = PolicyActor { policy: agent.policy_weights().unwrap(), norm: agent.obs_norm.clone() };
        evaluate(task, &actor, 10, 500, true, 2).unwrap().mean
    };
    let before = score(&agent);
    let mut accepted = 0;
    for _ in 0..15 {
        let rollout = sampler.collect(&agent.policy_weights().unwrap(), &agent.obs_norm, 2000).unwrap();
        let stats = agent.update(&rollout, &rollout.rewards, &mut rng).unwrap();
        accepted += usize::from(stats.trpo.step_fraction.is_some());
        assert!(stats.trpo.kl <= 1.5 * agent.config.trpo.max_kl);
    }
    let after = score(&agent);
    println!("stochastic-policy return over 10 episodes: {before:.1} -> {after:.1}; {accepted}/15 steps accepted");
    assert!(accepted >= 10);
    assert!(after > 2.0 * before && after > before + 50.0, "{before} -> {after}");
}
