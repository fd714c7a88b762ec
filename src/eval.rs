//! N-trajectory evaluation of a policy. Episode j starts from `reset(seed + j)`, so a seed
//! gives the same episodes however they are spread over threads.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::envs::{Env, EnvError, MujocoEnv, Task, mujoco_env::load_model};
use crate::nn::RunningNorm;
use crate::nn::inference::PolicyWeights;

/// Something that chooses actions from raw observations.
pub trait Actor: Sync {
    /// The mean action, or a sample when `noise` is given.
    fn act(&self, obs: &[f64], noise: Option<&mut ChaCha8Rng>) -> Result<Vec<f64>, String>;
}

/// A policy snapshot with its observation normaliser.
pub struct PolicyActor {
    pub policy: PolicyWeights,
    pub norm: RunningNorm,
}

impl PolicyActor {
    /// The task and policy (in F64, with its normaliser) of a checkpoint, an expert's or an
    /// imitator's; `shown` names it in errors.
    pub fn from_checkpoint(
        checkpoint: &crate::checkpoint::Checkpoint,
        shown: &str,
    ) -> anyhow::Result<(&'static dyn crate::envs::Task, Self)> {
        let env = checkpoint.meta("env").ok_or_else(|| anyhow::anyhow!("{shown}: no env in its metadata"))?;
        let task = crate::envs::task_by_name(env)?;
        let spec = task.spec();
        let agent =
            crate::rl::Agent::read_from(checkpoint, spec.obs_dim, spec.act_dim, candle_core::DType::F64, shown)?;
        Ok((task, Self { policy: agent.policy_weights()?, norm: agent.obs_norm }))
    }
}

/// The policy a checkpoint holds: an on-policy Gaussian, or an off-policy squashed Gaussian.
pub enum CheckpointPolicy {
    /// TRPO's: the mean action (or a sample), clipped by the env.
    Gaussian(PolicyActor),
    /// SAC's: tanh of the mean (or of a sample) on the env's bounds.
    Squashed(crate::rl::sac::SquashedActor),
}

impl CheckpointPolicy {
    /// The task and policy of a checkpoint (an expert's or an imitator's, on- or off-policy).
    pub fn from_checkpoint(
        checkpoint: &crate::checkpoint::Checkpoint,
        shown: &str,
    ) -> anyhow::Result<(&'static dyn crate::envs::Task, Self)> {
        if checkpoint.meta("sac").is_none() {
            let (task, actor) = PolicyActor::from_checkpoint(checkpoint, shown)?;
            return Ok((task, Self::Gaussian(actor)));
        }
        let env = checkpoint.meta("env").ok_or_else(|| anyhow::anyhow!("{shown}: no env in its metadata"))?;
        let task = crate::envs::task_by_name(env)?;
        let absorbing = absorbing_of(checkpoint);
        let spec = task.spec();
        let sac = crate::rl::sac::Sac::read_from(
            checkpoint,
            spec.obs_dim + usize::from(absorbing),
            spec.act_dim,
            shown,
            false,
        )?;
        let env_model = MujocoEnv::new(task)?;
        let actor =
            crate::rl::sac::SquashedActor::from_sac(&sac, env_model.action_low(), env_model.action_high(), absorbing)?;
        Ok((task, Self::Squashed(actor)))
    }
}

/// Whether an off-policy checkpoint's learner used absorbing states (its observations then
/// carry an indicator, 0 at every real state).
pub fn absorbing_of(checkpoint: &crate::checkpoint::Checkpoint) -> bool {
    checkpoint
        .meta("config")
        .and_then(|c| serde_json::from_str::<serde_json::Value>(c).ok())
        .and_then(|c| c["absorbing"].as_bool())
        .unwrap_or(false)
}

impl Actor for CheckpointPolicy {
    fn act(&self, obs: &[f64], noise: Option<&mut ChaCha8Rng>) -> Result<Vec<f64>, String> {
        match self {
            Self::Gaussian(a) => a.act(obs, noise),
            Self::Squashed(a) => a.act(obs, noise),
        }
    }
}

