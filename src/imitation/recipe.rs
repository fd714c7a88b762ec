//! Demonstrations too large to ship, rebuilt bit for bit from a recipe: the expert checkpoint,
//! the episodes, seed and sampling of `zoo demos`, and the sha256 of the pairs it must give.
//! Humanoid's 240 trajectories (the paper's number) would take about 700 MB; their recipe is
//! a few lines.
//!
//! A recipe sits beside the file it makes, as `<name>.recipe.toml` for `<name>.safetensors`.
//! `zoo demos --recipe R` rebuilds the file; `zoo train` and `zoo experiment` rebuild it when
//! it is missing, and say so.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::demos::Demonstrations;
use crate::checkpoint::{Checkpoint, unique_suffix};
use crate::eval::CheckpointPolicy;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    /// The expert, relative to the recipe's folder's project root (the current folder) or
    /// absolute.
    pub checkpoint: PathBuf,
    pub episodes: usize,
    pub seed: u64,
    pub stochastic: bool,
    pub complete_only: bool,
    /// Of the pairs as stored ([`content_sha256`]).
    pub sha256: String,
}

/// sha256 over what a demonstrations file holds ([`Demonstrations::content_sha256`]).
pub fn content_sha256(demos: &Demonstrations) -> String {
    demos.content_sha256()
}

/// `<name>.recipe.toml` beside `<name>.safetensors`.
pub fn recipe_path(demos: &Path) -> PathBuf {
    demos.with_extension("recipe.toml")
}

impl Recipe {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("{} is not a demonstrations recipe", path.display()))
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let text = format!(
            "# Rebuilds {} bit for bit: `zoo demos --recipe {}`\n{}",
            path.with_extension("").with_extension("safetensors").file_name().unwrap_or_default().to_string_lossy(),
            path.display(),
            toml::to_string(self)?
        );
        crate::checkpoint::write_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
    }

    /// Records the demonstrations the recipe describes, as stored: saved to `out` and read
    /// back. Fails, leaving `out` untouched, if their checksum is not the recipe's.
    pub fn rebuild(&self, out: &Path) -> Result<Demonstrations> {
        let shown = self.checkpoint.display().to_string();
        let (task, actor) = Checkpoint::load(&self.checkpoint)
            .map_err(anyhow::Error::from)
            .and_then(|ckpt| CheckpointPolicy::from_checkpoint(&ckpt, &shown))
            .with_context(|| format!("loading the expert {shown} the recipe names"))?;
        let demos =
            Demonstrations::record(task, &actor, self.episodes, self.seed, self.stochastic, self.complete_only)?;
        // A name of this writer's own: processes on several hosts may rebuild into one folder.
        let name = out.file_name().unwrap_or_default().to_string_lossy();
        let partial = out.with_file_name(format!(".{name}.rebuilding-{}", unique_suffix()));
        let checked = (|| -> Result<Demonstrations> {
            demos.save(&partial, &self.source(), self.seed)?;
            let stored = Demonstrations::load(&partial)?;
            let got = content_sha256(&stored);
            if got != self.sha256 {
                bail!(
                    "rebuilt demonstrations have sha256 {got}, but the recipe says {}: the expert {shown} or this \
                     build differs from the one that wrote the recipe",
                    self.sha256
                );
            }
            Ok(stored)
        })();
        let stored = checked.inspect_err(|_| {
            let _ = std::fs::remove_file(&partial);
        })?;
        std::fs::rename(&partial, out)
            .with_context(|| format!("moving the rebuilt demonstrations to {}", out.display()))?;
        Ok(stored)
    }

    /// The `source` note the file records, as `zoo demos` writes it.
    pub fn source(&self) -> String {
        let actions = if self.stochastic { "sampled actions" } else { "mean actions" };
        let sampling = if self.complete_only { format!("{actions}, complete episodes only") } else { actions.into() };
        format!("{} ({sampling})", self.checkpoint.display())
    }
}

/// Rebuilds missing demonstrations from the recipe beside them, if there is one, and says so.
///
/// Every cell of a grid or a cluster's job array may find them missing at once. The rebuild
/// holds an exclusive `flock` on the recipe, and whoever gets it second finds the file there
/// and records nothing.
pub fn rebuild_if_missing(path: &Path) -> Result<()> {
    let recipe = recipe_path(path);
    if path.exists() || !recipe.exists() {
        return Ok(());
    }
    let lock = std::fs::File::open(&recipe).with_context(|| format!("reading {}", recipe.display()))?;
    // SAFETY: flock on a file descriptor this function owns; blocks until the lock is free.
    if unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&lock), libc::LOCK_EX) } != 0 {
        let err = std::io::Error::last_os_error();
        bail!("cannot lock {} to rebuild {}: {err}", recipe.display(), path.display());
    }
    if path.exists() {
        return Ok(());
    }
    eprintln!(
        "{} is missing; rebuilding it from {} (this records every episode again)",
        path.display(),
        recipe.display()
    );
    Recipe::load(&recipe)?.rebuild(path)?;
    Ok(())
}

/// Loads demonstrations, first rebuilding them from their recipe if the file is missing.
pub fn load_or_rebuild(path: &Path, env: &str) -> Result<Demonstrations> {
    rebuild_if_missing(path)?;
    Demonstrations::load_for(path, env)
}
