//! `zoo bench env`: env steps/s of a bare `mj_step` loop, one env and the vectorised env.
//!
//! All three do the same physics: the same actions, and resets at the same steps to the same
//! states. What the bare loop leaves out is what the env adds: action checks,
//! `mj_rnePostConstraint`, observation, reward and bookkeeping.

use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::time;
use crate::envs::{Env, EnvError, MujocoEnv, Task, VecEnv};

#[derive(Debug, Clone, Serialize)]
pub struct EnvBench {
    pub bench: &'static str,
    pub env: &'static str,
    pub steps: usize,
    pub bare_steps_per_s: f64,
    pub env_steps_per_s: f64,
    pub vec_steps_per_s: f64,
    pub vec_envs: usize,
    pub vec_workers: usize,
    pub ratio_env_to_bare: f64,
    pub ratio_vec_to_env: f64,
}

/// Uniform random actions in the bounds, `rows × act_dim`, row-major.
fn random_actions(env: &MujocoEnv, rows: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (low, high) = (env.action_low(), env.action_high());
    (0..rows).flat_map(|_| low.iter().zip(high).map(|(&l, &h)| rng.random_range(l..h)).collect::<Vec<_>>()).collect()
}

/// A reset made during a run: the step it followed and the state it reset to.
type Reset = (usize, Vec<f64>, Vec<f64>);

/// Runs `steps` env steps with `actions`, resetting on episode end, and returns the states the
/// env reset to, by step.
fn run_env(env: &mut MujocoEnv, actions: &[f64]) -> Result<Vec<Reset>, EnvError> {
    let act_dim = env.spec().act_dim;
    let mut resets = Vec::new();
    for (t, action) in actions.chunks(act_dim).enumerate() {
        if env.step(action)?.done() {
            env.reset(None);
            resets.push((t, env.data().qpos().to_vec(), env.data().qvel().to_vec()));
        }
    }
    Ok(resets)
}

/// The same physics as [`run_env`] with nothing else: ctrl, `mj_step` × frame skip, and the
/// recorded resets.
fn run_bare(env: &MujocoEnv, actions: &[f64], resets: &[Reset], start: (&[f64], &[f64])) {
    let spec = env.spec();
    let mut data = MjData::new(env.model().clone());
    data.qpos_mut().copy_from_slice(start.0);
    data.qvel_mut().copy_from_slice(start.1);
    data.forward();
    let mut next_reset = resets.iter().peekable();
    for (t, action) in actions.chunks(spec.act_dim).enumerate() {
        data.ctrl_mut().copy_from_slice(action);
        for _ in 0..spec.frame_skip {
            data.step();
        }
        if let Some((_, qpos, qvel)) = next_reset.next_if(|(step, _, _)| *step == t) {
            data.reset();
            data.qpos_mut().copy_from_slice(qpos);
            data.qvel_mut().copy_from_slice(qvel);
            data.forward();
        }
    }
}

pub fn bench_env(
    task: &'static dyn Task,
    steps: usize,
    vec_envs: usize,
    vec_workers: usize,
) -> Result<EnvBench, EnvError> {
    let mut env = MujocoEnv::new(task)?;
    let spec = *env.spec();
    let actions = random_actions(&env, steps, 1);

    env.reset(Some(0));
    let start = (env.data().qpos().to_vec(), env.data().qvel().to_vec());
    // Warm up caches and the branch predictor on a short run first.
    run_env(&mut env, &actions[..actions.len().min(200 * spec.act_dim)])?;
    env.reset(Some(0));
    let (resets, env_s) = time(|| run_env(&mut env, &actions));
    let resets = resets?;
    let ((), bare_s) = time(|| run_bare(&env, &actions, &resets, (&start.0, &start.1)));

    let per_env = steps.div_ceil(vec_envs);
    let vec_actions = random_actions(&env, per_env * vec_envs, 2);
    let mut vec_env = VecEnv::new(task, vec_envs, vec_workers, 0)?;
    let row = vec_envs * spec.act_dim;
    let (result, vec_s) = time(|| -> Result<(), EnvError> {
        for batch in vec_actions.chunks(row) {
            vec_env.step(batch)?;
        }
        Ok(())
    });
    result?;

    let bare = steps as f64 / bare_s;
    let single = steps as f64 / env_s;
    let vec = (per_env * vec_envs) as f64 / vec_s;
    Ok(EnvBench {
        bench: "env",
        env: spec.id,
        steps,
        bare_steps_per_s: bare,
        env_steps_per_s: single,
        vec_steps_per_s: vec,
        vec_envs,
        vec_workers,
        ratio_env_to_bare: single / bare,
        ratio_vec_to_env: vec / single,
    })
}

