//! Hopper-v5: a one-legged planar hopper; reward for moving forward while staying upright.

use mujoco_rs::prelude::MjModel;

use super::mujoco_env::{Data, Task, TaskSpec, Transition, VelocityNoise, control_cost};
use super::{Info, planar};

pub struct Hopper;

static SPEC: TaskSpec = TaskSpec {
    id: "Hopper-v5",
    name: "hopper",
    mjcf: include_str!("../../models/mjcf/hopper.xml"),
    obs_dim: 11,
    act_dim: 3,
    frame_skip: 4,
    reset_noise_scale: 5e-3,
    velocity_noise: VelocityNoise::Uniform,
    max_episode_steps: 1000,
    terminates: true,
};

impl Task for Hopper {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn position(&self, _model: &MjModel, data: &Data) -> [f64; 2] {
        [data.qpos()[0], 0.0]
    }

    fn observe(&self, data: &Data, obs: &mut Vec<f64>) {
        planar::observe(data, obs, true);
    }

    fn is_healthy(&self, data: &Data) -> bool {
        let (qpos, qvel) = (data.qpos(), data.qvel());
        let (z, angle) = (qpos[1], qpos[2]);
        // state_vector()[2:]: every qpos but x and z, then every raw (unclipped) qvel.
        let state_ok = qpos[2..].iter().chain(qvel).all(|&s| -100.0 < s && s < 100.0);
        state_ok && 0.7 < z && z < f64::INFINITY && -0.2 < angle && angle < 0.2
    }

    fn reward(&self, step: &Transition, info: &mut Info) -> f64 {
        planar::biped_reward(step, info, control_cost(1e-3, step.action))
    }
}
