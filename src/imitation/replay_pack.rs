//! An off-policy run's replay buffer carried as the actions that made it.
//!
//! The replay file holds every transition a run pushed, observations and all: 116 bytes a
//! transition on Hopper, 888 on Ant, 2.9 kB on Humanoid, too much to carry an unfinished run
//! from one machine to another (in git, say). But the transitions are a function of the run's
//! seed and of its actions: the env starts from the seed, the warm-up's random actions come
//! from it too, and the actor's actions were f32 before they were widened, so the file stores
//! them exactly. A pack keeps the actor's actions and the sha256 of the file; unpacking steps a
//! fresh env through them, pushing what the loop pushed, and keeps the result only if its
//! checksum is the packed one. A machine whose physics rounded differently says so, instead of
//! resuming a run from a buffer that is not its own.
//!
//! The actions are split into chunks of a fixed number of rows ([`CHUNK_ROWS`]): each full chunk
//! is a file of its own that later packs of the same run leave as it is, and the pack's head
//! (`replay.actions.safetensors`) holds the rows after the last full chunk, the checksums of the
//! chunks, and what the run must agree with. A run carried between machines many times (in git,
//! say) then adds a chunk now and then and rewrites only its head, instead of rewriting all its
//! actions each time: 2 M Humanoid steps are 136 MB of actions, and 6.8 MB a chunk.

use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use safetensors::tensor::{Dtype, TensorView};
use sha2::{Digest, Sha256};

use super::offpolicy::{OffPolicyConfig, act_rng, augment, replay_path, store_step, warm_up_action};
use crate::checkpoint::{Checkpoint, write_atomic};
use crate::envs::{Env, MujocoEnv};
use crate::rl::replay::ReplayBuffer;
use crate::rl::sac::to_env;
use crate::run::last_path;

pub const FORMAT: &str = "zoo-replay-actions";

/// Rows of actions in a full chunk.
pub const CHUNK_ROWS: usize = 100_000;

/// The pack's head in a run folder.
pub fn pack_path(dir: &Path) -> PathBuf {
    dir.join("replay.actions.safetensors")
}

/// The pack's full chunk `index` in a run folder.
pub fn chunk_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("replay.actions.chunk-{index:03}.safetensors"))
}

/// What a pack holds, and what it stands for.
#[derive(Debug, Clone, PartialEq)]
pub struct Packed {
    pub env_steps: u64,
    /// Transitions of the replay file it stands for.
    pub transitions: u64,
    pub replay_bytes: u64,
    pub pack_bytes: u64,
    pub replay_sha256: String,
}

/// What a pack must agree with: the run's checkpoint.
struct RunAtCheckpoint {
    task: &'static dyn crate::envs::Task,
    config: OffPolicyConfig,
    seed: u64,
    env_steps: u64,
    pushed: u64,
    /// The observation the env stood at (after any reset), to tell a diverged replay early.
    obs: Vec<f64>,
}

impl RunAtCheckpoint {
    fn load(dir: &Path) -> Result<Self> {
        let last = last_path(dir);
        let ckpt = Checkpoint::load(&last)?;
        let shown = last.display();
        let meta = |k: &str| {
            ckpt.meta(k).with_context(|| format!("{shown} has no {k}: it is not an off-policy run's checkpoint"))
        };
        let config: OffPolicyConfig =
            serde_json::from_str(meta("config")?).with_context(|| format!("{shown}: its config is not off-policy"))?;
        let task = crate::envs::task_by_name(meta("env")?)?;
        let obs = ckpt.tensor("env.obs", task.spec().obs_dim, &shown.to_string())?.to_vec();
        Ok(Self {
            task,
            seed: meta("seed")?.parse()?,
            env_steps: meta("env_steps")?.parse()?,
            pushed: meta("replay_pushed")?.parse()?,
            obs,
            config,
        })
    }

    fn widths(&self) -> (usize, usize) {
        let spec = self.task.spec();
        (spec.obs_dim + usize::from(self.config.absorbing), spec.act_dim)
    }

    /// Bytes of one transition in the replay file ([`ReplayBuffer`]'s record).
    fn record_bytes(&self) -> usize {
        let (w, a) = self.widths();
        crate::rl::replay::record_bytes(w, a)
    }

