//! Rebuilding a complete MCAP file from one cut off by a crash or damaged
//! in the middle, streaming, in memory bounded by one record.
//!
//! An MCAP data section is a run of records, each an opcode, a 64-bit
//! length and a body. The recorder closes a chunk at least every second, so
//! a file killed with `kill -9` holds its header, schemas, channels and every
//! chunk up to the last flush, then perhaps a torn record. Recovery reads the
//! records one at a time; a record that does not parse, or a chunk whose
//! CRC or compression does not check, is damage: it is skipped, and reading
//! resumes at the next offset where a whole chunk checks out. What survives
//! (schemas, channels, messages, metadata) is written into a new file with a
//! summary, and the loss counters are recomputed per publisher from the
//! messages' `seq`, so samples lost to the damage are counted as missed.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;

use mcap::read::parse_record;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use pwf_protocol::codec;

use crate::foxglove::View;
use crate::sink::{
    ChunkCompression, McapSink, SinkOptions, MESSAGE_ENCODING, PUBLISHER_METADATA, STATS_METADATA,
};
use crate::stats::Stats;
use crate::Error;

/// What recovery salvaged, and what it could not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages written to the new file.
    pub messages: u64,
    /// Whether the input ended without its data-end record (cut off).
    pub truncated: bool,
    /// Bytes at the end that held no whole record: what the crash tore.
    pub torn_tail: u64,
    /// Damaged stretches skipped: (offset, bytes).
    pub damaged: Vec<(u64, u64)>,
    /// Samples missing from the recovered streams by their `seq`
    /// (what the damage took, and any the recorder had missed itself).
    pub missed: u64,
    /// Messages whose channel was defined in a damaged stretch, so that
    /// their topic is unknown: left out.
    pub orphans: u64,
}

impl Recovered {
    /// Bytes of the input skipped as damaged.
    pub fn damaged_bytes(&self) -> u64 {
        self.damaged.iter().map(|(_, len)| len).sum()
    }
}

/// Longest record recovery reads into memory. The recorder's chunks are
/// 4 MiB; a length beyond this is damage, not data.
const MAX_RECORD: u64 = 1 << 30;
/// An opcode and a length precede every record's body.
const FRAME: u64 = 9;
/// How much of the file the search for the next chunk reads at a time.
const SCAN_WINDOW: usize = 1 << 20;

struct Rebuild {
    sink: McapSink,
    /// Schema id → name and data.
    schemas: HashMap<u16, (String, Vec<u8>)>,
    /// Channel id → topic, schema id, publisher (`None` for a view).
    channels: HashMap<u16, (String, u16, Option<String>)>,
    stats: Stats,
    messages: u64,
    orphans: u64,
}

impl Rebuild {
    fn record(&mut self, record: Record<'_>) -> Result<(), Error> {
        match record {
            Record::Schema { header, data } => {
                self.schemas
                    .insert(header.id, (header.name, data.into_owned()));
            }
            Record::Channel(channel) => {
                let publisher = (channel.message_encoding == MESSAGE_ENCODING).then(|| {
                    channel
                        .metadata
                        .get(PUBLISHER_METADATA)
                        .cloned()
                        .unwrap_or_default()
                });
                self.channels
                    .insert(channel.id, (channel.topic, channel.schema_id, publisher));
            }
            Record::Message { header, data } => {
                let Some((topic, schema_id, publisher)) =
                    self.channels.get(&header.channel_id).cloned()
                else {
                    self.orphans += 1;
                    return Ok(());
                };
                let (schema_name, schema) =
                    self.schemas.get(&schema_id).cloned().unwrap_or_default();
                self.messages += 1;
                let times = (header.log_time as i64, header.publish_time as i64);
                let Some(publisher) = publisher else {
                    let view = View {
                        topic,
                        schema_name,
                        schema: schema.into(),
                        data: data.into_owned(),
                    };
                    return self.sink.write_view(&view, times.0, times.1);
                };
                let schema_json = String::from_utf8_lossy(&schema);
                let seq = codec::peek_seq(&data).unwrap_or(u64::from(header.sequence));
                self.stats
                    .entry(topic.clone())
                    .or_default()
                    .observe(&publisher, seq);
                self.sink.write(
                    &topic,
                    &publisher,
                    &schema_name,
                    &schema_json,
                    seq,
                    times.0,
                    times.1,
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

/// The input, read by offset.
struct Input<'a> {
    file: File,
    len: u64,
    path: &'a Path,
}

impl Input<'_> {
    /// Up to `n` bytes at `offset` (fewer at the end of the file).
    fn read(&self, offset: u64, n: u64) -> Result<Vec<u8>, Error> {
        let n = n.min(self.len.saturating_sub(offset));
        let mut buf = vec![0; n as usize];
        self.file
            .read_exact_at(&mut buf, offset)
            .map_err(Error::io(self.path))?;
        Ok(buf)
    }

    /// The record framed at `offset`: its opcode and body, if a whole,
    /// plausible one is there.
    fn frame(&self, offset: u64) -> Result<Option<(u8, Vec<u8>)>, Error> {
        if offset + FRAME > self.len {
            return Ok(None);
        }
        let head = self.read(offset, FRAME)?;
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if len > MAX_RECORD || offset + FRAME + len > self.len {
            return Ok(None);
        }
        Ok(Some((head[0], self.read(offset + FRAME, len)?)))
    }

    /// The first offset past `from` where a chunk reads and checks out,
    /// with its records; `None` when none does before the end.
    fn next_chunk(&self, from: u64) -> Result<Option<(u64, u64, Vec<Record<'static>>)>, Error> {
        let mut window_start = from;
        while window_start < self.len {
            let window = self.read(window_start, SCAN_WINDOW as u64)?;
            for at in memchr::memchr_iter(op::CHUNK, &window) {
                let offset = window_start + at as u64;
                if let Some((op::CHUNK, body)) = self.frame(offset)? {
                    if let Some(records) = chunk_records(&body) {
                        return Ok(Some((offset, FRAME + body.len() as u64, records)));
                    }
                }
            }
            window_start += window.len() as u64;
        }
        Ok(None)
    }
}

/// Every record of a chunk body, or `None` if any of it fails to parse,
/// decompress or match its CRC: a chunk is taken whole or not at all.
fn chunk_records(body: &[u8]) -> Option<Vec<Record<'static>>> {
    let Ok(Record::Chunk { header, .. }) = parse_record(op::CHUNK, body) else {
        return None;
    };
    // The reader reserves the sizes a chunk claims: a damaged one must not
    // be believed past what a record can hold.
    let sane = match header.compression.as_str() {
        "" => header.uncompressed_size == header.compressed_size,
        "zstd" | "lz4" => header.uncompressed_size <= MAX_RECORD,
        _ => false,
    };
    if !sane {
        return None;
    }
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(MAX_RECORD as usize),
    );
    let mut framed = Vec::with_capacity(FRAME as usize + body.len());
    framed.push(op::CHUNK);
    framed.extend((body.len() as u64).to_le_bytes());
    framed.extend(body);
    let mut unread = &framed[..];
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(unread.len());
                reader.insert(n).copy_from_slice(&unread[..n]);
                reader.notify_read(n);
                unread = &unread[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                records.push(parse_record(opcode, data).ok()?.into_owned());
            }
        }
    }
    Some(records)
}

