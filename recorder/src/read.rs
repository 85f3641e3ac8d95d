//! Reading recordings: the messages, the metadata and a summary per
//! channel, for `pwf info`, replay and the tests.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use mcap::records::Record;

use crate::offsets::{is_clock_offset, ClockOffsets};
use crate::stats::{Stats, StreamStats};
use crate::{sink, Error};

/// One message of a recording, owned.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// Channel topic: the pwf key.
    pub topic: String,
    /// Schema name, `pwf.<Type>/<major>`.
    pub schema: String,
    /// The publisher instance (the channel's `pwf.publisher`; empty for a
    /// file that does not say).
    pub publisher: String,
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

/// A recording's shape without its payloads: what `pwf info` and
/// `pwf rig up` print, in memory proportional to the channels, not the file.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Messages in the file.
    pub messages: u64,
    /// Per-channel summary, by topic.
    pub channels: BTreeMap<String, ChannelSummary>,
    /// Metadata records, by name (the last one of each name wins).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The agents' measured clock offsets.
    pub clock_offsets: ClockOffsets,
    /// Messages of each Foxglove view, by topic (not in `messages`).
    pub views: BTreeMap<String, u64>,
    /// The files read: one, or every file of a split recording.
    pub files: Vec<PathBuf>,
}

fn open(path: &Path) -> Result<impl std::io::Read, Error> {
    counted(path, |_| {})
}

/// The file buffered, `read` told the bytes of every read from the disk.
fn counted<F: FnMut(usize)>(
    path: &Path,
    read: F,
) -> Result<std::io::BufReader<Counted<std::fs::File, F>>, Error> {
    let file = std::fs::File::open(path).map_err(Error::io(path))?;
    Ok(std::io::BufReader::with_capacity(
        1 << 20,
        Counted { inner: file, read },
    ))
}

/// A reader that tells of every read: what a progress bar counts.
struct Counted<R, F> {
    inner: R,
    read: F,
}

impl<R: std::io::Read, F: FnMut(usize)> std::io::Read for Counted<R, F> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        (self.read)(n);
        Ok(n)
    }
}

/// Calls `each` with every pwf message of one file, in file order, in
/// memory bounded by one chunk, however large the file; the Foxglove views
/// are left out (derived, not pwf samples). A split recording is several
/// files: see [`with_splits`].
pub fn for_each_message(path: &Path, each: impl FnMut(Message)) -> Result<(), Error> {
    for_each_message_counted(path, |_| {}, each)
}

/// [`for_each_message`], `read` told how many bytes of the file each read
/// took: for a progress bar over a recording of gigabytes.
pub fn for_each_message_counted(
    path: &Path,
    read: impl FnMut(usize),
    mut each: impl FnMut(Message),
) -> Result<(), Error> {
    stream_from(
        counted(path, read)?,
        path,
        |message, _| each(message),
        |_| {},
    )
}

/// [`for_each_message`], with the JSON Schema text of each message's
/// channel, if it has one: what a player republishes a stream with.
pub fn for_each_message_with_schema(
    path: &Path,
    each: impl FnMut(Message, Option<&[u8]>),
) -> Result<(), Error> {
    stream(path, each, |_| {})
}

/// Every pwf message with its schema's JSON text, in file order; the
/// Foxglove views (derived, not pwf samples) are only counted, by topic.
fn stream(
    path: &Path,
    each: impl FnMut(Message, Option<&[u8]>),
    view: impl FnMut(&str),
) -> Result<(), Error> {
    stream_from(open(path)?, path, each, view)
}

/// [`stream`] from `reader`, the file at `path`.
fn stream_from(
    reader: impl std::io::Read,
    path: &Path,
    mut each: impl FnMut(Message, Option<&[u8]>),
    mut view: impl FnMut(&str),
) -> Result<(), Error> {
    for message in mcap::io::MessageReader::new(reader) {
        let message = message.map_err(Error::mcap(path))?;
        if message.channel.message_encoding != sink::MESSAGE_ENCODING {
            view(&message.channel.topic);
            continue;
        }
        let schema = message.channel.schema.as_ref();
        each(
            Message {
                topic: message.channel.topic.clone(),
                schema: schema.map(|s| s.name.clone()).unwrap_or_default(),
                publisher: message
                    .channel
                    .metadata
                    .get(sink::PUBLISHER_METADATA)
                    .cloned()
                    .unwrap_or_default(),
                sequence: message.sequence,
                log_time_ns: message.log_time,
                publish_time_ns: message.publish_time,
                data: message.data.into_owned(),
            },
            schema.map(|s| &s.data[..]),
        );
    }
    Ok(())
}

/// The metadata records of a recording, by name, read past its chunks
/// without decompressing them.
pub fn metadata(path: &Path) -> Result<BTreeMap<String, BTreeMap<String, String>>, Error> {
    let mut out = BTreeMap::new();
    metadata_records(path, |m| {
        out.insert(m.name, m.metadata);
        ControlFlow::Continue(())
    })?;
    Ok(out)
}

