//! The replay buffer of an off-policy learner: a ring of the last `capacity` transitions, kept in
//! memory as f32 (what the nets see), and appended as it fills to a file beside the run's
//! checkpoints, so that a checkpoint need record only how many transitions were pushed.
//!
//! A resumed run truncates the file to that count, the transitions pushed after the checkpoint
//! being ones the resumed run pushes again, and reloads the ring from its tail: the buffer is
//! bit for bit the one the interrupted run had. A Humanoid buffer of a million transitions is
//! about 2.9 GB; it is written once, never rewritten whole.

use std::fs::{File, OpenOptions};
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use rand::Rng;

/// One transition as it is pushed: observations of `obs_width` values (the env's observation,
/// with an absorbing indicator appended where the learner uses absorbing states).
pub struct Transition<'a> {
    pub obs: &'a [f64],
    /// The action in the actor's squashed space, [−1, 1].
    pub action: &'a [f64],
    /// The env's reward (what a learner on the true reward is trained on).
    pub reward: f64,
    pub next_obs: &'a [f64],
    /// Whether bootstrapping stops here: a termination without absorbing states. A time-limit
    /// truncation is not one, and neither is a step into an absorbing state.
    pub terminal: bool,
}

/// A minibatch drawn from the buffer, row-major f32.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Drawn {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1 where bootstrapping stops, 0 elsewhere.
    pub terminal: Vec<f32>,
    pub rows: usize,
}

/// Bytes of one transition in the buffer's file: obs, action, reward, next obs, terminal, as f32.
pub fn record_bytes(obs_width: usize, act_dim: usize) -> usize {
    (2 * obs_width + act_dim + 2) * 4
}

pub struct ReplayBuffer {
    obs_width: usize,
    act_dim: usize,
    capacity: usize,
    /// `capacity` records of `record_len` values, filled from the front, then overwritten oldest
    /// first.
    data: Vec<f32>,
    /// Transitions pushed since the run began.
    pushed: u64,
    file: Option<(PathBuf, BufWriter<File>)>,
}

impl ReplayBuffer {
    /// An empty buffer in memory only.
    pub fn new(obs_width: usize, act_dim: usize, capacity: usize) -> Self {
        assert!(capacity > 0, "a replay buffer holds at least one transition");
        Self { obs_width, act_dim, capacity, data: Vec::new(), pushed: 0, file: None }
    }

