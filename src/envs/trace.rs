//! Reference traces recorded from Gymnasium, and their replay.
//!
//! A trace is made with Gymnasium's v5 env and `mujoco==3.17.0` (`tests/fixtures/make_traces.py`):
//! `env.reset(seed=S)`, then its actions stepped one by one. Replaying sets the env to the
//! trace's `qpos0`/`qvel0`, checks `obs0`, steps the same float64 actions and compares what each
//! step returns. The format is part of the project's interface (see docs/cli.md).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use thiserror::Error;

use super::{Env, EnvError, make};

/// One numeric info value: a number, or a list of numbers for array-valued keys.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum InfoValue {
    Scalar(f64),
    Array(Vec<f64>),
}

impl InfoValue {
    fn as_slice(&self) -> &[f64] {
        match self {
            InfoValue::Scalar(v) => std::slice::from_ref(v),
            InfoValue::Array(v) => v,
        }
    }
}

/// A reference trace. Fields beyond these are ignored.
#[derive(Debug, Clone, Deserialize)]
pub struct Trace {
    pub env: String,
    pub seed: i64,
    pub frame_skip: usize,
    pub dt: f64,
    pub qpos0: Vec<f64>,
    pub qvel0: Vec<f64>,
    pub obs0: Vec<f64>,
    pub actions: Vec<Vec<f64>>,
    pub obs: Vec<Vec<f64>>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    #[serde(default)]
    pub info_keys_numeric: BTreeMap<String, Vec<InfoValue>>,
}

#[derive(Debug, Error)]
pub enum TraceError {
    #[error("cannot read trace {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error(
        "trace {path} is not a valid trace file ({source}); it must be one JSON object with the fields env, seed, frame_skip, dt, qpos0, qvel0, obs0, actions, obs, rewards, terminated, truncated"
    )]
    Parse { path: String, source: serde_json::Error },
    #[error("trace {path} is inconsistent: {message}")]
    Inconsistent { path: String, message: String },
    #[error("trace {path}: {source}")]
    Env { path: String, source: EnvError },
}

impl Trace {
    pub fn load(path: &Path) -> Result<Self, TraceError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| TraceError::Io { path: shown.clone(), source })?;
        let trace: Trace = serde_json::from_str(&text).map_err(|source| TraceError::Parse { path: shown, source })?;
        Ok(trace)
    }

    /// Checks that the per-step lists agree in length, so that replay never indexes past one.
    fn check_lengths(&self) -> Result<(), String> {
        let steps = self.actions.len();
        for (name, len) in [
            ("obs", self.obs.len()),
            ("rewards", self.rewards.len()),
            ("terminated", self.terminated.len()),
            ("truncated", self.truncated.len()),
        ] {
            if len != steps {
                return Err(format!("{name} has {len} entries but actions has {steps}"));
            }
        }
        for (key, values) in &self.info_keys_numeric {
            if values.len() != steps {
                return Err(format!("info key {key} has {} entries but actions has {steps}", values.len()));
            }
        }
        Ok(())
    }
}

/// The largest deviation of one compared field over the whole trace.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDeviation {
    pub field: String,
    /// max |ours − reference| (absolute); infinite where the lengths differ or a value is NaN.
    pub max_abs: f64,
    /// The step of the largest deviation (`None` for obs0, which is compared once).
    pub worst_step: Option<usize>,
}

/// What a replay found.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    pub env: String,
    pub steps: usize,
    pub fields: Vec<FieldDeviation>,
    /// Info keys in the trace that the env does not report.
    pub skipped_info_keys: Vec<String>,
    /// Steps at which `terminated` differs from the reference.
    pub terminated_mismatches: Vec<usize>,
    /// Steps at which `truncated` differs from the reference.
    pub truncated_mismatches: Vec<usize>,
}

impl ReplayReport {
    /// Every field within `tol` (absolute) and the termination flags equal at every step.
    pub fn passed(&self, tol: f64) -> bool {
        self.fields.iter().all(|f| f.max_abs <= tol)
            && self.terminated_mismatches.is_empty()
            && self.truncated_mismatches.is_empty()
    }

    /// One line per field, as `zoo env replay` prints it.
    pub fn lines(&self, tol: f64) -> Vec<String> {
        let verdict = |ok: bool| if ok { "ok" } else { "FAIL" };
        let mut lines = vec![format!("{}: {} steps, tolerance {tol:e} (absolute)", self.env, self.steps)];
        for f in &self.fields {
            let at = f.worst_step.map(|s| format!(" at step {s}")).unwrap_or_default();
            lines.push(format!("{:<24} max_abs_dev {:.3e}{at}  {}", f.field, f.max_abs, verdict(f.max_abs <= tol)));
        }
        for (name, mismatches) in
            [("terminated", &self.terminated_mismatches), ("truncated", &self.truncated_mismatches)]
        {
            let detail = match mismatches.first() {
                None => "agrees at every step".to_string(),
                Some(first) => format!("differs at {} steps, first at step {first}", mismatches.len()),
            };
            lines.push(format!("{name:<24} {detail}  {}", verdict(mismatches.is_empty())));
        }
        for key in &self.skipped_info_keys {
            lines.push(format!("{key:<24} skipped (not reported by this env)"));
        }
        lines
    }
}

