//! N envs stepped in lockstep on worker threads, with auto-reset.
//!
//! Each env owns its reset-noise generator, seeded `seed + i` at construction, and every
//! later reset continues that generator. Which worker steps which env therefore changes nothing:
//! the same seed gives bit-identical rollouts for any number of workers.
//!
//! A lockstep step of a few envs takes only tens of microseconds, about what it costs to wake a
//! sleeping thread. So the calling thread steps the first chunk of envs itself, and the helper
//! threads spin briefly on a generation counter before they park.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use super::mujoco_env::{EnvSnapshot, MujocoEnv, Task, TaskSpec, load_model};
use super::{Env, EnvError};

/// What one env of a [`VecEnv`] did in one lockstep step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VecStep {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// The finished episode's undiscounted return and length, when this step ended it.
    pub episode: Option<(f64, usize)>,
}

impl VecStep {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

struct Slot {
    env: MujocoEnv,
    episode_return: f64,
    episode_length: usize,
}

/// A contiguous run of envs that one thread steps, with its rows of the batch buffers.
struct Chunk {
    slots: Vec<Slot>,
    actions: Vec<f64>,
    steps: Vec<VecStep>,
    final_obs: Vec<f64>,
    error: Option<EnvError>,
}

impl Chunk {
    fn run(&mut self, act_dim: usize, obs_dim: usize) {
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let step = match slot.env.step(&self.actions[i * act_dim..(i + 1) * act_dim]) {
                Ok(step) => step,
                Err(e) => {
                    self.error = Some(e);
                    return;
                }
            };
            slot.episode_return += step.reward;
            slot.episode_length += 1;
            let mut out =
                VecStep { reward: step.reward, terminated: step.terminated, truncated: step.truncated, episode: None };
            if step.done() {
                self.final_obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(slot.env.obs());
                out.episode = Some((slot.episode_return, slot.episode_length));
                slot.episode_return = 0.0;
                slot.episode_length = 0;
                slot.env.reset(None);
            }
            self.steps[i] = out;
        }
    }
}

struct Shared {
    chunks: Vec<Mutex<Chunk>>,
    /// Bumped by the caller once per lockstep step (and at shutdown).
    generation: AtomicU64,
    /// Total chunk runs the helpers have finished.
    finished: AtomicU64,
    shutdown: AtomicBool,
    act_dim: usize,
    obs_dim: usize,
}

impl Shared {
    fn chunk(&self, k: usize) -> MutexGuard<'_, Chunk> {
        // A chunk's mutex is poisoned only if a step panicked; the envs inside are still whole.
        self.chunks[k].lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Spin for about this long before parking: longer than a typical gap between two steps.
const SPIN: Duration = Duration::from_micros(200);

fn spin_until(mut ready: impl FnMut() -> bool, park: bool) {
    let start = Instant::now();
    let mut spins = 0u32;
    while !ready() {
        spins += 1;
        if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
            std::hint::spin_loop();
        } else if park {
            thread::park_timeout(Duration::from_millis(1));
        } else {
            thread::yield_now();
        }
    }
}

fn helper_loop(shared: &Shared, k: usize) {
    let mut seen = 0;
    loop {
        spin_until(|| shared.generation.load(Ordering::Acquire) != seen, true);
        seen = shared.generation.load(Ordering::Acquire);
        if shared.shutdown.load(Ordering::Acquire) {
            return;
        }
        shared.chunk(k).run(shared.act_dim, shared.obs_dim);
        shared.finished.fetch_add(1, Ordering::Release);
    }
}

pub struct VecEnv {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
    spec: &'static TaskSpec,
    num_envs: usize,
    obs: Vec<f64>,
    final_obs: Vec<f64>,
    steps: Vec<VecStep>,
    /// While this holds true, step every env on the calling thread, leaving the helpers parked.
    solo_while: Option<Arc<AtomicBool>>,
}

impl VecEnv {
    /// `n` copies of `task` sharing one compiled model, stepped by `workers` threads: the
    /// calling thread and `workers - 1` helpers (1 steps them all on the calling thread).
    pub fn new(task: &'static dyn Task, n: usize, workers: usize, seed: u64) -> Result<Self, EnvError> {
        assert!(n > 0, "a VecEnv needs at least one env");
        let spec = task.spec();
        let (act_dim, obs_dim) = (spec.act_dim, spec.obs_dim);
        let model = load_model(spec)?;
        let workers = workers.clamp(1, n);
        let mut chunks = Vec::with_capacity(workers);
        let mut next = 0;
        for k in 0..workers {
            let len = n / workers + usize::from(k < n % workers);
            let mut slots = Vec::with_capacity(len);
            for i in next..next + len {
                let mut env = MujocoEnv::with_model(task, model.clone())?;
                env.reset(Some(seed.wrapping_add(i as u64)));
                slots.push(Slot { env, episode_return: 0.0, episode_length: 0 });
            }
            next += len;
            chunks.push(Mutex::new(Chunk {
                slots,
                actions: vec![0.0; len * act_dim],
                steps: vec![VecStep::default(); len],
                final_obs: vec![0.0; len * obs_dim],
                error: None,
            }));
        }
        let shared = Arc::new(Shared {
            chunks,
            generation: AtomicU64::new(0),
            finished: AtomicU64::new(0),
            shutdown: AtomicBool::new(false),
            act_dim,
            obs_dim,
        });
        let helpers = (1..workers)
            .map(|k| {
                let shared = shared.clone();
                thread::Builder::new()
                    .name(format!("zoo-env-{k}"))
                    .spawn(move || helper_loop(&shared, k))
                    .expect("failed to start an env worker thread")
            })
            .collect();
        let mut vec_env = Self {
            shared,
            helpers,
            spec,
            num_envs: n,
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            steps: vec![VecStep::default(); n],
            solo_while: None,
        };
        vec_env.gather()?;
        Ok(vec_env)
    }