    /// An empty buffer that appends every transition to `path` (created, or emptied).
    pub fn with_file(obs_width: usize, act_dim: usize, capacity: usize, path: &Path) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut buffer = Self::new(obs_width, act_dim, capacity);
        buffer.file = Some((path.to_path_buf(), BufWriter::new(file)));
        Ok(buffer)
    }

    /// The buffer as it stood when `pushed` transitions had been appended to `path`: the file is
    /// cut back to them, and the last `capacity` of them are loaded.
    pub fn resume(obs_width: usize, act_dim: usize, capacity: usize, path: &Path, pushed: u64) -> Result<Self> {
        let mut buffer = Self::new(obs_width, act_dim, capacity);
        let record = buffer.record_len() * 4;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .with_context(|| format!("opening the replay buffer {}", path.display()))?;
        let bytes = file.metadata()?.len();
        let needed = pushed * record as u64;
        ensure!(
            bytes >= needed,
            "{} holds {} transitions, but the checkpoint needs {pushed}: the replay file is not the run's, or was \
             cut short",
            path.display(),
            bytes / record as u64
        );
        file.set_len(needed).with_context(|| format!("truncating {}", path.display()))?;
        let kept = pushed.min(capacity as u64);
        file.seek(SeekFrom::Start((pushed - kept) * record as u64))?;
        let mut raw = vec![0u8; kept as usize * record];
        BufReader::new(&file).read_exact(&mut raw)?;
        // The ring puts transition i at slot i % capacity.
        let values: Vec<f32> = raw.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        buffer.data = vec![0.0; kept as usize * buffer.record_len()];
        let rl = buffer.record_len();
        for (j, rec) in values.chunks_exact(rl).enumerate() {
            let i = pushed - kept + j as u64;
            let slot = (i % capacity as u64) as usize;
            buffer.data[slot * rl..(slot + 1) * rl].copy_from_slice(rec);
        }
        buffer.pushed = pushed;
        file.seek(SeekFrom::End(0))?;
        buffer.file = Some((path.to_path_buf(), BufWriter::new(file)));
        Ok(buffer)
    }

    fn record_len(&self) -> usize {
        record_bytes(self.obs_width, self.act_dim) / 4
    }

    /// Transitions held (at most the capacity).
    pub fn len(&self) -> usize {
        (self.pushed as usize).min(self.capacity)
    }

    pub fn is_empty(&self) -> bool {
        self.pushed == 0
    }

    /// Transitions pushed since the run began (what a checkpoint records).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    pub fn push(&mut self, t: &Transition) -> Result<()> {
        if t.obs.len() != self.obs_width || t.next_obs.len() != self.obs_width || t.action.len() != self.act_dim {
            bail!(
                "a transition of widths ({}, {}, {}) into a buffer of ({}, {}, {})",
                t.obs.len(),
                t.action.len(),
                t.next_obs.len(),
                self.obs_width,
                self.act_dim,
                self.obs_width
            );
        }
        let rl = self.record_len();
        let mut record = Vec::with_capacity(rl);
        record.extend(t.obs.iter().map(|&v| v as f32));
        record.extend(t.action.iter().map(|&v| v as f32));
        record.push(t.reward as f32);
        record.extend(t.next_obs.iter().map(|&v| v as f32));
        record.push(if t.terminal { 1.0 } else { 0.0 });
        let slot = (self.pushed % self.capacity as u64) as usize;
        if self.data.len() < (slot + 1) * rl {
            self.data.extend_from_slice(&record);
        } else {
            self.data[slot * rl..(slot + 1) * rl].copy_from_slice(&record);
        }
        if let Some((path, file)) = &mut self.file {
            let bytes: Vec<u8> = record.iter().flat_map(|v| v.to_le_bytes()).collect();
            file.write_all(&bytes).with_context(|| format!("appending to {}", path.display()))?;
        }
        self.pushed += 1;
        Ok(())
    }

    /// Writes what is buffered to the file (before a checkpoint records `pushed`).
    pub fn flush(&mut self) -> Result<()> {
        if let Some((path, file)) = &mut self.file {
            file.flush().with_context(|| format!("writing {}", path.display()))?;
            file.get_ref().sync_data().with_context(|| format!("syncing {}", path.display()))?;
        }
        Ok(())
    }

    /// `rows` transitions drawn uniformly with replacement.
    pub fn sample(&self, rows: usize, rng: &mut impl Rng) -> Drawn {
        let (w, a, rl) = (self.obs_width, self.act_dim, self.record_len());
        let mut d = Drawn { rows, ..Drawn::default() };
        for _ in 0..rows {
            let slot = rng.random_range(0..self.len());
            let rec = &self.data[slot * rl..(slot + 1) * rl];
            d.obs.extend_from_slice(&rec[..w]);
            d.actions.extend_from_slice(&rec[w..w + a]);
            d.rewards.push(rec[w + a]);
            d.next_obs.extend_from_slice(&rec[w + a + 1..2 * w + a + 1]);
            d.terminal.push(rec[2 * w + a + 1]);
        }
        d
    }

    /// The transitions held, oldest first.
    pub fn held(&self) -> Vec<Drawn> {
        let (w, a, rl) = (self.obs_width, self.act_dim, self.record_len());
        let first = self.pushed - self.len() as u64;
        (first..self.pushed)
            .map(|i| {
                let slot = (i % self.capacity as u64) as usize;
                let rec = &self.data[slot * rl..(slot + 1) * rl];
                Drawn {
                    obs: rec[..w].to_vec(),
                    actions: rec[w..w + a].to_vec(),
                    rewards: vec![rec[w + a]],
                    next_obs: rec[w + a + 1..2 * w + a + 1].to_vec(),
                    terminal: vec![rec[2 * w + a + 1]],
                    rows: 1,
                }
            })
            .collect()
    }

    pub fn path(&self) -> Option<&Path> {
        self.file.as_ref().map(|(p, _)| p.as_path())
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    fn t(i: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let v = i as f64;
        (vec![v, v + 0.5], vec![-v / 100.0], vec![v + 1.0, v + 1.5])
    }

    fn fill(buffer: &mut ReplayBuffer, range: std::ops::Range<usize>) {
        for i in range {
            let (o, a, n) = t(i);
            buffer
                .push(&Transition { obs: &o, action: &a, reward: i as f64, next_obs: &n, terminal: i % 7 == 0 })
                .unwrap();
        }
    }

    /// A ring that has wrapped, resumed from a file with transitions past the checkpoint, holds
    /// exactly what the uninterrupted buffer held, and draws the same minibatches.
    #[test]
    fn a_resumed_buffer_is_the_interrupted_one_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("zoo-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("replay.bin");
        let mut straight = ReplayBuffer::new(2, 1, 10);
        fill(&mut straight, 0..25);
        let mut interrupted = ReplayBuffer::with_file(2, 1, 10, &path).unwrap();
        fill(&mut interrupted, 0..17);
        interrupted.flush().unwrap();
        // The checkpoint was at 13; 4 more were written before the kill.
        drop(interrupted);
        let mut resumed = ReplayBuffer::resume(2, 1, 10, &path, 13).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 13 * 7 * 4);
        fill(&mut resumed, 13..25);
        resumed.flush().unwrap();
        assert_eq!(resumed.pushed(), 25);
        assert_eq!(resumed.data, straight.data);
        let (mut r1, mut r2) = (rand_chacha::ChaCha8Rng::seed_from_u64(3), rand_chacha::ChaCha8Rng::seed_from_u64(3));
        assert_eq!(resumed.sample(32, &mut r1), straight.sample(32, &mut r2));
        // Only the last 10 are held: the oldest drawn is transition 15.
        let d = resumed.sample(200, &mut r1);
        let min = d.rewards.iter().copied().fold(f32::INFINITY, f32::min);
        assert_eq!(min, 15.0);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 25 * 7 * 4);
        // A checkpoint that needs more than the file holds is refused.
        drop(resumed);
        assert!(ReplayBuffer::resume(2, 1, 10, &path, 26).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