/// The recording's `pwf.run` metadata (the rig, when it started, and what
/// `pwf record --run-info` added), read only as far as it: the recorder
/// writes it first, so this costs a recording's first chunks, not the
/// whole file. `None` if the file has none.
pub fn run_metadata(path: &Path) -> Result<Option<BTreeMap<String, String>>, Error> {
    let mut found = None;
    metadata_records(path, |m| {
        if m.name != sink::RUN_METADATA {
            return ControlFlow::Continue(());
        }
        found = Some(m.metadata);
        ControlFlow::Break(())
    })?;
    Ok(found)
}

/// Each metadata record of a recording in file order, until `each` breaks.
fn metadata_records(
    path: &Path,
    mut each: impl FnMut(mcap::records::Metadata) -> ControlFlow<()>,
) -> Result<(), Error> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    use std::io::Read;
    let mut file = open(path)?;
    let mut reader =
        LinearReader::new_with_options(LinearReaderOptions::default().with_emit_chunks(true));
    while let Some(event) = reader.next_event() {
        match event.map_err(Error::mcap(path))? {
            LinearReadEvent::ReadRequest(need) => {
                let read = file.read(reader.insert(need)).map_err(Error::io(path))?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { data, opcode } => {
                if opcode == mcap::records::op::METADATA {
                    if let Record::Metadata(m) =
                        mcap::parse_record(opcode, data).map_err(Error::mcap(path))?
                    {
                        if each(m).is_break() {
                            return Ok(());
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// The files of recordings as a user names them, each once, in order: a
/// recording's first file brings the splits after it, so naming the first
/// is enough, and naming them all (or a folder's files) reads none twice.
pub fn with_splits(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = Vec::new();
    for file in paths.iter().flat_map(|p| split_files(p)) {
        if !files.contains(&file) {
            files.push(file);
        }
    }
    files
}

/// The files of a split recording, in order: `base`, then `base-001.mcap`,
/// `base-002.mcap`, … as long as they exist.
pub fn split_files(base: &Path) -> Vec<PathBuf> {
    let mut files = vec![base.to_owned()];
    for index in 1.. {
        let next = sink::split_path(base, index);
        if !next.exists() {
            break;
        }
        files.push(next);
    }
    files
}

/// Reads a complete MCAP file into memory.
pub fn read(path: &Path) -> Result<Recording, Error> {
    let mut recording = Recording::default();
    stream(
        path,
        |message, schema_json| {
            if let Some(json) = schema_json {
                recording
                    .schemas
                    .entry(message.schema.clone())
                    .or_insert_with(|| String::from_utf8_lossy(json).into_owned());
            }
            recording.messages.push(message);
        },
        |_| {},
    )?;
    recording.metadata = metadata(path)?;
    Ok(recording)
}

/// Summarises a recording — every file of a split one — streaming through
/// it. The metadata of later files wins, so the loss counters are the
/// recorder's final ones.
pub fn summarize(path: &Path) -> Result<Summary, Error> {
    let mut summary = Summary::default();
    let mut views: BTreeMap<String, u64> = BTreeMap::new();
    for file in split_files(path) {
        stream(
            &file,
            |m, _| {
                summary.messages += 1;
                add_to_channels(&mut summary.channels, &m);
                summary.clock_offsets.add_message(&m.schema, &m.data);
            },
            |topic| *views.entry(topic.to_owned()).or_default() += 1,
        )?;
        summary.metadata.extend(metadata(&file)?);
        summary.files.push(file);
    }
    summary.views = views;
    finish_channels(&mut summary.channels);
    Ok(summary)
}

fn add_to_channels(channels: &mut BTreeMap<String, ChannelSummary>, m: &Message) {
    let entry = channels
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

fn finish_channels(channels: &mut BTreeMap<String, ChannelSummary>) {
    for summary in channels.values_mut() {
        summary.sequences.sort_unstable();
    }
}

/// The recorder's loss counters, from a recording's stats metadata.
pub fn stats_of(metadata: &BTreeMap<String, BTreeMap<String, String>>) -> Stats {
    metadata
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

impl Summary {
    /// The recorder's loss counters.
    pub fn stats(&self) -> Stats {
        stats_of(&self.metadata)
    }

    /// First and last capture time of the agents' data, ns. The recorder's
    /// clock offsets are left out: they are stamped on the recorder's clock,
    /// which a simulated rig's clock does not follow.
    pub fn capture_span_ns(&self) -> (u64, u64) {
        let data = self
            .channels
            .values()
            .filter(|c| !is_clock_offset(&c.schema));
        let (first, last) = data.fold((u64::MAX, 0), |(first, last), c| {
            (first.min(c.first_capture_ns), last.max(c.last_capture_ns))
        });
        if first > last {
            (0, 0)
        } else {
            (first, last)
        }
    }
}

impl Recording {
    /// The recorder's loss counters, from the stats metadata.
    pub fn stats(&self) -> Stats {
        stats_of(&self.metadata)
    }

    /// The agents' measured clock offsets.
    pub fn clock_offsets(&self) -> ClockOffsets {
        let mut offsets = ClockOffsets::default();
        for m in &self.messages {
            offsets.add_message(&m.schema, &m.data);
        }
        offsets
    }

    /// Per-channel summary, by topic.
    pub fn channels(&self) -> BTreeMap<String, ChannelSummary> {
        let mut out = BTreeMap::new();
        for m in &self.messages {
            add_to_channels(&mut out, m);
        }
        finish_channels(&mut out);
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
