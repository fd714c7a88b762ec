//! The models a server offers: every checkpoint under its folder, by name, reloaded when files
//! appear, change or go away.
//!
//! Names come only from the listing: `DIR/<name>.safetensors`, or `DIR/<name>/last.safetensors`
//! for a training run's folder. A request names a model; it never names a path.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};
use std::time::SystemTime;

use serde::Serialize;

use crate::checkpoint::Checkpoint;
use crate::envs::TaskSpec;
use crate::eval::CheckpointPolicy;
use crate::model::{LoadedModel, Particles};

/// One servable checkpoint: its policy and, for GAIL/BGAIL checkpoints, its particles.
pub struct ServedModel {
    pub info: ModelInfo,
    pub spec: &'static TaskSpec,
    pub actor: CheckpointPolicy,
    pub disc: Option<Particles>,
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
    stamp: (SystemTime, u64),
}

/// What `GET /models` lists.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ModelInfo {
    pub name: String,
    pub env: String,
    pub algorithm: String,
    pub particles: usize,
    pub iteration: u64,
    pub env_steps: u64,
    /// The deterministic return of the latest evaluation recorded with the checkpoint, if any.
    pub eval_return: Option<f64>,
    /// The widths of the model's observation and action rows, and the action bounds that
    /// `/cost` checks actions against: what a client needs to form a valid request.
    pub obs_dim: usize,
    pub act_dim: usize,
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
}

/// A valid model name: letters, digits, `.`, `_` and `-`, not starting with a dot.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

fn stamp(path: &Path) -> Option<(SystemTime, u64)> {
    let meta = std::fs::metadata(path).ok()?;
    Some((meta.modified().ok()?, meta.len()))
}

/// The checkpoint files under `dir`, by model name.
fn listing(dir: &Path) -> BTreeMap<String, PathBuf> {
    let mut out = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return out };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            let last = path.join("last.safetensors");
            if valid_name(&name) && last.is_file() {
                out.insert(name, last);
            }
        } else if let Some(stem) = name.strip_suffix(".safetensors")
            && valid_name(stem)
        {
            out.insert(stem.to_string(), path);
        }
    }
    out
}

/// Loads a checkpoint for serving; `None` for files that are not zoo checkpoints (for example
/// demonstrations kept beside them).
fn load(name: &str, path: &Path) -> anyhow::Result<Option<ServedModel>> {
    let Some(stamp) = stamp(path) else { return Ok(None) };
    let ckpt = match Checkpoint::load(path) {
        Ok(c) => c,
        Err(crate::checkpoint::CheckpointError::NotZoo { .. }) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let LoadedModel { task, actor, disc, checkpoint: ckpt } =
        LoadedModel::from_checkpoint(ckpt, &path.display().to_string())?;
    let spec = task.spec();
    let env_model = crate::envs::MujocoEnv::new(task)?;
    let num = |k: &str| ckpt.meta(k).and_then(|v| v.parse::<f64>().ok());
    let info = ModelInfo {
        name: name.to_string(),
        env: spec.id.to_string(),
        algorithm: ckpt.meta("algo").unwrap_or("unknown").to_string(),
        particles: disc.as_ref().map_or(0, |d| d.k()),
        iteration: num("iteration").unwrap_or(0.0) as u64,
        env_steps: num("env_steps").unwrap_or(0.0) as u64,
        eval_return: num("eval_return"),
        obs_dim: spec.obs_dim,
        act_dim: spec.act_dim,
        action_low: env_model.action_low().to_vec(),
        action_high: env_model.action_high().to_vec(),
    };
    Ok(Some(ServedModel {
        info,
        spec,
        actor,
        disc,
        action_low: env_model.action_low().to_vec(),
        action_high: env_model.action_high().to_vec(),
        stamp,
    }))
}

/// The loaded models, shared by all requests.
pub struct Registry {
    dir: PathBuf,
    models: RwLock<BTreeMap<String, Arc<ServedModel>>>,
}

impl Registry {
    /// Loads every checkpoint under `dir`.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        anyhow::ensure!(dir.is_dir(), "{} is not a folder of checkpoints", dir.display());
        let registry = Self { dir: dir.to_path_buf(), models: RwLock::new(BTreeMap::new()) };
        registry.rescan();
        Ok(registry)
    }

    /// Picks up new and changed checkpoints and drops removed ones. A file that fails to load
    /// (say, half copied in by hand) keeps its previous version, if any, until it loads.
    pub fn rescan(&self) -> Vec<String> {
        let listing = listing(&self.dir);
        let mut messages = Vec::new();
        let current = self.models.read().expect("registry lock").clone();
        let mut next = BTreeMap::new();
        for (name, path) in listing {
            match current.get(&name) {
                Some(m) if Some(m.stamp) == stamp(&path) => {
                    next.insert(name, m.clone());
                }
                old => match load(&name, &path) {
                    Ok(Some(model)) => {
                        messages.push(format!("loaded {name} from {}", path.display()));
                        next.insert(name, Arc::new(model));
                    }
                    Ok(None) => {}
                    Err(e) => {
                        messages.push(format!("cannot load {}: {}", path.display(), crate::error_text(&e)));
                        if let Some(m) = old {
                            next.insert(name, m.clone());
                        }
                    }
                },
            }
        }
        *self.models.write().expect("registry lock") = next;
        messages
    }

    pub fn get(&self, name: &str) -> Option<Arc<ServedModel>> {
        self.models.read().expect("registry lock").get(name).cloned()
    }

    pub fn list(&self) -> Vec<ModelInfo> {
        self.models.read().expect("registry lock").values().map(|m| m.info.clone()).collect()
    }
}
