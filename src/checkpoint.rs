//! Checkpoints: one `.safetensors` file of named f64 tensors with string metadata.
//!
//! The `__metadata__` holds `format` (`zoo-checkpoint`), `format_version`, `env`, `algo`,
//! `iteration`, `env_steps`, `seed` and `config` (a JSON object with everything else). Files
//! load in Python with `safetensors.numpy.load_file`. Writes go to a temporary file in the same
//! folder, are fsynced, then renamed over the target, so a crash or a full disk never leaves a
//! half-written checkpoint under the real name.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use thiserror::Error;

pub const FORMAT: &str = "zoo-checkpoint";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("cannot read checkpoint {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("cannot write checkpoint {path}: {source} (nothing was replaced; free some space or pick another --out)")]
    Write { path: String, source: std::io::Error },
    #[error("{path} is not a valid safetensors file ({reason}); it may be truncated or corrupt")]
    Corrupt { path: String, reason: String },
    #[error("{path} is not a zoo checkpoint: {reason}")]
    NotZoo { path: String, reason: String },
    #[error("checkpoint {path} does not fit: {reason}")]
    Mismatch { path: String, reason: String },
}

/// A tensor as stored: shape and f64 values.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Checkpoint {
    pub metadata: BTreeMap<String, String>,
    pub tensors: BTreeMap<String, StoredTensor>,
}

impl Checkpoint {
    pub fn new(env: &str, algo: &str) -> Self {
        let mut metadata = BTreeMap::new();
        metadata.insert("format".into(), FORMAT.into());
        metadata.insert("format_version".into(), FORMAT_VERSION.to_string());
        metadata.insert("env".into(), env.into());
        metadata.insert("algo".into(), algo.into());
        Self { metadata, tensors: BTreeMap::new() }
    }

    pub fn set_meta(&mut self, key: &str, value: impl ToString) {
        self.metadata.insert(key.into(), value.to_string());
    }

    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    pub fn insert(&mut self, name: impl Into<String>, shape: Vec<usize>, data: Vec<f64>) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        self.tensors.insert(name.into(), StoredTensor { shape, data });
    }

    pub fn insert_vec(&mut self, name: impl Into<String>, data: Vec<f64>) {
        let n = data.len();
        self.insert(name, vec![n], data);
    }

    /// Serialises to safetensors bytes (little-endian f64 tensors).
    pub fn to_bytes(&self) -> Result<Vec<u8>, safetensors::SafeTensorError> {
        let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = self
            .tensors
            .iter()
            .map(|(name, t)| (name.clone(), t.data.iter().flat_map(|v| v.to_le_bytes()).collect(), t.shape.clone()))
            .collect();
        let views = bytes
            .iter()
            .map(|(name, b, shape)| Ok((name.clone(), TensorView::new(Dtype::F64, shape.clone(), b)?)))
            .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
        let metadata: HashMap<String, String> = self.metadata.clone().into_iter().collect();
        safetensors::serialize(views, &Some(metadata))
    }

    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, CheckpointError> {
        Self::from_bytes_as(bytes, path, FORMAT)
    }

    /// Parses a file of this container whose `format` metadata is `format` (checkpoints and
    /// demonstrations share the container).
    pub fn from_bytes_as(bytes: &[u8], path: &str, format: &str) -> Result<Self, CheckpointError> {
        let corrupt = |reason: String| CheckpointError::Corrupt { path: path.into(), reason };
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| corrupt(format!("{e:?}")))?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| corrupt(format!("{e:?}")))?;
        let metadata: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        if metadata.get("format").map(String::as_str) != Some(format) {
            return Err(CheckpointError::NotZoo {
                path: path.into(),
                reason: format!("its metadata has no format={format}"),
            });
        }
        let version = metadata.get("format_version").and_then(|v| v.parse::<u32>().ok());
        if version != Some(FORMAT_VERSION) {
            return Err(CheckpointError::NotZoo {
                path: path.into(),
                reason: format!(
                    "format_version {version:?} is not {FORMAT_VERSION}; it was written by another zoo version"
                ),
            });
        }
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            let data: Vec<f64> = match view.dtype() {
                Dtype::F64 => view.data().chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect(),
                Dtype::F32 => {
                    view.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64).collect()
                }
                other => {
                    return Err(corrupt(format!("tensor {name} has dtype {other:?}; zoo stores f64 or f32")));
                }
            };
            tensors.insert(name, StoredTensor { shape: view.shape().to_vec(), data });
        }
        Ok(Self { metadata, tensors })
    }

    /// Writes atomically (see [`write_atomic`]).
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let write_err = |source: std::io::Error| CheckpointError::Write { path: path.display().to_string(), source };
        let bytes = self.to_bytes().map_err(|e| write_err(std::io::Error::other(format!("{e:?}"))))?;
        write_atomic(path, &bytes).map_err(write_err)
    }

    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        Self::load_as(path, FORMAT)
    }

    pub fn load_as(path: &Path, format: &str) -> Result<Self, CheckpointError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read { path: shown.clone(), source })?;
        Self::from_bytes_as(&bytes, &shown, format)
    }

    /// The tensor `name`, checked to have `len` elements, all finite.
    pub fn tensor(&self, name: &str, len: usize, path: &str) -> Result<&[f64], CheckpointError> {
        let t = self.values(name, len, path)?;
        if let Some(i) = t.iter().position(|v| !v.is_finite()) {
            return Err(CheckpointError::Mismatch {
                path: path.into(),
                reason: format!("tensor {name} holds a non-finite value at {i}"),
            });
        }
        Ok(t)
    }

    /// The tensor `name`, checked to have `len` elements (for callers that check the values
    /// themselves, to say more about a bad one than its index).
    pub fn values(&self, name: &str, len: usize, path: &str) -> Result<&[f64], CheckpointError> {
        let t = self.tensors.get(name).ok_or_else(|| CheckpointError::Mismatch {
            path: path.into(),
            reason: format!("tensor {name} is missing"),
        })?;
        if t.data.len() != len {
            return Err(CheckpointError::Mismatch {
                path: path.into(),
                reason: format!("tensor {name} has {} elements, expected {len}", t.data.len()),
            });
        }
        Ok(&t.data)
    }
}

/// A name part no other writer uses at the same moment: this host, this pid and a random word.
/// The pid alone collides across the hosts that share a filesystem, and across PID namespaces
/// (containers) on one host.
pub fn unique_suffix() -> String {
    format!("{}-{}-{:016x}", crate::run::hostname(), std::process::id(), rand::random::<u64>())
}

/// Writes `bytes` to `path` so that readers see the old file or the whole new one, never a part:
/// a temporary file in the same folder, fsync, rename, fsync the folder. A failed write (a full
/// disk) removes the temporary file and leaves the old one untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp: PathBuf = dir.join(format!(".{file_name}.tmp-{}", unique_suffix()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
