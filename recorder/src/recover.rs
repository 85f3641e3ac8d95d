//! Rebuilding a complete MCAP file from one cut off by a crash.
//!
//! The recorder closes a chunk at least every second, so a file killed with
//! `kill -9` holds its header, schemas, channels and every chunk up to the
//! last flush, then perhaps a torn record. Recovery reads records until the
//! first one that does not parse, re-writes schemas, channels, messages and
//! metadata into a new file with a summary, and recomputes the loss
//! counters from the messages' sequence numbers.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use mcap::read::{ChunkReader, LinearReader, Options};
use mcap::records::Record;
use pwf_protocol::codec::AnySample;

use crate::foxglove::View;
use crate::sink::{ChunkCompression, McapSink, SinkOptions, MESSAGE_ENCODING, STATS_METADATA};
use crate::stats::Stats;
use crate::Error;

/// What recovery salvaged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages written to the new file.
    pub messages: u64,
    /// Whether the input ended in a torn or truncated record.
    pub truncated: bool,
}

struct Rebuild {
    sink: McapSink,
    /// Schema id → name and data.
    schemas: HashMap<u16, (String, Vec<u8>)>,
    /// Channel id → topic, schema id, and whether it is a Foxglove view.
    channels: HashMap<u16, (String, u16, bool)>,
    stats: Stats,
    messages: u64,
}

impl Rebuild {
    fn record(&mut self, record: Record<'_>) -> Result<(), Error> {
        match record {
            Record::Schema { header, data } => {
                self.schemas
                    .insert(header.id, (header.name, data.into_owned()));
            }
            Record::Channel(channel) => {
                let view = channel.message_encoding != MESSAGE_ENCODING;
                self.channels
                    .insert(channel.id, (channel.topic, channel.schema_id, view));
            }
            Record::Message { header, data } => {
                let Some((topic, schema_id, view)) = self.channels.get(&header.channel_id).cloned()
                else {
                    return Ok(());
                };
                let (schema_name, schema) =
                    self.schemas.get(&schema_id).cloned().unwrap_or_default();
                self.messages += 1;
                if view {
                    let view = View {
                        topic,
                        schema_name,
                        schema: schema.into(),
                        data: data.into_owned(),
                    };
                    let times = (header.log_time as i64, header.publish_time as i64);
                    return self.sink.write_view(&view, times.0, times.1);
                }
                let schema_json = String::from_utf8_lossy(&schema);
                let seq = AnySample::decode(&schema_name, &data)
                    .map(|s| s.seq())
                    .unwrap_or(u64::from(header.sequence));
                self.stats.entry(topic.clone()).or_default().observe(seq);
                self.sink.write(
                    &topic,
                    &schema_name,
                    &schema_json,
                    seq,
                    header.log_time as i64,
                    header.publish_time as i64,
                    &data,
                )?;
            }
            Record::Metadata(m) if m.name != STATS_METADATA => {
                self.sink.add_metadata(&m.name, m.metadata)?;
            }
            _ => {}
        }
        Ok(())
    }
}

/// Reads `input` as far as it is intact and writes a complete `output`.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, Error> {
    let bytes = std::fs::read(input).map_err(Error::io(input))?;
    let sink = McapSink::create(
        output,
        SinkOptions {
            compression: ChunkCompression::Zstd,
            split_bytes: None,
            split_duration: None,
        },
    )?;
    let mut rebuild = Rebuild {
        sink,
        schemas: HashMap::new(),
        channels: HashMap::new(),
        stats: Stats::new(),
        messages: 0,
    };
    let mut truncated = false;
    let reader = LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(Error::mcap(input))?;
    'records: for record in reader {
        let Ok(record) = record else {
            truncated = true;
            break;
        };
        match record {
            Record::Chunk { header, data } => {
                let Ok(chunk) = ChunkReader::new(header, &data) else {
                    truncated = true;
                    break;
                };
                for inner in chunk {
                    let Ok(inner) = inner else {
                        truncated = true;
                        break 'records;
                    };
                    rebuild.record(inner)?;
                }
            }
            Record::DataEnd(_) | Record::Footer(_) => break,
            other => rebuild.record(other)?,
        }
    }
    let mut note = BTreeMap::new();
    note.insert("source".to_owned(), input.display().to_string());
    note.insert("truncated".to_owned(), truncated.to_string());
    rebuild.sink.add_metadata("pwf.recovered", note)?;
    let messages = rebuild.messages;
    rebuild.sink.finish(&rebuild.stats)?;
    Ok(Recovered {
        messages,
        truncated,
    })
}
