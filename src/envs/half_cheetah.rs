//! HalfCheetah-v5: a planar cat-like runner. It never terminates; episodes end at the time limit.

use mujoco_rs::prelude::MjModel;

use super::mujoco_env::{Data, Task, TaskSpec, Transition, VelocityNoise, control_cost};
use super::{Info, planar};

pub struct HalfCheetah;

static SPEC: TaskSpec = TaskSpec {
    id: "HalfCheetah-v5",
    name: "halfcheetah",
    mjcf: include_str!("../../models/mjcf/half_cheetah.xml"),
    obs_dim: 17,
    act_dim: 6,
    frame_skip: 5,
    reset_noise_scale: 0.1,
    velocity_noise: VelocityNoise::Normal,
    max_episode_steps: 1000,
    terminates: false,
};

impl Task for HalfCheetah {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn position(&self, _model: &MjModel, data: &Data) -> [f64; 2] {
        [data.qpos()[0], 0.0]
    }

    fn observe(&self, data: &Data, obs: &mut Vec<f64>) {
        planar::observe(data, obs, false);
    }

    fn is_healthy(&self, _data: &Data) -> bool {
        true
    }

    fn reward(&self, step: &Transition, info: &mut Info) -> f64 {
        let forward = step.velocity[0];
        let ctrl = control_cost(0.1, step.action);
        info.push("x_position", step.position_after[0]);
        info.push("x_velocity", step.velocity[0]);
        info.push("reward_forward", forward);
        info.push("reward_ctrl", -ctrl);
        forward - ctrl
    }
}