    pub fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// While `busy` holds true, the calling thread steps every env itself and the helpers stay
    /// parked: for when another thread has the other cores (the trainer's SVGD steps), where
    /// lockstep helpers would only wait on each other. Once it turns false, the helpers take
    /// their chunks again from the next step on. The results are the same either way.
    pub fn solo_while(&mut self, busy: Option<Arc<AtomicBool>>) {
        self.solo_while = busy;
    }

    /// Worker threads, the calling thread included.
    pub fn num_workers(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Current observations, row-major `[num_envs × obs_dim]`. After an auto-reset, a row holds
    /// the new episode's first observation; the last one of the old episode is in [`Self::final_obs`].
    pub fn obs(&self) -> &[f64] {
        &self.obs
    }

    /// Row i holds env i's last observation of the episode that the latest step ended; rows of
    /// envs whose episode goes on are stale.
    pub fn final_obs(&self) -> &[f64] {
        &self.final_obs
    }

    /// Action bounds (the same for every env).
    pub fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let chunk = self.shared.chunk(0);
        let env = &chunk.slots[0].env;
        (env.action_low().to_vec(), env.action_high().to_vec())
    }

    /// Every env's state with its running episode return and length, for exact resumption.
    pub fn snapshots(&self) -> Vec<(EnvSnapshot, f64, usize)> {
        (0..self.shared.chunks.len())
            .flat_map(|k| {
                let chunk = self.shared.chunk(k);
                chunk.slots.iter().map(|s| (s.env.snapshot(), s.episode_return, s.episode_length)).collect::<Vec<_>>()
            })
            .collect()
    }

    pub fn restore(&mut self, snapshots: &[(EnvSnapshot, f64, usize)]) -> Result<(), EnvError> {
        if snapshots.len() != self.num_envs {
            return Err(EnvError::StateLength {
                env: self.spec.id,
                what: "env snapshots",
                expected: self.num_envs,
                got: snapshots.len(),
            });
        }
        let mut next = snapshots.iter();
        for k in 0..self.shared.chunks.len() {
            let mut chunk = self.shared.chunk(k);
            for slot in &mut chunk.slots {
                let (snap, ret, len) = next.next().expect("counted above");
                slot.env.restore(snap)?;
                slot.episode_return = *ret;
                slot.episode_length = *len;
            }
        }
        self.gather()
    }

    /// Steps every env with its row of `actions` (row-major `[num_envs × act_dim]`), resetting
    /// those whose episode ended.
    pub fn step(&mut self, actions: &[f64]) -> Result<&[VecStep], EnvError> {
        let (n, act_dim) = (self.num_envs, self.spec.act_dim);
        if actions.len() != n * act_dim {
            return Err(EnvError::ActionLength { env: self.spec.id, expected: n * act_dim, got: actions.len() });
        }
        // Checked before any env moves, so that a bad row leaves every env where it was.
        if let Some((index, &value)) = actions.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(EnvError::ActionNotFinite { env: self.spec.id, index, value });
        }
        let shared = &*self.shared;
        let mut offset = 0;
        for k in 0..shared.chunks.len() {
            let mut chunk = shared.chunk(k);
            let len = chunk.actions.len();
            chunk.actions.copy_from_slice(&actions[offset..offset + len]);
            offset += len;
        }
        let solo = self.solo_while.as_ref().is_some_and(|busy| busy.load(Ordering::Acquire));
        if solo || self.helpers.is_empty() {
            for k in 0..shared.chunks.len() {
                shared.chunk(k).run(act_dim, self.spec.obs_dim);
            }
            self.gather()?;
            return Ok(&self.steps);
        }
        let target = shared.finished.load(Ordering::Acquire) + self.helpers.len() as u64;
        shared.generation.fetch_add(1, Ordering::AcqRel);
        for helper in &self.helpers {
            helper.thread().unpark();
        }
        shared.chunk(0).run(act_dim, self.spec.obs_dim);
        spin_until(|| shared.finished.load(Ordering::Acquire) >= target, false);
        self.gather()?;
        Ok(&self.steps)
    }

    /// Copies every chunk's rows into the batch buffers and reports the first env error.
    fn gather(&mut self) -> Result<(), EnvError> {
        let obs_dim = self.spec.obs_dim;
        let mut error = None;
        let mut row = 0;
        for k in 0..self.shared.chunks.len() {
            let mut chunk = self.shared.chunk(k);
            let len = chunk.slots.len();
            for (i, slot) in chunk.slots.iter().enumerate() {
                self.obs[(row + i) * obs_dim..(row + i + 1) * obs_dim].copy_from_slice(slot.env.obs());
            }
            self.final_obs[row * obs_dim..(row + len) * obs_dim].copy_from_slice(&chunk.final_obs);
            self.steps[row..row + len].copy_from_slice(&chunk.steps);
            error = error.or(chunk.error.take());
            row += len;
        }
        error.map_or(Ok(()), Err)
    }
}

impl Drop for VecEnv {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::Release);
        self.shared.generation.fetch_add(1, Ordering::AcqRel);
        for helper in self.helpers.drain(..) {
            helper.thread().unpark();
            let _ = helper.join();
        }
    }
}
