//! Walker2d-v5: a planar two-legged walker (the v5 model, with equal leg frictions).

use mujoco_rs::prelude::MjModel;

use super::mujoco_env::{Data, Task, TaskSpec, Transition, VelocityNoise, control_cost};
use super::{Info, planar};

pub struct Walker2d;

static SPEC: TaskSpec = TaskSpec {
    id: "Walker2d-v5",
    name: "walker2d",
    mjcf: include_str!("../../models/mjcf/walker2d.xml"),
    obs_dim: 17,
    act_dim: 6,
    frame_skip: 4,
    reset_noise_scale: 5e-3,
    velocity_noise: VelocityNoise::Uniform,
    max_episode_steps: 1000,
    terminates: true,
};

impl Task for Walker2d {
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
        let (z, angle) = (data.qpos()[1], data.qpos()[2]);
        0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0
    }

    fn reward(&self, step: &Transition, info: &mut Info) -> f64 {
        planar::biped_reward(step, info, control_cost(1e-3, step.action))
    }
}