impl Actor for PolicyActor {
    fn act(&self, obs: &[f64], noise: Option<&mut ChaCha8Rng>) -> Result<Vec<f64>, String> {
        let (mean, log_std) = self.policy.dist(&self.norm.normalize(obs));
        Ok(match noise {
            None => mean,
            Some(rng) => mean
                .iter()
                .zip(&log_std)
                .map(|(m, s)| {
                    let eps: f64 = StandardNormal.sample(rng);
                    m + s.exp() * eps
                })
                .collect(),
        })
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EvalResult {
    pub env: &'static str,
    pub episodes: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub mean_length: f64,
    #[serde(skip)]
    pub returns: Vec<f64>,
    #[serde(skip)]
    pub lengths: Vec<usize>,
}

impl EvalResult {
    pub fn from_episodes(env: &'static str, returns: Vec<f64>, lengths: Vec<usize>) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        // Population std over trajectories, as the paper's Table 1 reports it.
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        Self {
            env,
            episodes: returns.len(),
            mean,
            std,
            min: returns.iter().copied().fold(f64::INFINITY, f64::min),
            max: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            mean_length: lengths.iter().sum::<usize>() as f64 / n,
            returns,
            lengths,
        }
    }
}

/// Runs one episode from `reset(seed)`; actions are clipped to the bounds before stepping.
pub fn run_episode(
    env: &mut MujocoEnv,
    actor: &dyn Actor,
    seed: u64,
    stochastic: bool,
) -> Result<(f64, usize), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xe7a1_0000_0000_0000);
    env.reset(Some(seed));
    let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
    let (mut ret, mut len) = (0.0, 0);
    loop {
        let action = actor.act(env.obs(), stochastic.then_some(&mut rng))?;
        let clipped: Vec<f64> = action.iter().zip(low.iter().zip(&high)).map(|(a, (l, h))| a.clamp(*l, *h)).collect();
        let step = env.step(&clipped).map_err(|e: EnvError| e.to_string())?;
        ret += step.reward;
        len += 1;
        if step.done() {
            return Ok((ret, len));
        }
    }
}

/// Evaluates `actor` over `episodes` episodes on `workers` threads.
pub fn evaluate(
    task: &'static dyn Task,
    actor: &dyn Actor,
    episodes: usize,
    seed: u64,
    stochastic: bool,
    workers: usize,
) -> Result<EvalResult, String> {
    let model = load_model(task.spec()).map_err(|e| e.to_string())?;
    let workers = workers.clamp(1, episodes.max(1));
    let mut results: Vec<Result<(f64, usize), String>> = Vec::new();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let model = model.clone();
                scope.spawn(move || {
                    let mut env = MujocoEnv::with_model(task, model).map_err(|e| e.to_string())?;
                    (w..episodes)
                        .step_by(workers)
                        .map(|j| Ok((j, run_episode(&mut env, actor, seed + j as u64, stochastic)?)))
                        .collect::<Result<Vec<_>, String>>()
                })
            })
            .collect();
        let mut by_episode = vec![None; episodes];
        for h in handles {
            match h.join().expect("evaluation thread panicked") {
                Ok(list) => list.into_iter().for_each(|(j, r)| by_episode[j] = Some(r)),
                Err(e) => results.push(Err(e)),
            }
        }
        if results.is_empty() {
            results = by_episode.into_iter().map(|r| Ok(r.expect("every episode ran"))).collect();
        }
    });
    let (returns, lengths) = results.into_iter().collect::<Result<Vec<_>, String>>()?.into_iter().unzip();
    Ok(EvalResult::from_episodes(task.spec().id, returns, lengths))
}

/// The run Table 1 reports: the median by mean return (the 3rd best of 5; of an even count, the
/// better of the two middle runs). Returns its rank (1 = best), label and result.
pub fn median_run(rows: &[(String, EvalResult)]) -> (usize, String, EvalResult) {
    let (rank, (label, result)) = median_by_mean(rows, |(_, r)| r.mean);
    (rank, label.clone(), result.clone())
}

/// The ⌈n/2⌉-th best of `rows` by `mean` (higher is better), and that rank (1 = best).
pub fn median_by_mean<T>(rows: &[T], mean: impl Fn(&T) -> f64) -> (usize, &T) {
    assert!(!rows.is_empty(), "no runs to rank");
    let mut sorted: Vec<&T> = rows.iter().collect();
    sorted.sort_by(|a, b| mean(b).partial_cmp(&mean(a)).unwrap_or(std::cmp::Ordering::Equal));
    let rank = sorted.len().div_ceil(2);
    (rank, sorted[rank - 1])
}

/// 1st, 2nd, 3rd, 4th, …, 11th, 12th, 13th, 21st.
pub fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

#[cfg(test)]
mod rank_tests {
    use super::*;

    #[test]
    fn ordinals() {
        let got: Vec<String> = [1, 2, 3, 4, 11, 12, 13, 21, 22, 23, 111].into_iter().map(ordinal).collect();
        assert_eq!(got, ["1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "23rd", "111th"]);
    }

    #[test]
    fn median_is_the_third_best_of_five() {
        let means = [10.0, 50.0, 30.0, 40.0, 20.0];
        assert_eq!(median_by_mean(&means, |m| *m), (3, &30.0));
        // Of an even count, the better middle one.
        assert_eq!(median_by_mean(&means[..4], |m| *m), (2, &40.0));
    }
}
