//! Minari datasets (Farama's standard for offline RL and imitation data) as zoo demonstrations.
//!
//! A dataset is a folder holding `data/main_data.hdf5` and `data/metadata.json`, as Minari's
//! `DataCollector.create_dataset` writes it. The HDF5 file has one group `episode_<i>` per
//! episode with `observations` `[T+1, obs_dim]` (f64), `actions` `[T, act_dim]` (f32),
//! `rewards`, `terminations` and `truncations` `[T]`; `metadata.json` names the env in
//! `env_spec` (a JSON string whose `id` is e.g. `Hopper-v5`). It is read by a pure-Rust HDF5
//! reader (`hdf5-pure`), so no HDF5 C library is needed.

use std::path::Path;

use anyhow::{Context, Result, bail, ensure};

use super::demos::Demonstrations;

/// Whether `path` is a Minari dataset folder.
pub fn is_dataset(path: &Path) -> bool {
    path.is_dir() && path.join("data/main_data.hdf5").is_file()
}

/// The env id a dataset was recorded on, from its `metadata.json`.
fn env_id(dir: &Path) -> Result<String> {
    let path = dir.join("data/metadata.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let meta: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let spec = &meta["env_spec"];
    // Minari stores the spec as a JSON string; accept an object too.
    let spec: serde_json::Value = match spec {
        serde_json::Value::String(s) => {
            serde_json::from_str(s).with_context(|| format!("{}: env_spec", path.display()))?
        }
        other => other.clone(),
    };
    spec["id"].as_str().map(str::to_string).with_context(|| format!("{} has no env_spec.id", path.display()))
}

/// The dataset's episodes as demonstrations of zoo's task: each episode's final observation is
/// dropped (it has no action), lengths and returns are kept, and so is whether it ended by
/// termination (a fall) or by truncation.
pub fn load(dir: &Path) -> Result<Demonstrations> {
    let shown = dir.display().to_string();
    let id = env_id(dir)?;
    if !crate::envs::ENV_IDS.contains(&id.as_str()) {
        bail!("{shown} was recorded on {id}; zoo's tasks are {} (Gymnasium v5)", crate::envs::ENV_IDS.join(", "));
    }
    let task = crate::envs::task_by_name(&id)?;
    let spec = task.spec();
    let h5 = dir.join("data/main_data.hdf5");
    let file = hdf5_pure::File::open(&h5).with_context(|| format!("reading {}", h5.display()))?;
    let mut names: Vec<(usize, String)> = file
        .root()
        .groups()?
        .into_iter()
        .filter_map(|g| g.strip_prefix("episode_").and_then(|i| i.parse().ok()).map(|i| (i, g)))
        .collect();
    names.sort();
    ensure!(!names.is_empty(), "{shown}: main_data.hdf5 holds no episode_<i> groups");
    let mut demos = Demonstrations::empty(spec);
    for (_, g) in names {
        let read =
            |name: &str| file.dataset(&format!("{g}/{name}")).with_context(|| format!("{shown}: {g} has no {name}"));
        let (obs, act, rew) = (read("observations")?, read("actions")?, read("rewards")?);
        let (term, trunc) = (read("terminations")?, read("truncations")?);
        let shape =
            |d: &hdf5_pure::Dataset| -> Result<Vec<usize>> { Ok(d.shape()?.into_iter().map(|n| n as usize).collect()) };
        let (so, sa) = (shape(&obs)?, shape(&act)?);
        ensure!(
            so.len() == 2 && so[1] == spec.obs_dim && sa.len() == 2 && sa[1] == spec.act_dim,
            "{shown}: {g} has observations {so:?} and actions {sa:?}; {} needs [T+1, {}] and [T, {}]",
            spec.id,
            spec.obs_dim,
            spec.act_dim
        );
        let t = sa[0];
        let lengths = [so[0], shape(&rew)?[0], shape(&term)?[0], shape(&trunc)?[0]];
        if lengths != [t + 1, t, t, t] {
            bail!(
                "{shown}: {g} is ragged: {} observations, {t} actions, {} rewards, {} terminations, {} truncations \
                 (Minari stores T+1 observations for T steps)",
                lengths[0],
                lengths[1],
                lengths[2],
                lengths[3]
            );
        }
        ensure!(t > 0, "{shown}: {g} is empty");
        let o = obs.read_f64()?;
        demos.obs.extend_from_slice(&o[..t * spec.obs_dim]);
        demos.actions.extend(act.read_f32()?.into_iter().map(f64::from));
        demos.episode_returns.push(rew.read_f64()?.iter().sum());
        demos.episode_lengths.push(t);
        let (terminated, truncated) = (term.read_u8()?, trunc.read_u8()?);
        ensure!(
            terminated[..t - 1].iter().chain(&truncated[..t - 1]).all(|&b| b == 0),
            "{shown}: {g} ends before its last step (a termination or truncation inside the episode)"
        );
        demos.episode_terminated.as_mut().expect("set above").push(terminated[t - 1] != 0);
    }
    Ok(demos)
}
