//! The MuJoCo base that the five tasks share: model loading, frame skip, reset noise, state
//! get/set, the time limit and action checks. A [`Task`] adds only what differs between tasks:
//! its observation, reward terms and healthy region.

use std::sync::{Arc, Once};

use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{Env, EnvError, Info, Step};

pub type Data = MjData<Arc<MjModel>>;

/// How the reset noise on `qvel` is drawn (qpos noise is always uniform in [-c, c]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VelocityNoise {
    /// U(-c, c), as Hopper, Walker2d and Humanoid draw it.
    Uniform,
    /// c·N(0, 1), as HalfCheetah and Ant draw it.
    Normal,
}

/// The constants that define a task.
#[derive(Debug, Clone, Copy)]
pub struct TaskSpec {
    /// The Gymnasium id, for example `Hopper-v5`.
    pub id: &'static str,
    /// The short name used on the command line and in file names, for example `hopper`.
    pub name: &'static str,
    pub mjcf: &'static str,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub frame_skip: usize,
    pub reset_noise_scale: f64,
    pub velocity_noise: VelocityNoise,
    /// Gymnasium's `TimeLimit`.
    pub max_episode_steps: usize,
    /// Whether leaving the healthy region ends the episode (false only for HalfCheetah).
    pub terminates: bool,
}

/// What a task sees of one env step when it computes its reward.
pub struct Transition<'a> {
    pub data: &'a Data,
    pub action: &'a [f64],
    /// The task's [`Task::position`] before and after the step.
    pub position_before: [f64; 2],
    pub position_after: [f64; 2],
    /// `(position_after - position_before) / dt`.
    pub velocity: [f64; 2],
    pub healthy: bool,
    pub init_qpos: &'a [f64],
}

/// What one task adds to the shared MuJoCo base.
pub trait Task: Send + Sync {
    fn spec(&self) -> &'static TaskSpec;

    /// The planar position whose finite difference over the step is the forward (x) and
    /// lateral (y) velocity. Read from `data` as `mj_step` left it.
    fn position(&self, model: &MjModel, data: &Data) -> [f64; 2];

    /// Writes the observation (`obs_dim` values) into `obs`.
    fn observe(&self, data: &Data, obs: &mut Vec<f64>);

    /// Whether the post-step state lies in the healthy region.
    fn is_healthy(&self, data: &Data) -> bool;

    /// The reward of a step, with its terms recorded in `info` under Gymnasium's keys.
    fn reward(&self, step: &Transition, info: &mut Info) -> f64;
}

/// Compiles a task's MJCF model. MuJoCo's log output goes through the `log` crate so that it
/// never writes `MUJOCO_LOG.TXT` into the working directory.
pub fn load_model(spec: &TaskSpec) -> Result<Arc<MjModel>, EnvError> {
    static LOG_HOOK: Once = Once::new();
    // SAFETY: every MuJoCo call in this crate comes after a model load, and every model load
    // waits on this Once, so no other thread uses MuJoCo while the hook is installed.
    LOG_HOOK.call_once(|| unsafe { mujoco_rs::logging::install_logging_hook() });
    MjModel::from_xml_string(spec.mjcf)
        .map(Arc::new)
        .map_err(|e| EnvError::Model { env: spec.id, message: e.to_string() })
}

/// One MuJoCo task with Gymnasium v5 step semantics.
pub struct MujocoEnv {
    task: &'static dyn Task,
    spec: &'static TaskSpec,
    model: Arc<MjModel>,
    data: Data,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    dt: f64,
    action_low: Vec<f64>,
    action_high: Vec<f64>,
    rng: ChaCha8Rng,
    elapsed: usize,
    /// The task's position after the latest reset or step: the next step's "before".
    position: [f64; 2],
    obs: Vec<f64>,
    info: Info,
}

/// Everything needed to continue an env bit for bit: MuJoCo's full integration state plus
/// what the env itself carries between steps.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSnapshot {
    pub mujoco_state: Vec<f64>,
    pub obs: Vec<f64>,
    pub position: [f64; 2],
    pub elapsed: usize,
    pub rng_seed: [u8; 32],
    pub rng_word_pos: u128,
}

pub(crate) const STATE_SPEC: u32 = mujoco_rs::mujoco_c::mjtState::mjSTATE_INTEGRATION as u32;

impl MujocoEnv {
    pub fn new(task: &'static dyn Task) -> Result<Self, EnvError> {
        Self::with_model(task, load_model(task.spec())?)
    }

    /// Builds an env on an already compiled model (vectorised envs share one).
    pub fn with_model(task: &'static dyn Task, model: Arc<MjModel>) -> Result<Self, EnvError> {
        let spec = task.spec();
        let nu = model.ffi().nu as usize;
        if nu != spec.act_dim {
            return Err(EnvError::Model {
                env: spec.id,
                message: format!("model has {nu} actuators, the task expects {}", spec.act_dim),
            });
        }
        // Gymnasium builds its action Box from ctrlrange cast to float32.
        let (action_low, action_high) =
            model.actuator_ctrlrange().iter().map(|r| (r[0] as f32 as f64, r[1] as f32 as f64)).unzip();
        let init_qpos = model.qpos0().to_vec();
        let init_qvel = vec![0.0; model.ffi().nv as usize];
        let dt = model.opt().timestep * spec.frame_skip as f64;
        let data = MjData::new(model.clone());
        let mut env = Self {
            task,
            spec,
            model,
            data,
            init_qpos,
            init_qvel,
            dt,
            action_low,
            action_high,
            rng: ChaCha8Rng::seed_from_u64(0),
            elapsed: 0,
            position: [0.0; 2],
            obs: Vec::with_capacity(spec.obs_dim),
            info: Info::default(),
        };
        env.reset(Some(0));
        if env.obs.len() != spec.obs_dim {
            return Err(EnvError::Model {
                env: spec.id,
                message: format!("observation has {} elements, the task expects {}", env.obs.len(), spec.obs_dim),
            });
        }
        Ok(env)
    }

    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    pub fn data(&self) -> &Data {
        &self.data
    }

