//! Ant-v5: a four-legged 3-D walker. Its observation and reward include the external contact
//! forces on each body, clipped to [-1, 1].

use mujoco_rs::prelude::MjModel;

use super::mujoco_env::{Data, Task, TaskSpec, Transition, VelocityNoise, control_cost};
use super::numpy::{clip, sum_mapped};
use super::{Info, spatial};

pub struct Ant;

static SPEC: TaskSpec = TaskSpec {
    id: "Ant-v5",
    name: "ant",
    mjcf: include_str!("../../models/mjcf/ant.xml"),
    obs_dim: 105,
    act_dim: 8,
    frame_skip: 5,
    reset_noise_scale: 0.1,
    velocity_noise: VelocityNoise::Normal,
    max_episode_steps: 1000,
    terminates: true,
};

const TORSO: usize = 1;

impl Task for Ant {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn position(&self, _model: &MjModel, data: &Data) -> [f64; 2] {
        let torso = data.xpos()[TORSO];
        [torso[0], torso[1]]
    }

    fn observe(&self, data: &Data, obs: &mut Vec<f64>) {
        obs.clear();
        obs.extend_from_slice(&data.qpos()[2..]);
        obs.extend_from_slice(data.qvel());
        obs.extend(data.cfrc_ext()[1..].as_flattened().iter().map(|&f| clip(f, -1.0, 1.0)));
    }

    fn is_healthy(&self, data: &Data) -> bool {
        let finite = data.qpos().iter().chain(data.qvel()).all(|s| s.is_finite());
        let z = data.qpos()[2];
        finite && (0.2..=1.0).contains(&z)
    }

    fn reward(&self, step: &Transition, info: &mut Info) -> f64 {
        let forward = step.velocity[0];
        let survive = if step.healthy { 1.0 } else { 0.0 };
        let ctrl = control_cost(0.5, step.action);
        // Every body, the world included, with each force component clipped to [-1, 1].
        let contact = 5e-4 * sum_mapped(step.data.cfrc_ext().as_flattened(), |f| clip(f, -1.0, 1.0).powi(2));
        spatial::position_info(step, info);
        info.push("reward_forward", forward);
        info.push("reward_ctrl", -ctrl);
        info.push("reward_contact", -contact);
        info.push("reward_survive", survive);
        (forward + survive) - (ctrl + contact)
    }
}
