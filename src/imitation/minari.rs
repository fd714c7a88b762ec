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

/// Deflate's densest encoding decodes 1032 bytes per byte of stream (a 258-byte match in two
/// one-bit symbols), so no real dataset stores more data than this per byte of its file. A file
/// that claims more (a huge declared shape over chunks never written, say) is refused before a
/// byte of it is read, rather than allocated.
const MAX_BYTES_PER_FILE_BYTE: u64 = 1032;

/// The dataset's episodes as demonstrations of zoo's task: each episode's final observation is
/// dropped (it has no action), lengths and returns are kept, and so is whether it ended by
/// termination (a fall) or by truncation.
///
/// The file is not trusted: every dataset is checked for its rank, element type and length, the
/// sizes they claim are bounded by the file's own size before anything is read, and a NaN or
/// infinite observation, action or reward is refused with its episode and step.
pub fn load(dir: &Path) -> Result<Demonstrations> {
    let shown = dir.display().to_string();
    let id = env_id(dir)?;
    if !crate::envs::ENV_IDS.contains(&id.as_str()) {
        bail!("{shown} was recorded on {id}; zoo's tasks are {} (Gymnasium v5)", crate::envs::ENV_IDS.join(", "));
    }
    let task = crate::envs::task_by_name(&id)?;
    let spec = task.spec();
    let h5 = dir.join("data/main_data.hdf5");
    let file_bytes = std::fs::metadata(&h5).with_context(|| format!("reading {}", h5.display()))?.len();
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
    // Bytes the datasets claim, over all episodes, against what the file could hold.
    let mut claimed: u64 = 0;
    for (_, g) in names {
        let read =
            |name: &str| file.dataset(&format!("{g}/{name}")).with_context(|| format!("{shown}: {g} has no {name}"));
        let (obs, act, rew) = (read("observations")?, read("actions")?, read("rewards")?);
        let (term, trunc) = (read("terminations")?, read("truncations")?);
        let shape = |d: &hdf5_pure::Dataset, name: &str| -> Result<Vec<u64>> {
            d.shape().with_context(|| format!("{shown}: {g}/{name} has no readable shape"))
        };
        let (so, sa) = (shape(&obs, "observations")?, shape(&act, "actions")?);
        ensure!(
            so.len() == 2 && so[1] == spec.obs_dim as u64 && sa.len() == 2 && sa[1] == spec.act_dim as u64,
            "{shown}: {g} has observations {so:?} and actions {sa:?}; {} needs [T+1, {}] and [T, {}]",
            spec.id,
            spec.obs_dim,
            spec.act_dim
        );
        let t = sa[0];
        let mut lengths = vec![so[0]];
        for (d, name) in [(&rew, "rewards"), (&term, "terminations"), (&trunc, "truncations")] {
            let s = shape(d, name)?;
            ensure!(s.len() == 1, "{shown}: {g}/{name} has shape {s:?}; Minari stores it as [T] (one value per step)");
            lengths.push(s[0]);
        }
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
        use hdf5_pure::DType;
        let is_float = |d: &DType| matches!(d, DType::F32 | DType::F64);
        let is_flag = |d: &DType| matches!(d, DType::Enum(_) | DType::U8 | DType::I8);
        for (d, name, ok, what) in [
            (&obs, "observations", is_float as fn(&DType) -> bool, "floats"),
            (&act, "actions", is_float, "floats"),
            (&rew, "rewards", is_float, "floats"),
            (&term, "terminations", is_flag, "booleans"),
            (&trunc, "truncations", is_flag, "booleans"),
        ] {
            let dtype = d.dtype().with_context(|| format!("{shown}: {g}/{name} has no readable type"))?;
            ensure!(ok(&dtype), "{shown}: {g}/{name} holds {dtype:?} values; Minari stores {what}");
            let bytes = d.element_size()?.saturating_mul(shape(d, name)?.iter().product::<u64>());
            claimed = claimed.saturating_add(bytes);
        }
        if claimed > file_bytes.saturating_mul(MAX_BYTES_PER_FILE_BYTE) {
            bail!(
                "{shown}: {g} claims {t} steps, more data than its {file_bytes}-byte main_data.hdf5 can hold \
                 (its datasets are declared larger than they are stored); the file is corrupt or not a dataset"
            );
        }
        let t = t as usize;
        let o = obs.read_f64()?;
        let actions: Vec<f64> = act.read_f32()?.into_iter().map(f64::from).collect();
        let rewards = rew.read_f64()?;
        let non_finite = |what: &str, values: &[f64], width: usize| -> Result<()> {
            match values.iter().position(|v| !v.is_finite()) {
                None => Ok(()),
                Some(i) => bail!(
                    "{shown}: {g} has a non-finite {what} ({}) at step {}{}; demonstrations must hold finite \
                     numbers (a NaN would poison the normalisers)",
                    values[i],
                    i / width,
                    if width > 1 { format!(", element {}", i % width) } else { String::new() }
                ),
            }
        };
        non_finite("observation", &o, spec.obs_dim)?;
        non_finite("action", &actions, spec.act_dim)?;
        non_finite("reward", &rewards, 1)?;
        demos.obs.extend_from_slice(&o[..t * spec.obs_dim]);
        demos.actions.extend(actions);
        demos.episode_returns.push(rewards.iter().sum());
        let transitions = demos.transitions.as_mut().expect("set by empty");
        transitions.rewards.extend_from_slice(&rewards);
        transitions.final_obs.extend_from_slice(&o[t * spec.obs_dim..]);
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

/// Writes `demos` as the Minari dataset `dataset_id` (e.g. `mujoco/hopper/zoo-expert-v0`) in
/// `dir`, laid out as `DataCollector.create_dataset` lays one out, so that `minari.load_dataset`
/// reads it with `MINARI_DATASETS_PATH` set to the folder above the id's components. The
/// demonstrations need their [`Transitions`](super::demos::Transitions) and episode ends (see
/// [`Demonstrations::replay`]). Observations and rewards stay f64; actions become f32, the
/// dtype of these tasks' action space. The folder is written whole or not at all.
pub fn save(demos: &Demonstrations, dir: &Path, dataset_id: &str) -> Result<()> {
    let shown = dir.display().to_string();
    check_dataset_id(dir, dataset_id)?;
    ensure!(!dir.exists(), "{shown} already exists; remove it or name another folder");
    let transitions = demos.transitions.as_ref().context("the demonstrations have no per-step rewards to export")?;
    let terminated =
        demos.episode_terminated.as_ref().context("the demonstrations do not say how their episodes ended")?;
    let task = crate::envs::task_by_name(&demos.env)?;
    let env = crate::envs::MujocoEnv::new(task)?;
    let (od, ad) = (demos.obs_dim, demos.act_dim);
    let bool_type = || {
        // h5py stores numpy's bool as this int8 enumeration, which is what Minari writes.
        hdf5_pure::EnumTypeBuilder::with_base(hdf5_pure::make_i8_type()).value("FALSE", 0).value("TRUE", 1).build()
    };
    let mut file = hdf5_pure::FileBuilder::new();
    for (e, range) in demos.trajectories().into_iter().enumerate() {
        let t = range.len();
        let mut observations = demos.obs[range.start * od..range.end * od].to_vec();
        observations.extend_from_slice(&transitions.final_obs[e * od..(e + 1) * od]);
        let actions: Vec<f32> = demos.actions[range.start * ad..range.end * ad].iter().map(|&a| a as f32).collect();
        let rewards = &transitions.rewards[range.clone()];
        // Every episode ends on its last step, by one of the two.
        let last_step = |flag: bool| (0..t).map(|i| u8::from(flag && i + 1 == t)).collect::<Vec<u8>>();
        let (terminations, truncations) = (last_step(terminated[e]), last_step(!terminated[e]));

        let mut group = file.create_group(&format!("episode_{e}"));
        group.create_dataset("observations").with_f64_data(&observations).with_shape(&[t as u64 + 1, od as u64]);
        group.create_dataset("actions").with_f32_data(&actions).with_shape(&[t as u64, ad as u64]);
        group.create_dataset("rewards").with_f64_data(rewards);
        group.create_dataset("terminations").with_enum_u8_data(bool_type()?, &terminations);
        group.create_dataset("truncations").with_enum_u8_data(bool_type()?, &truncations);
        let infos = group.create_group("infos").finish();
        group.add_group(infos);
        // The per-episode attributes Minari's collector writes (it adds `seed` only when known).
        let mean = rewards.iter().sum::<f64>() / t as f64;
        let std = (rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / t as f64).sqrt();
        let fold = |f: fn(f64, f64) -> f64, start| rewards.iter().copied().fold(start, f);
        use hdf5_pure::AttrValue::{F64, I64};
        group.set_attr("id", I64(e as i64));
        group.set_attr("total_steps", I64(t as i64));
        group.set_attr("rewards_sum", F64(rewards.iter().sum()));
        group.set_attr("rewards_mean", F64(mean));
        group.set_attr("rewards_std", F64(std));
        group.set_attr("rewards_max", F64(fold(f64::max, f64::NEG_INFINITY)));
        group.set_attr("rewards_min", F64(fold(f64::min, f64::INFINITY)));
        file.add_group(group.finish());
    }
    let bytes = file.finish().context("encoding main_data.hdf5")?;

    // Spaces and spec are JSON strings inside the JSON, as Minari keeps them. The observation
    // bounds are infinite, which Python's json spells `Infinity` and serde_json cannot write.
    let bounds = |v: &[f64]| v.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(", ");
    let box_space = |dtype: &str, dim: usize, low: String, high: String| {
        format!(r#"{{"type": "Box", "dtype": "{dtype}", "shape": [{dim}], "low": [{low}], "high": [{high}]}}"#)
    };
    let infinite = |sign: &str| vec![format!("{sign}Infinity"); od].join(", ");
    let spec = task.spec();
    let class = spec.id.trim_end_matches("-v5");
    let env_spec = serde_json::json!({
        "id": spec.id,
        "entry_point": format!("gymnasium.envs.mujoco.{}_v5:{class}Env", snake_case(class)),
        "reward_threshold": null,
        "nondeterministic": false,
        "max_episode_steps": spec.max_episode_steps,
        "order_enforce": true,
        "disable_env_checker": false,
        "kwargs": {},
        "additional_wrappers": [],
        "vector_entry_point": null,
    });
    let metadata = serde_json::json!({
        "dataset_id": dataset_id,
        "total_episodes": demos.episode_lengths.len(),
        "total_steps": demos.len(),
        "data_format": "hdf5",
        "observation_space": box_space("float64", od, infinite("-"), infinite("")),
        "action_space": box_space("float32", ad, bounds(env.action_low()), bounds(env.action_high())),
        "env_spec": env_spec.to_string(),
        "algorithm_name": "zoo demos",
        "author": ["zoo"],
        "dataset_size": (bytes.len() as f64 / 1e6 * 10.0).round() / 10.0,
        "minari_version": MINARI_VERSION,
    });

    let name = dir.file_name().unwrap_or_default().to_string_lossy();
    let partial = dir.with_file_name(format!(".{name}.partial-{}", crate::checkpoint::unique_suffix()));
    let _ = std::fs::remove_dir_all(&partial);
    let write = || -> Result<()> {
        std::fs::create_dir_all(partial.join("data"))?;
        crate::checkpoint::write_atomic(&partial.join("data/main_data.hdf5"), &bytes)?;
        crate::checkpoint::write_atomic(&partial.join("data/metadata.json"), metadata.to_string().as_bytes())?;
        std::fs::rename(&partial, dir)?;
        Ok(())
    };
    write().map_err(|e| {
        let _ = std::fs::remove_dir_all(&partial);
        e.context(format!("writing the Minari dataset {shown}"))
    })
}

/// The Minari version whose layout [`save`] writes (and whose `load_dataset` the tests read it
/// back with).
const MINARI_VERSION: &str = "0.5.4";

/// A Minari id is `[namespace/]name-vN`, and `load_dataset` finds it at
/// `$MINARI_DATASETS_PATH/<id>`, so the folder must end with the id's components.
fn check_dataset_id(dir: &Path, dataset_id: &str) -> Result<()> {
    let parts: Vec<&str> = dataset_id.split('/').collect();
    let name = parts.last().copied().unwrap_or_default();
    let versioned = name
        .rsplit_once("-v")
        .is_some_and(|(n, v)| !n.is_empty() && !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()));
    ensure!(
        versioned && parts.iter().all(|p| !p.is_empty()),
        "`{dataset_id}` is not a Minari dataset id: it needs the form [namespace/]name-vN, e.g. mujoco/hopper/zoo-expert-v0"
    );
    let tail: Vec<String> =
        dir.components().rev().take(parts.len()).map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
    let matches = tail.len() == parts.len() && tail.iter().rev().zip(&parts).all(|(a, b)| a == b);
    ensure!(
        matches,
        "{} does not end with the dataset id {dataset_id}; Minari finds a dataset at $MINARI_DATASETS_PATH/<id>, \
         so write it to <datasets folder>/{dataset_id}",
        dir.display()
    );
    Ok(())
}

/// `HalfCheetah` → `half_cheetah`, as Gymnasium names its modules.
fn snake_case(class: &str) -> String {
    let mut out = String::new();
    for (i, c) in class.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}
