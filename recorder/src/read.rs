//! Reading recordings: the messages, the metadata and a summary per
//! channel, for `pwf info`, replay and the tests.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;

use crate::stats::{Stats, StreamStats};
use crate::{sink, Error};

/// One message of a recording, owned.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// Channel topic: the pwf key.
    pub topic: String,
    /// Schema name, `pwf.<Type>/<major>`.
    pub schema: String,
    /// MCAP sequence (the low 32 bits of `seq`).
    pub sequence: u32,
    /// Receive time, ns.
    pub log_time_ns: u64,
    /// Capture time, ns.
    pub publish_time_ns: u64,
    /// The CBOR payload.
    pub data: Vec<u8>,
}

/// Everything in a recording, loaded into memory.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Messages in file order.
    pub messages: Vec<Message>,
    /// Metadata records, by name (the last one of each name wins).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Schema name → JSON Schema text.
    pub schemas: BTreeMap<String, String>,
}

/// Reads a complete MCAP file.
pub fn read(path: &Path) -> Result<Recording, Error> {
    let bytes = std::fs::read(path).map_err(Error::io(path))?;
    let mut recording = Recording::default();
    for message in mcap::MessageStream::new(&bytes).map_err(Error::mcap(path))? {
        let message = message.map_err(Error::mcap(path))?;
        let schema = message.channel.schema.as_ref();
        if let Some(schema) = schema {
            recording
                .schemas
                .entry(schema.name.clone())
                .or_insert_with(|| String::from_utf8_lossy(&schema.data).into_owned());
        }
        recording.messages.push(Message {
            topic: message.channel.topic.clone(),
            schema: schema.map(|s| s.name.clone()).unwrap_or_default(),
            sequence: message.sequence,
            log_time_ns: message.log_time,
            publish_time_ns: message.publish_time,
            data: message.data.into_owned(),
        });
    }
    for record in mcap::read::LinearReader::new(&bytes).map_err(Error::mcap(path))? {
        if let Record::Metadata(m) = record.map_err(Error::mcap(path))? {
            recording.metadata.insert(m.name, m.metadata);
        }
    }
    Ok(recording)
}

impl Recording {
    /// The recorder's loss counters, from the stats metadata.
    pub fn stats(&self) -> Stats {
        self.metadata
            .get(sink::STATS_METADATA)
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| {
                        Some((k.clone(), serde_json::from_str::<StreamStats>(v).ok()?))
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Per-channel summary, by topic.
    pub fn channels(&self) -> BTreeMap<String, ChannelSummary> {
        let mut out: BTreeMap<String, ChannelSummary> = BTreeMap::new();
        for m in &self.messages {
            let entry = out
                .entry(m.topic.clone())
                .or_insert_with(|| ChannelSummary {
                    schema: m.schema.clone(),
                    first_capture_ns: m.publish_time_ns,
                    ..Default::default()
                });
            entry.count += 1;
            entry.bytes += m.data.len() as u64;
            entry.first_capture_ns = entry.first_capture_ns.min(m.publish_time_ns);
            entry.last_capture_ns = entry.last_capture_ns.max(m.publish_time_ns);
            entry.sequences.push(m.sequence);
        }
        for summary in out.values_mut() {
            summary.sequences.sort_unstable();
        }
        out
    }
}

/// What one channel holds.
#[derive(Debug, Clone, Default)]
pub struct ChannelSummary {
    /// Schema name.
    pub schema: String,
    /// Messages.
    pub count: u64,
    /// Payload bytes.
    pub bytes: u64,
    /// Earliest capture time, ns.
    pub first_capture_ns: u64,
    /// Latest capture time, ns.
    pub last_capture_ns: u64,
    /// MCAP sequences, sorted.
    pub sequences: Vec<u32>,
}

impl ChannelSummary {
    /// Capture-time span, s.
    pub fn duration_s(&self) -> f64 {
        (self.last_capture_ns - self.first_capture_ns) as f64 * 1e-9
    }

    /// Mean rate over the span, Hz (0 for fewer than two messages).
    pub fn rate_hz(&self) -> f64 {
        if self.count < 2 {
            return 0.0;
        }
        (self.count - 1) as f64 / self.duration_s().max(1e-9)
    }

    /// Sequence numbers missing between 0 and the highest one present.
    pub fn gaps(&self) -> u64 {
        let top = self.sequences.last().map_or(0, |&s| u64::from(s) + 1);
        top.saturating_sub(self.sequences.len() as u64)
    }
}