    /// Seconds of simulated time per env step: MuJoCo's timestep × frame skip.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn action_low(&self) -> &[f64] {
        &self.action_low
    }

    pub fn action_high(&self) -> &[f64] {
        &self.action_high
    }

    pub fn elapsed_steps(&self) -> usize {
        self.elapsed
    }

    /// Starts an episode from an exact state, as Gymnasium's `set_state` does after a reset:
    /// `mj_resetData`, then qpos/qvel, then `mj_forward`.
    pub fn reset_to_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<&[f64], EnvError> {
        for (what, given, expected) in [("qpos", qpos, self.init_qpos.len()), ("qvel", qvel, self.init_qvel.len())] {
            if given.len() != expected {
                return Err(EnvError::StateLength { env: self.spec.id, what, expected, got: given.len() });
            }
        }
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.start_episode();
        Ok(&self.obs)
    }

    fn start_episode(&mut self) {
        self.data.forward();
        self.elapsed = 0;
        self.info.clear();
        self.position = self.task.position(&self.model, &self.data);
        self.task.observe(&self.data, &mut self.obs);
    }

    pub fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            mujoco_state: self.data.state(STATE_SPEC).to_vec(),
            obs: self.obs.clone(),
            position: self.position,
            elapsed: self.elapsed,
            rng_seed: self.rng.get_seed(),
            rng_word_pos: self.rng.get_word_pos(),
        }
    }

    /// Restores a [`Self::snapshot`]. Derived quantities (xpos, cinert, …) are not part of
    /// MuJoCo's state, but the next `mj_step` recomputes them before using them, and the obs and
    /// position they gave are restored from the snapshot.
    pub fn restore(&mut self, snap: &EnvSnapshot) -> Result<(), EnvError> {
        let expected = self.model.state_size(STATE_SPEC);
        if snap.mujoco_state.len() != expected || snap.obs.len() != self.spec.obs_dim {
            return Err(EnvError::StateLength {
                env: self.spec.id,
                what: "snapshot",
                expected,
                got: snap.mujoco_state.len(),
            });
        }
        self.data
            .set_state(&snap.mujoco_state, STATE_SPEC)
            .map_err(|e| EnvError::Model { env: self.spec.id, message: e.to_string() })?;
        self.obs.clone_from(&snap.obs);
        self.position = snap.position;
        self.elapsed = snap.elapsed;
        self.rng = ChaCha8Rng::from_seed(snap.rng_seed);
        self.rng.set_word_pos(snap.rng_word_pos);
        self.info.clear();
        Ok(())
    }

    fn check_action(&self, action: &[f64]) -> Result<(), EnvError> {
        if action.len() != self.spec.act_dim {
            return Err(EnvError::ActionLength { env: self.spec.id, expected: self.spec.act_dim, got: action.len() });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(EnvError::ActionNotFinite { env: self.spec.id, index, value });
        }
        Ok(())
    }
}

impl Env for MujocoEnv {
    fn spec(&self) -> &TaskSpec {
        self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> &[f64] {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let c = self.spec.reset_noise_scale;
        self.data.reset();
        // Gymnasium draws all qpos noise first, then all qvel noise.
        for (q, &q0) in self.data.qpos_mut().iter_mut().zip(&self.init_qpos) {
            *q = q0 + self.rng.random_range(-c..c);
        }
        for (v, &v0) in self.data.qvel_mut().iter_mut().zip(&self.init_qvel) {
            let noise = match self.spec.velocity_noise {
                VelocityNoise::Uniform => self.rng.random_range(-c..c),
                VelocityNoise::Normal => c * self.rng.sample::<f64, _>(StandardNormal),
            };
            *v = v0 + noise;
        }
        self.start_episode();
        &self.obs
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        self.check_action(action)?;
        let position_before = self.position;
        // Gymnasium's do_simulation: ctrl, mj_step × frame_skip, then mj_rnePostConstraint so
        // that cfrc_ext holds this step's contact forces. Nothing is recomputed afterwards:
        // obs and reward read xpos/cinert/cvel as mj_step's last forward pass left them.
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..self.spec.frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
        self.elapsed += 1;

        let position_after = self.task.position(&self.model, &self.data);
        self.position = position_after;
        let velocity =
            [(position_after[0] - position_before[0]) / self.dt, (position_after[1] - position_before[1]) / self.dt];
        self.task.observe(&self.data, &mut self.obs);
        let healthy = self.task.is_healthy(&self.data);
        let transition = Transition {
            data: &self.data,
            action,
            position_before,
            position_after,
            velocity,
            healthy,
            init_qpos: &self.init_qpos,
        };
        self.info.clear();
        let reward = self.task.reward(&transition, &mut self.info);
        Ok(Step {
            reward,
            terminated: self.spec.terminates && !healthy,
            truncated: self.elapsed >= self.spec.max_episode_steps,
        })
    }

    fn obs(&self) -> &[f64] {
        &self.obs
    }

    fn info(&self) -> &Info {
        &self.info
    }
}

/// Control cost `weight · Σ a²`, summed in numpy's order.
pub fn control_cost(weight: f64, action: &[f64]) -> f64 {
    weight * super::numpy::sum_of_squares(action)
}