    /// What a pack's head and chunks must say of the run they belong to.
    fn identity(&self) -> Vec<(String, String)> {
        [
            ("format", FORMAT.to_string()),
            ("format_version", "1".to_string()),
            ("env", self.task.spec().id.to_string()),
            ("seed", self.seed.to_string()),
            ("first_actor_step", self.first_actor_step().to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// The first env step whose action is the actor's, not the warm-up's.
    fn first_actor_step(&self) -> u64 {
        (self.config.sac.learning_starts as u64).min(self.env_steps)
    }
}

/// Packs the replay file of the run in `dir`, as far as its `last.safetensors` reaches, into
/// [`pack_path`]. Transitions written past the checkpoint (by a run stopped later) are left out,
/// as a resume would drop them.
pub fn pack(dir: &Path) -> Result<Packed> {
    pack_in_chunks(dir, CHUNK_ROWS)
}

/// [`pack`], with full chunks of `chunk_rows` rows.
pub fn pack_in_chunks(dir: &Path, chunk_rows: usize) -> Result<Packed> {
    ensure!(chunk_rows > 0, "a chunk holds at least one row");
    let run = RunAtCheckpoint::load(dir)?;
    let (width, act_dim) = run.widths();
    let replay = replay_path(dir);
    let record = run.record_bytes();
    let replay_bytes = run.pushed * record as u64;
    let file = std::fs::File::open(&replay).with_context(|| format!("opening {}", replay.display()))?;
    let held = file.metadata()?.len();
    ensure!(
        held >= replay_bytes,
        "{} holds {} transitions, but the checkpoint beside it needs {}: it is not this run's, or was cut short",
        replay.display(),
        held / record as u64,
        run.pushed
    );
    let mut reader = BufReader::new(file).take(replay_bytes);
    let (mut sha, mut actions, mut step) = (Sha256::new(), Vec::new(), 0u64);
    let first = run.first_actor_step();
    let mut buf = vec![0u8; record];
    for _ in 0..run.pushed {
        reader.read_exact(&mut buf)?;
        sha.update(&buf);
        let value = |i: usize| f32::from_le_bytes(buf[4 * i..4 * i + 4].try_into().unwrap());
        // An absorbing state's loop is the one record that no env step made.
        if run.config.absorbing && value(width - 1) == 1.0 {
            continue;
        }
        if step >= first {
            actions.extend((width..width + act_dim).map(value));
        }
        step += 1;
    }
    ensure!(
        step == run.env_steps,
        "{} holds {step} env steps where the checkpoint counts {}: it is not this run's replay file",
        replay.display(),
        run.env_steps
    );
    let replay_sha256 = format!("{:x}", sha.finalize());
    let identity = run.identity();
    let rows = actions.len() / act_dim;
    let chunks = rows / chunk_rows;
    let mut chunk_sha256 = Vec::new();
    let mut pack_bytes = 0;
    for index in 0..chunks {
        let chunk = &actions[index * chunk_rows * act_dim..(index + 1) * chunk_rows * act_dim];
        chunk_sha256.push(sha256_hex(&f32_bytes(chunk)));
        pack_bytes += write_chunk(dir, index, chunk, act_dim, &identity)?;
    }
    // A chunk past the last full one is left from a pack taken further along (before the run
    // was rolled back to an earlier checkpoint): it is not this pack's.
    for index in chunks.. {
        match std::fs::remove_file(chunk_path(dir, index)) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => break,
            Err(e) => return Err(e).with_context(|| format!("removing {}", chunk_path(dir, index).display())),
        }
    }
    let mut metadata = identity;
    metadata.extend([
        ("env_steps".to_string(), run.env_steps.to_string()),
        ("replay_pushed".to_string(), run.pushed.to_string()),
        ("replay_sha256".to_string(), replay_sha256.clone()),
        ("chunk_rows".to_string(), chunk_rows.to_string()),
        ("chunks".to_string(), chunks.to_string()),
        ("chunk_sha256".to_string(), chunk_sha256.join(",")),
    ]);
    let head = &actions[chunks * chunk_rows * act_dim..];
    let serialized = serialize_actions(head, act_dim, metadata)?;
    let out = pack_path(dir);
    write_atomic(&out, &serialized).with_context(|| format!("writing {} (nothing was replaced)", out.display()))?;
    pack_bytes += serialized.len() as u64;
    Ok(Packed { env_steps: run.env_steps, transitions: run.pushed, replay_bytes, pack_bytes, replay_sha256 })
}

/// Writes full chunk `index` unless the file there already holds it (so that a committed
/// chunk stays unchanged: the container's metadata is not written in a fixed order, so equal
/// contents need not make equal bytes). Returns the file's size.
fn write_chunk(dir: &Path, index: usize, chunk: &[f32], act_dim: usize, identity: &[(String, String)]) -> Result<u64> {
    let path = chunk_path(dir, index);
    let mut metadata = identity.to_vec();
    metadata.push(("chunk".to_string(), index.to_string()));
    if let Ok(held) = Checkpoint::load_as(&path, FORMAT) {
        let same_meta = metadata.iter().all(|(k, v)| held.meta(k) == Some(v.as_str()));
        let same_rows = held
            .values("actions", chunk.len(), "")
            .is_ok_and(|v| v.iter().zip(chunk).all(|(a, b)| *a == f64::from(*b)));
        if same_meta && same_rows {
            return Ok(std::fs::metadata(&path)?.len());
        }
    }
    let serialized = serialize_actions(chunk, act_dim, metadata)?;
    write_atomic(&path, &serialized).with_context(|| format!("writing {} (nothing was replaced)", path.display()))?;
    Ok(serialized.len() as u64)
}

/// Rows of actions as the pack's container: an f32 tensor `actions` `[rows, act_dim]`.
fn serialize_actions(actions: &[f32], act_dim: usize, metadata: Vec<(String, String)>) -> Result<Vec<u8>> {
    let bytes = f32_bytes(actions);
    let view = TensorView::new(Dtype::F32, vec![actions.len() / act_dim, act_dim], &bytes)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    safetensors::serialize([("actions", view)], &Some(metadata.into_iter().collect()))
        .map_err(|e| anyhow::anyhow!("{e:?}"))
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn sha256_hex(bytes: &[u8]) -> String {
    format!("{:x}", Sha256::digest(bytes))
}

/// The head's and the chunks' actions, in order, each chunk checked against the head's
/// checksum of it, and the chunks' bytes. A head without chunk metadata holds every row itself
/// (an earlier zoo's pack).
fn read_actions(
    dir: &Path,
    head: &Checkpoint,
    identity: &[(String, String)],
    rows: usize,
    act_dim: usize,
) -> Result<(Vec<f64>, u64)> {
    let shown = pack_path(dir).display().to_string();
    let meta = |k: &str| head.meta(k).with_context(|| format!("{shown} has no {k}"));
    let (chunk_rows, chunks): (usize, usize) = match head.meta("chunks") {
        None => (0, 0),
        Some(n) => (meta("chunk_rows")?.parse()?, n.parse()?),
    };
    ensure!(
        chunks * chunk_rows <= rows,
        "{shown} counts {chunks} chunks of {chunk_rows} rows, more than the run's {rows} actions: it is corrupt"
    );
    let sums: Vec<&str> =
        meta("chunk_sha256").map(|s| s.split(',').filter(|s| !s.is_empty()).collect()).unwrap_or_default();
    ensure!(sums.len() == chunks, "{shown} has {} chunk checksums for {chunks} chunks: it is corrupt", sums.len());
    let (mut actions, mut chunk_bytes) = (Vec::with_capacity(rows * act_dim), 0);
    for (index, want) in sums.iter().enumerate() {
        let path = chunk_path(dir, index);
        let chunk_shown = path.display().to_string();
        ensure!(path.exists(), "{shown} needs its chunk {chunk_shown}, which is missing: carry it with the head");
        let chunk = Checkpoint::load_as(&path, FORMAT)?;
        let values = chunk.values("actions", chunk_rows * act_dim, &chunk_shown)?;
        let got = sha256_hex(&f32_bytes(&values.iter().map(|v| *v as f32).collect::<Vec<_>>()));
        let ours = identity.iter().all(|(k, v)| chunk.meta(k) == Some(v.as_str()))
            && chunk.meta("chunk") == Some(index.to_string().as_str());
        ensure!(
            got == *want && ours,
            "{chunk_shown} is not the chunk {shown} was packed with (another run's, or an older pack's): pack the run \
             again where its replay file is (`zoo buffer pack`)"
        );
        actions.extend_from_slice(values);
        chunk_bytes += std::fs::metadata(&path)?.len();
    }
    actions.extend_from_slice(head.values("actions", (rows - chunks * chunk_rows) * act_dim, &shown)?);
    Ok((actions, chunk_bytes))
}

/// Rebuilds the replay file of the run in `dir` from its pack, checks it against the packed
/// checksum, and only then puts it in place (replacing any replay file there).
pub fn unpack(dir: &Path) -> Result<Packed> {
    let run = RunAtCheckpoint::load(dir)?;
    let (width, act_dim) = run.widths();
    let path = pack_path(dir);
    let shown = path.display().to_string();
    let pack = Checkpoint::load_as(&path, FORMAT)?;
    let meta = |k: &str| pack.meta(k).with_context(|| format!("{shown} has no {k}"));
    let identity = run.identity();
    let mut agrees = identity.clone();
    agrees.extend([
        ("env_steps".to_string(), run.env_steps.to_string()),
        ("replay_pushed".to_string(), run.pushed.to_string()),
    ]);
    for (key, expected) in &agrees {
        let packed = meta(key)?;
        if packed != expected {
            bail!(
                "{shown} was packed at {key} {packed}, but the checkpoint beside it has {expected}: pack it again \
                 where the run's replay file is (`zoo buffer pack`)"
            );
        }
    }
    let rows = (run.env_steps - run.first_actor_step()) as usize;
    let (actions, chunk_bytes) = read_actions(dir, &pack, &identity, rows, act_dim)?;
    if let Some(i) = actions.iter().position(|v| !(-1.0..=1.0).contains(v)) {
        bail!(
            "{shown} holds {} at row {}, outside the squashed actions' [-1, 1]: it is corrupt",
            actions[i],
            i / act_dim
        );
    }
    let expected_sha = meta("replay_sha256")?.to_string();

    let replay = replay_path(dir);
    let tmp = dir.join(format!(".replay.bin.tmp-{}", crate::checkpoint::unique_suffix()));
    let rebuilt = (|| {
        // Capacity 1: the file gets every transition; memory holds one.
        let mut buffer = ReplayBuffer::with_file(width, act_dim, 1, &tmp)?;
        let mut env = MujocoEnv::new(run.task)?;
        env.reset(Some(run.seed));
        let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
        let mut rng = act_rng(run.seed);
        let mut rows = actions.chunks_exact(act_dim);
        for step in 0..run.env_steps {
            let obs = augment(env.obs(), run.config.absorbing);
            let action = if step < run.first_actor_step() {
                warm_up_action(act_dim, &mut rng)
            } else {
                rows.next().unwrap().to_vec()
            };
            let done = env.step(&to_env(&action, &low, &high))?;
            let next = augment(env.obs(), run.config.absorbing);
            store_step(&mut buffer, run.config.absorbing, &obs, &action, &done, &next)?;
            if done.done() {
                env.reset(None);
            }
        }
        buffer.flush()?;
        ensure!(
            buffer.pushed() == run.pushed && env.obs() == run.obs.as_slice(),
            "replaying {shown} did not end where the run's checkpoint stands ({} transitions for {}, the env at \
             another observation): this machine's physics do not reproduce the run's; resume the run where it was packed",
            buffer.pushed(),
            run.pushed
        );
        let sha = sha256_of(&tmp)?;
        ensure!(
            sha == expected_sha,
            "the replay file rebuilt from {shown} has sha256 {sha}, not the packed {expected_sha}: this machine's \
             physics do not reproduce the run's, or the pack is corrupt; resume the run where it was packed"
        );
        std::fs::rename(&tmp, &replay).with_context(|| format!("moving the rebuilt file to {}", replay.display()))
    })();
    if rebuilt.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    rebuilt?;
    Ok(Packed {
        env_steps: run.env_steps,
        transitions: run.pushed,
        replay_bytes: run.pushed * run.record_bytes() as u64,
        pack_bytes: std::fs::metadata(&path)?.len() + chunk_bytes,
        replay_sha256: expected_sha,
    })
}

fn sha256_of(path: &Path) -> Result<String> {
    let mut reader = BufReader::new(std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?);
    let mut sha = Sha256::new();
    std::io::copy(&mut reader, &mut sha)?;
    Ok(format!("{:x}", sha.finalize()))
}
