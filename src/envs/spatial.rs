//! Info terms that the 3-D tasks (Ant, Humanoid) share.

use super::Info;
use super::mujoco_env::Transition;

/// `x_position`, `y_position`, then the distance and velocity terms.
pub fn position_info(step: &Transition, info: &mut Info) {
    info.push("x_position", step.data.qpos()[0]);
    info.push("y_position", step.data.qpos()[1]);
    distance_and_velocity_info(step, info);
}

/// `distance_from_origin` (2-norm of qpos[0:2]), `x_velocity`, `y_velocity`.
pub fn distance_and_velocity_info(step: &Transition, info: &mut Info) {
    let (x, y) = (step.data.qpos()[0], step.data.qpos()[1]);
    // numpy takes this norm as sqrt(x.dot(x)); its BLAS dot fuses the second multiply-add.
    info.push("distance_from_origin", y.mul_add(y, x * x).sqrt());
    info.push("x_velocity", step.velocity[0]);
    info.push("y_velocity", step.velocity[1]);
}