/// CPU seconds this thread has run (its own clock: neither the other core's load nor a
/// hypervisor's stolen time counts, as they would on a wall clock).
pub fn thread_cpu_seconds() -> f64 {
    // SAFETY: clock_gettime writes only the struct it is given.
    let mut t: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// The physics a rollout did: the MuJoCo state each of its steps started from, with the action
/// the env applied there, in the rollout's time-major order.
pub struct RolloutPhysics {
    task: &'static dyn Task,
    states: Vec<Vec<f64>>,
    actions: Vec<f64>,
}

impl RolloutPhysics {
    /// Replays `rollout` from the sampler's state before it, env by env, with the vectorised
    /// env's resets, and records the state before every step. Fails unless the replay gives
    /// every observation of the rollout exactly, so the states are the ones it stepped from.
    pub fn replay(
        task: &'static dyn Task,
        before: &crate::rl::SamplerState,
        rollout: &crate::rl::Rollout,
    ) -> anyhow::Result<Self> {
        let (n, obs_dim, act_dim) = (rollout.n_envs, rollout.obs_dim, rollout.act_dim);
        anyhow::ensure!(before.envs.len() == n, "the sampler state has {} envs, the rollout {n}", before.envs.len());
        let steps = rollout.len() / n;
        let mut states = vec![Vec::new(); rollout.len()];
        for (i, (snapshot, _, _)) in before.envs.iter().enumerate() {
            let mut env = MujocoEnv::new(task)?;
            env.restore(snapshot)?;
            for t in 0..steps {
                let k = t * n + i;
                anyhow::ensure!(
                    env.obs() == &rollout.obs[k * obs_dim..(k + 1) * obs_dim],
                    "replaying env {i} diverged from the rollout at step {t}"
                );
                states[k] = env.snapshot().mujoco_state;
                if env.step(&rollout.applied_actions[k * act_dim..(k + 1) * act_dim])?.done() {
                    env.reset(None);
                }
            }
        }
        Ok(Self { task, states, actions: rollout.applied_actions.clone() })
    }

    /// CPU seconds of the bare physics of these steps on this thread: from each recorded state,
    /// its action as ctrl and `mj_step` × frame skip, with nothing else.
    pub fn bare_seconds(&self) -> Result<f64, EnvError> {
        let env = MujocoEnv::new(self.task)?;
        let spec = env.spec();
        let mut data = MjData::new(env.model().clone());
        let start = thread_cpu_seconds();
        for (state, action) in self.states.iter().zip(self.actions.chunks(spec.act_dim)) {
            data.set_state(state, crate::envs::mujoco_env::STATE_SPEC)
                .map_err(|e| EnvError::Model { env: spec.id, message: e.to_string() })?;
            data.ctrl_mut().copy_from_slice(action);
            for _ in 0..spec.frame_skip {
                data.step();
            }
        }
        Ok(thread_cpu_seconds() - start)
    }

    pub fn steps(&self) -> usize {
        self.states.len()
    }

    /// Physics recorded as it ran: (MuJoCo state, env action) per step.
    pub fn from_trace(task: &'static dyn Task, trace: &[(Vec<f64>, Vec<f64>)]) -> Self {
        Self {
            task,
            states: trace.iter().map(|(s, _)| s.clone()).collect(),
            actions: trace.iter().flat_map(|(_, a)| a.iter().copied()).collect(),
        }
    }
}

/// Seconds a bare `mj_step` × frame-skip loop takes over a rollout's steps, on one thread, with
/// the actions the env applied.
pub fn bare_physics_seconds(task: &'static dyn Task, rollout: &crate::rl::Rollout) -> Result<f64, EnvError> {
    let env = MujocoEnv::new(task)?;
    let spec = env.spec();
    let mut data = MjData::new(env.model().clone());
    data.forward();
    let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
    let clipped: Vec<f64> = rollout
        .actions
        .iter()
        .enumerate()
        .map(|(j, a)| a.clamp(low[j % spec.act_dim], high[j % spec.act_dim]))
        .collect();
    let ((), seconds) = time(|| {
        for action in clipped.chunks(spec.act_dim) {
            data.ctrl_mut().copy_from_slice(action);
            for _ in 0..spec.frame_skip {
                data.step();
            }
        }
    });
    Ok(seconds)
}
