//! Humanoid-v5: a 3-D humanoid; reward for moving its centre of mass forward while standing.
//! Its observation includes each body's com-based inertia and velocity, actuator forces and
//! external contact forces.

use mujoco_rs::prelude::MjModel;

use super::mujoco_env::{Data, Task, TaskSpec, Transition, VelocityNoise, control_cost};
use super::numpy::sum_of_squares;
use super::{Info, spatial};

pub struct Humanoid;

static SPEC: TaskSpec = TaskSpec {
    id: "Humanoid-v5",
    name: "humanoid",
    mjcf: include_str!("../../models/mjcf/humanoid.xml"),
    obs_dim: 348,
    act_dim: 17,
    frame_skip: 5,
    reset_noise_scale: 1e-2,
    velocity_noise: VelocityNoise::Uniform,
    max_episode_steps: 1000,
    terminates: true,
};

/// The free joint's six dofs, which have no actuator.
const FREE_DOFS: usize = 6;

impl Task for Humanoid {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    /// The mass-weighted mean of the bodies' centres of mass (`xipos`), x and y.
    fn position(&self, model: &MjModel, data: &Data) -> [f64; 2] {
        let mass = model.body_mass();
        let mut weighted = [0.0; 2];
        for (m, xipos) in mass.iter().zip(data.xipos()) {
            weighted[0] += m * xipos[0];
            weighted[1] += m * xipos[1];
        }
        let total = super::numpy::sum(mass);
        [weighted[0] / total, weighted[1] / total]
    }

    fn observe(&self, data: &Data, obs: &mut Vec<f64>) {
        obs.clear();
        obs.extend_from_slice(&data.qpos()[2..]);
        obs.extend_from_slice(data.qvel());
        obs.extend_from_slice(data.cinert()[1..].as_flattened());
        obs.extend_from_slice(data.cvel()[1..].as_flattened());
        obs.extend_from_slice(&data.qfrc_actuator()[FREE_DOFS..]);
        obs.extend_from_slice(data.cfrc_ext()[1..].as_flattened());
    }

    fn is_healthy(&self, data: &Data) -> bool {
        let z = data.qpos()[2];
        1.0 < z && z < 2.0
    }

    fn reward(&self, step: &Transition, info: &mut Info) -> f64 {
        let forward = 1.25 * step.velocity[0];
        let survive = if step.healthy { 5.0 } else { 0.0 };
        // Gymnasium charges the control actually applied, data.ctrl, which equals the action.
        let ctrl = control_cost(0.1, step.data.ctrl());
        let contact = (5e-7 * sum_of_squares(step.data.cfrc_ext().as_flattened())).min(10.0);
        info.push("x_position", step.data.qpos()[0]);
        info.push("y_position", step.data.qpos()[1]);
        info.extend("tendon_length", step.data.ten_length());
        info.extend("tendon_velocity", step.data.ten_velocity());
        spatial::distance_and_velocity_info(step, info);
        info.push("reward_survive", survive);
        info.push("reward_forward", forward);
        info.push("reward_ctrl", -ctrl);
        info.push("reward_contact", -contact);
        (forward + survive) - (ctrl + contact)
    }
}
