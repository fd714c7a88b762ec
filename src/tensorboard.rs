//! TensorBoard event files beside a run's `metrics.csv`: the same scalars under the same names,
//! with `env_steps` as the step axis, and the run's config as text.
//!
//! An event file is a TFRecord stream: each record is its length (u64, little-endian), the
//! masked CRC-32C of those 8 bytes, the payload (an `Event` protobuf) and the payload's masked
//! CRC-32C. The messages below are the few fields of TensorFlow's `event.proto`,
//! `summary.proto` and `tensor.proto` that scalars and text need, with their field numbers.
//!
//! `metrics.csv` stays the source of truth. When a run starts or resumes, the event file is
//! written anew from the CSV as it stands (which a resume has cut back to its checkpoint), so
//! TensorBoard sees every row exactly once, whatever happened between the sittings.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use prost::Message;

#[derive(Clone, PartialEq, Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(oneof = "What", tags = "3, 5")]
    what: Option<What>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
enum What {
    #[prost(string, tag = "3")]
    FileVersion(String),
    #[prost(message, tag = "5")]
    Summary(Summary),
}

#[derive(Clone, PartialEq, Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<Value>,
}

#[derive(Clone, PartialEq, Message)]
struct Value {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(message, optional, tag = "9")]
    metadata: Option<SummaryMetadata>,
    #[prost(oneof = "Kind", tags = "2, 8")]
    kind: Option<Kind>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
enum Kind {
    #[prost(float, tag = "2")]
    SimpleValue(f32),
    #[prost(message, tag = "8")]
    Tensor(TensorProto),
}

#[derive(Clone, PartialEq, Message)]
struct SummaryMetadata {
    #[prost(message, optional, tag = "1")]
    plugin_data: Option<PluginData>,
}

#[derive(Clone, PartialEq, Message)]
struct PluginData {
    #[prost(string, tag = "1")]
    plugin_name: String,
}

#[derive(Clone, PartialEq, Message)]
struct TensorProto {
    /// `DT_STRING`.
    #[prost(int32, tag = "1")]
    dtype: i32,
    #[prost(message, optional, tag = "2")]
    tensor_shape: Option<TensorShape>,
    #[prost(bytes = "vec", repeated, tag = "8")]
    string_val: Vec<Vec<u8>>,
}

#[derive(Clone, PartialEq, Message)]
struct TensorShape {
    #[prost(message, repeated, tag = "2")]
    dim: Vec<Dim>,
}

#[derive(Clone, PartialEq, Message)]
struct Dim {
    #[prost(int64, tag = "1")]
    size: i64,
}

const DT_STRING: i32 = 7;

/// TFRecord's masked CRC-32C.
fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Whether `name` is a TensorBoard event file.
pub fn is_event_file(name: &str) -> bool {
    name.starts_with("events.out.tfevents.")
}

/// The event file of a run folder, appended row by row.
pub struct EventWriter {
    path: PathBuf,
    out: BufWriter<File>,
    columns: Vec<String>,
    step_column: usize,
}

impl EventWriter {
    /// Replaces the folder's event files with one holding `config` (as text) and every row of
    /// `metrics` (a `metrics.csv`, header first).
    pub fn rewrite(dir: &Path, metrics: &str, config: &str) -> Result<Self> {
        for entry in std::fs::read_dir(dir)?.flatten() {
            if entry.file_name().to_str().is_some_and(is_event_file) {
                std::fs::remove_file(entry.path()).with_context(|| format!("removing {}", entry.path().display()))?;
            }
        }
        let mut lines = metrics.lines();
        let columns: Vec<String> = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
        let step_column =
            columns.iter().position(|c| c == "env_steps").context("metrics.csv has no env_steps column")?;
        let name = format!("events.out.tfevents.{}.{}", now() as u64, crate::run::hostname());
        let path = dir.join(name);
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = Self { path, out: BufWriter::new(file), columns, step_column };
        w.event(0, What::FileVersion("brain.Event:2".into()))?;
        let text = Value {
            tag: "config".into(),
            metadata: Some(SummaryMetadata { plugin_data: Some(PluginData { plugin_name: "text".into() }) }),
            kind: Some(Kind::Tensor(TensorProto {
                dtype: DT_STRING,
                tensor_shape: Some(TensorShape { dim: vec![Dim { size: 1 }] }),
                string_val: vec![format!("```\n{config}\n```").into_bytes()],
            })),
        };
        w.event(0, What::Summary(Summary { value: vec![text] }))?;
        for line in lines {
            w.row(line)?;
        }
        w.flush()?;
        Ok(w)
    }

    fn event(&mut self, step: i64, what: What) -> Result<()> {
        let payload = Event { wall_time: now(), step, what: Some(what) }.encode_to_vec();
        let len = (payload.len() as u64).to_le_bytes();
        self.out.write_all(&len)?;
        self.out.write_all(&masked_crc(&len).to_le_bytes())?;
        self.out.write_all(&payload)?;
        self.out.write_all(&masked_crc(&payload).to_le_bytes())?;
        Ok(())
    }

    /// One metrics row: every column but the step axis as a scalar of its name (NaN cells, such
    /// as `eval_return` between checkpoints, are left out).
    pub fn row(&mut self, line: &str) -> Result<()> {
        let fields: Vec<&str> = line.split(',').collect();
        let step: f64 = fields.get(self.step_column).and_then(|v| v.parse().ok()).context("a row without env_steps")?;
        let value = self
            .columns
            .iter()
            .zip(&fields)
            .enumerate()
            .filter(|(i, _)| *i != self.step_column)
            .filter_map(|(_, (tag, v))| v.parse::<f64>().ok().filter(|x| x.is_finite()).map(|x| (tag, x)))
            .map(|(tag, x)| Value { tag: tag.clone(), metadata: None, kind: Some(Kind::SimpleValue(x as f32)) })
            .collect();
        self.event(step as i64, What::Summary(Summary { value }))
    }

    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().with_context(|| format!("writing {}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CRC is CRC-32C: RFC 3720's test vector, 32 zero bytes, gives 0x8a9136aa.
    #[test]
    fn records_are_framed_with_masked_crc32c() {
        let crc = crc32c::crc32c(&[0u8; 32]);
        assert_eq!(crc, 0x8a91_36aa);
        assert_eq!(masked_crc(&[0u8; 32]), 0x8a91_36aau32.rotate_right(15).wrapping_add(0xa282_ead8));
    }
}