/// Reads `input` as far as it is intact, skipping damage, and writes a
/// complete `output` (which must not exist). `read_up_to` is told each
/// offset of the file reached: what a progress bar shows.
pub fn recover(
    input: &Path,
    output: &Path,
    mut read_up_to: impl FnMut(u64),
) -> Result<Recovered, Error> {
    let file = File::open(input).map_err(Error::io(input))?;
    let len = file.metadata().map_err(Error::io(input))?.len();
    let input_file = Input {
        file,
        len,
        path: input,
    };
    let magic = input_file.read(0, mcap::MAGIC.len() as u64)?;
    if len == 0 {
        return Err(Error::NotMcap {
            path: input.to_owned(),
            why: "the file is empty".into(),
        });
    }
    if magic != mcap::MAGIC {
        return Err(Error::NotMcap {
            path: input.to_owned(),
            why: "it does not start with MCAP's magic bytes".into(),
        });
    }
    let sink = McapSink::create(output, SinkOptions::new(ChunkCompression::Zstd))?;
    let mut rebuild = Rebuild {
        sink,
        schemas: HashMap::new(),
        channels: HashMap::new(),
        stats: Stats::new(),
        messages: 0,
        orphans: 0,
    };
    let mut damaged = Vec::new();
    let mut truncated = true;
    let mut torn_tail = 0;
    let mut offset = mcap::MAGIC.len() as u64;
    while offset < len {
        let parsed = input_file.frame(offset)?.and_then(|(opcode, body)| {
            let records = match opcode {
                op::CHUNK => chunk_records(&body)?,
                op::DATA_END | op::FOOTER => Vec::new(),
                _ => vec![parse_record(opcode, &body).ok()?.into_owned()],
            };
            Some((opcode, FRAME + body.len() as u64, records))
        });
        let (opcode, size, records) = match parsed {
            Some(parsed) => parsed,
            None => match input_file.next_chunk(offset + 1)? {
                Some((next, size, records)) => {
                    damaged.push((offset, next - offset));
                    offset = next;
                    (op::CHUNK, size, records)
                }
                None => {
                    // Nothing whole follows: the end the crash tore off
                    // (a chunk being written, its header not yet patched).
                    torn_tail = len - offset;
                    break;
                }
            },
        };
        if matches!(opcode, op::DATA_END | op::FOOTER) {
            truncated = false;
            break;
        }
        for record in records {
            rebuild.record(record)?;
        }
        offset += size;
        read_up_to(offset.min(len));
    }
    let missed = rebuild.stats.values().map(|s| s.missed).sum();
    let mut note = BTreeMap::new();
    note.insert("source".to_owned(), input.display().to_string());
    note.insert("truncated".to_owned(), truncated.to_string());
    note.insert(
        "damaged".to_owned(),
        serde_json::to_string(&damaged).expect("pairs serialise"),
    );
    note.insert("orphans".to_owned(), rebuild.orphans.to_string());
    note.insert("torn_tail_bytes".to_owned(), torn_tail.to_string());
    rebuild.sink.add_metadata("pwf.recovered", note)?;
    let (messages, orphans) = (rebuild.messages, rebuild.orphans);
    rebuild.sink.finish(&rebuild.stats)?;
    Ok(Recovered {
        messages,
        truncated,
        torn_tail,
        damaged,
        missed,
        orphans,
    })
}
