//! What the planar tasks (Hopper, Walker2d, HalfCheetah) share: their observation layout and,
//! for the two bipeds, the reward.

use super::Info;
use super::mujoco_env::{Data, Transition};

/// `qpos[1:]` (x excluded), then `qvel`, clipped elementwise to [-10, 10] for the bipeds.
pub fn observe(data: &Data, obs: &mut Vec<f64>, clip_velocity: bool) {
    obs.clear();
    obs.extend_from_slice(&data.qpos()[1..]);
    if clip_velocity {
        obs.extend(data.qvel().iter().map(|&v| super::numpy::clip(v, -10.0, 10.0)));
    } else {
        obs.extend_from_slice(data.qvel());
    }
}

/// Hopper's and Walker2d's reward: forward velocity + 1 while healthy − control cost.
pub fn biped_reward(step: &Transition, info: &mut Info, ctrl: f64) -> f64 {
    let forward = step.velocity[0];
    let survive = if step.healthy { 1.0 } else { 0.0 };
    info.push("x_position", step.position_after[0]);
    info.push("z_distance_from_origin", step.data.qpos()[1] - step.init_qpos[1]);
    info.push("x_velocity", step.velocity[0]);
    info.push("reward_forward", forward);
    info.push("reward_ctrl", -ctrl);
    info.push("reward_survive", survive);
    (forward + survive) - ctrl
}