/// Largest |a − b| over two equally long slices; infinite if the lengths differ or a value is NaN.
fn max_abs_deviation(ours: &[f64], reference: &[f64]) -> f64 {
    if ours.len() != reference.len() {
        return f64::INFINITY;
    }
    ours.iter()
        .zip(reference)
        .map(|(a, b)| if a == b { 0.0 } else { (a - b).abs() })
        .fold(0.0, |m, d| if d.is_nan() || d > m { if d.is_nan() { f64::INFINITY } else { d } } else { m })
}

/// Tracks the worst deviation of one field over the steps.
struct Worst {
    field: String,
    max_abs: f64,
    step: Option<usize>,
}

impl Worst {
    fn new(field: impl Into<String>) -> Self {
        Self { field: field.into(), max_abs: 0.0, step: None }
    }

    fn record(&mut self, step: usize, deviation: f64) {
        if deviation > self.max_abs || self.step.is_none() {
            self.max_abs = self.max_abs.max(deviation);
            self.step = Some(step);
        }
    }

    fn finish(self) -> FieldDeviation {
        FieldDeviation { field: self.field, max_abs: self.max_abs, worst_step: self.step }
    }
}

/// Replays `trace` on our implementation of its env.
pub fn replay(trace: &Trace) -> Result<ReplayReport, String> {
    trace.check_lengths()?;
    let mut env = make(&trace.env).map_err(|e| e.to_string())?;
    let spec = *env.spec();
    if trace.frame_skip != spec.frame_skip {
        return Err(format!("frame_skip is {} but {} uses {}", trace.frame_skip, spec.id, spec.frame_skip));
    }

    let dt_deviation = (env.dt() - trace.dt).abs();
    let obs0 = env.reset_to_state(&trace.qpos0, &trace.qvel0).map_err(|e| e.to_string())?;
    let mut fields = vec![
        FieldDeviation { field: "dt".into(), max_abs: dt_deviation, worst_step: None },
        FieldDeviation { field: "obs0".into(), max_abs: max_abs_deviation(obs0, &trace.obs0), worst_step: None },
    ];

    let mut obs = Worst::new("obs");
    let mut reward = Worst::new("reward");
    let mut info: Vec<(String, Worst)> = Vec::new();
    let mut skipped_info_keys = Vec::new();
    let mut terminated_mismatches = Vec::new();
    let mut truncated_mismatches = Vec::new();
    for (t, action) in trace.actions.iter().enumerate() {
        let step = env.step(action).map_err(|e| format!("step {t}: {e}"))?;
        obs.record(t, max_abs_deviation(env.obs(), &trace.obs[t]));
        reward.record(t, max_abs_deviation(&[step.reward], &[trace.rewards[t]]));
        if step.terminated != trace.terminated[t] {
            terminated_mismatches.push(t);
        }
        if step.truncated != trace.truncated[t] {
            truncated_mismatches.push(t);
        }
        for (key, values) in &trace.info_keys_numeric {
            let ours = env.info().get(key);
            if ours.is_empty() {
                if t == 0 {
                    skipped_info_keys.push(key.clone());
                }
                continue;
            }
            let deviation = max_abs_deviation(&ours, values[t].as_slice());
            match info.iter_mut().find(|(k, _)| k == key) {
                Some((_, worst)) => worst.record(t, deviation),
                None => {
                    let mut worst = Worst::new(format!("info.{key}"));
                    worst.record(t, deviation);
                    info.push((key.clone(), worst));
                }
            }
        }
    }
    fields.push(obs.finish());
    fields.push(reward.finish());
    fields.extend(info.into_iter().map(|(_, w)| w.finish()));
    Ok(ReplayReport {
        env: spec.id.to_string(),
        steps: trace.actions.len(),
        fields,
        skipped_info_keys,
        terminated_mismatches,
        truncated_mismatches,
    })
}

/// Loads and replays a trace file.
pub fn replay_file(path: &Path) -> Result<ReplayReport, TraceError> {
    let trace = Trace::load(path)?;
    replay(&trace).map_err(|message| TraceError::Inconsistent { path: path.display().to_string(), message })
}
