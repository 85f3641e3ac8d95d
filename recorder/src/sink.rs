//! Writing MCAP: one channel per key, CBOR messages described by their JSON
//! Schema, compressed chunks, metadata, and splitting by size or duration.
//!
//! Chunks are closed and flushed to the OS at least every
//! [`FLUSH_INTERVAL`]: that bounds what a `kill -9` loses to the last
//! interval, and `pwf recover` rebuilds a complete file from the rest.
//! What reaches the OS survives the process, not the machine: [`Fsync`]
//! says how often the file is also forced to the disk.
//!
//! A recording is never overwritten: a file that exists already, the first
//! or any split beside it, is an error ([`Error::Exists`]). A fresh name
//! would be quieter, but then `pwf info`, `pwf features` and a user's
//! scripts would read the old recording under the name they gave, and the
//! new one would be where nobody looks.
//!
//! Each publisher instance of a key gets a channel of its own (same topic,
//! the publisher's id in the channel's `pwf.publisher` metadata), so an
//! agent restarted mid-run is two channels whose sequences each count from
//! 0, and recovery keeps them apart.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mcap::{records::MessageHeader, Compression, WriteOptions, Writer};

use pwf_protocol::codec::{AnySample, Header};

use crate::foxglove::{self, View};
use crate::stats::Stats;
use crate::Error;

/// The metadata record a recorder writes first, describing the run: the
/// rig, when it started, and what `pwf record --run-info` added.
pub const RUN_METADATA: &str = "pwf.run";

/// Longest time a received sample waits in memory before reaching the OS.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);
/// Message encoding of every pwf channel.
pub const MESSAGE_ENCODING: &str = "cbor";
/// Schema and message encoding of Foxglove views.
pub const VIEW_ENCODING: &str = "protobuf";
/// MCAP profile: none of the registered ones fits CBOR samples.
pub const PROFILE: &str = "pwf";
/// Name of the metadata record that holds the loss counters.
pub const STATS_METADATA: &str = "pwf.stats";
/// Channel metadata key naming the publisher instance of a pwf channel.
pub const PUBLISHER_METADATA: &str = "pwf.publisher";

/// How often the file is forced to the disk (`fsync`), beyond the flush to
/// the OS every [`FLUSH_INTERVAL`] that survives a killed process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fsync {
    /// Never: the OS writes back on its own (within about 30 s on Linux).
    /// A power cut can lose that much; a crash of the recorder loses nothing.
    Never,
    /// After every flush: a power cut loses at most [`FLUSH_INTERVAL`], at
    /// the cost of waiting for the disk twice a second.
    EveryFlush,
    /// At most this often: a bound on what a power cut loses in between.
    Every(Duration),
}

impl std::str::FromStr for Fsync {
    type Err = String;

    /// `never`, `flush`, or a number of seconds.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "never" => Ok(Fsync::Never),
            "flush" => Ok(Fsync::EveryFlush),
            seconds => match seconds.parse::<f64>() {
                Ok(s) if s > 0.0 && s.is_finite() => Ok(Fsync::Every(Duration::from_secs_f64(s))),
                _ => Err(format!(
                    "{seconds:?} is not never, flush or a positive number of seconds"
                )),
            },
        }
    }
}

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ChunkCompression {
    /// Best ratio.
    Zstd,
    /// Fastest.
    Lz4,
    /// None.
    None,
}

/// How to write and split recordings.
#[derive(Debug, Clone)]
pub struct SinkOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// Start a new file past this many bytes of messages.
    pub split_bytes: Option<u64>,
    /// Start a new file past this much receive time.
    pub split_duration: Option<Duration>,
    /// Threads compressing zstd chunks (0: the writer's own thread).
    pub compression_threads: u32,
    /// The compressor's level ([`DEFAULT_COMPRESSION_LEVEL`]; 0 is the
    /// library's default, zstd 3).
    pub compression_level: u32,
    /// When the file is forced to the disk.
    pub fsync: Fsync,
}

impl SinkOptions {
    /// zstd chunks on one thread per core, no splits, no fsync: what
    /// recovery, import and tests write.
    pub fn new(compression: ChunkCompression) -> Self {
        Self {
            compression,
            split_bytes: None,
            split_duration: None,
            compression_threads: default_compression_threads(),
            compression_level: DEFAULT_COMPRESSION_LEVEL,
            fsync: Fsync::Never,
        }
    }
}

/// zstd's fastest level. Most of a rig's bytes are images that are JPEG or
/// PNG already, which no level shrinks further: against zstd's default (3)
/// it wrote 1.9× faster, views included, for a file 2.5 % larger
/// (docs/recorder.md).
pub const DEFAULT_COMPRESSION_LEVEL: u32 = 1;

/// One zstd thread per core: chunks compress beside the writer.
pub fn default_compression_threads() -> u32 {
    std::thread::available_parallelism().map_or(1, |n| n.get() as u32)
}

/// The MCAP file(s) of one recording.
pub struct McapSink {
    base: PathBuf,
    options: SinkOptions,
    writer: Writer<BufWriter<File>>,
    /// The file under `writer`, for fsync.
    file: File,
    path: PathBuf,
    files: Vec<PathBuf>,
    /// Schema ids by name and JSON text: one name may come with two texts
    /// (a type pwf does not know, from two publishers' manifests).
    schemas: HashMap<(String, Vec<u8>), u16>,
    /// Channel id by topic, then publisher ("" for views): looked up for
    /// every sample without building a key.
    channels: HashMap<String, HashMap<String, u16>>,
    /// Metadata repeated at the start of every split file.
    metadata: Vec<(String, BTreeMap<String, String>)>,
    bytes_in_file: u64,
    file_opened: Instant,
    last_flush: Instant,
    last_sync: Instant,
}

/// A decoded pwf sample, its Foxglove views built, ready for
/// [`McapSink::write_prepared`]. Building the views is most of the work
/// before the writing, so it can be done on another thread
/// ([`crate::write_path`]).
pub struct Prepared {
    key: String,
    publisher: String,
    schema_name: String,
    seq: u64,
    /// The capture time from the envelope: the message's publish time.
    capture_ns: i64,
    /// The receive time: the message's log time.
    log_time_ns: i64,
    payload: Vec<u8>,
    views: Vec<View>,
    /// Of a type this build does not know: its JSON Schema comes from the
    /// publisher's manifest.
    opaque: bool,
}

impl Prepared {
    /// The sample `payload` of `publisher` on channel `key`, decoded as
    /// `sample` of schema `schema_name`, received at `log_time_ns`; with
    /// its Foxglove views when `views`.
    pub fn new(
        key: String,
        publisher: String,
        schema_name: String,
        sample: &AnySample,
        payload: Vec<u8>,
        log_time_ns: i64,
        views: bool,
    ) -> Self {
        let views = if views {
            foxglove::views(&key, sample)
        } else {
            Vec::new()
        };
        Self {
            key,
            publisher,
            schema_name,
            seq: sample.seq(),
            capture_ns: sample.t_ns(),
            log_time_ns,
            payload,
            views,
            opaque: false,
        }
    }

    /// A sample of a type this build does not know (a third party's), by
    /// its envelope `header`: written as it came, with no views.
    pub fn opaque(
        key: String,
        publisher: String,
        schema_name: String,
        header: Header,
        payload: Vec<u8>,
        log_time_ns: i64,
    ) -> Self {
        Self {
            key,
            publisher,
            schema_name,
            seq: header.seq,
            capture_ns: header.t_ns,
            log_time_ns,
            payload,
            views: Vec::new(),
            opaque: true,
        }
    }

    /// Whether it is of a type this build does not know.
    pub fn is_opaque(&self) -> bool {
        self.opaque
    }

    /// Its key: the channel's topic.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The publisher instance it came from.
    pub fn publisher(&self) -> &str {
        &self.publisher
    }

    /// The bytes it holds: payload and views.
    pub fn bytes(&self) -> usize {
        self.payload.len() + self.views.iter().map(|v| v.data.len()).sum::<usize>()
    }
}

/// The JSON Schema of a type this build does not know: pwf's envelope,
/// the body left open.
fn envelope_schema(schema_name: &str) -> String {
    serde_json::json!({
        "title": schema_name,
        "description": "a pwf sample of a type this recorder does not know: its envelope",
        "type": "object",
        "required": ["seq", "t_ns", "body"],
        "properties": {
            "seq": { "type": "integer", "minimum": 0 },
            "t_ns": { "type": "integer" },
            "body": {},
        },
    })
    .to_string()
}

/// The path of split `index` of a recording at `base` (0 is `base`).
pub fn split_path(base: &Path, index: usize) -> PathBuf {
    if index == 0 {
        return base.to_owned();
    }
    let stem = base
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("recording");
    base.with_file_name(format!("{stem}-{index:03}.mcap"))
}

/// Creates `path`, which must not exist yet.
fn create_new(path: &Path) -> Result<File, Error> {
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|source| match source.kind() {
            std::io::ErrorKind::AlreadyExists => Error::Exists {
                path: path.to_owned(),
            },
            _ => Error::Io {
                path: path.to_owned(),
                source,
            },
        })
}

/// Fails with [`Error::Exists`] if a recording at `base` — the file itself
/// or any split beside it — exists already.
pub fn refuse_existing(base: &Path) -> Result<(), Error> {
    if base.exists() {
        return Err(Error::Exists {
            path: base.to_owned(),
        });
    }
    match existing_split(base) {
        Some(path) => Err(Error::Exists { path }),
        None => Ok(()),
    }
}

/// The first split file beside `base` that exists already, if one does.
fn existing_split(base: &Path) -> Option<PathBuf> {
    let dir = base.parent().filter(|d| !d.as_os_str().is_empty())?;
    let stem = base.file_stem()?.to_str()?;
    let prefix = format!("{stem}-");
    std::fs::read_dir(dir).ok()?.flatten().find_map(|entry| {
        let name = entry.file_name().into_string().ok()?;
        let index = name.strip_prefix(&prefix)?.strip_suffix(".mcap")?;
        (index.len() == 3 && index.bytes().all(|b| b.is_ascii_digit())).then(|| entry.path())
    })
}

fn open(path: &Path, options: &SinkOptions) -> Result<(Writer<BufWriter<File>>, File), Error> {
    let file = create_new(path)?;
    let handle = file.try_clone().map_err(Error::io(path))?;
    let compression = match options.compression {
        ChunkCompression::Zstd => Some(Compression::Zstd),
        ChunkCompression::Lz4 => Some(Compression::Lz4),
        ChunkCompression::None => None,
    };
    WriteOptions::new()
        .profile(PROFILE)
        .library(concat!("pwf-recorder ", env!("CARGO_PKG_VERSION")))
        .compression(compression)
        .chunk_size(Some(4 * 1024 * 1024))
        .compression_level(options.compression_level)
        .compression_threads(options.compression_threads)
        .create(BufWriter::with_capacity(1 << 20, file))
        .map(|writer| (writer, handle))
        .map_err(Error::mcap(path))
}

impl McapSink {
    /// Creates the first file at `base` (splits go beside it: `base-001.mcap`, …).
    /// Fails if `base` or any split of it exists already.
    pub fn create(base: &Path, options: SinkOptions) -> Result<Self, Error> {
        if let Some(dir) = base.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(Error::io(dir))?;
        }
        refuse_existing(base)?;
        let (writer, file) = open(base, &options)?;
        Ok(Self {
            base: base.to_owned(),
            options,
            writer,
            file,
            path: base.to_owned(),
            files: vec![base.to_owned()],
            schemas: HashMap::new(),
            channels: HashMap::new(),
            metadata: Vec::new(),
            bytes_in_file: 0,
            file_opened: Instant::now(),
            last_flush: Instant::now(),
            last_sync: Instant::now(),
        })
    }

    /// Writes a metadata record now, and again at the start of later splits.
    pub fn add_metadata(&mut self, name: &str, map: BTreeMap<String, String>) -> Result<(), Error> {
        self.write_metadata(name, &map)?;
        self.metadata.push((name.to_owned(), map));
        Ok(())
    }

    fn write_metadata(&mut self, name: &str, map: &BTreeMap<String, String>) -> Result<(), Error> {
        let record = mcap::records::Metadata {
            name: name.to_owned(),
            metadata: map.clone(),
        };
        self.writer
            .write_metadata(&record)
            .map_err(Error::mcap(&self.path))
    }

    /// The channel of `topic` from `publisher` (`None` for views), added on
    /// first use with the schema `schema` gives (name, encoding, data): it
    /// is asked for only then, not for every sample.
    fn channel<'a>(
        &mut self,
        topic: &str,
        publisher: Option<&str>,
        message_encoding: &str,
        schema: impl FnOnce() -> (&'a str, &'a str, Cow<'a, [u8]>),
    ) -> Result<u16, Error> {
        let publisher_id = publisher.unwrap_or_default();
        if let Some(&id) = self.channels.get(topic).and_then(|p| p.get(publisher_id)) {
            return Ok(id);
        }
        let (schema_name, schema_encoding, schema_data) = schema();
        let schema_key = (schema_name.to_owned(), schema_data.into_owned());
        let schema_id = match self.schemas.get(&schema_key) {
            Some(&id) => id,
            None => {
                let id = self
                    .writer
                    .add_schema(schema_name, schema_encoding, &schema_key.1)
                    .map_err(Error::mcap(&self.path))?;
                self.schemas.insert(schema_key, id);
                id
            }
        };
        let metadata = publisher
            .map(|p| [(PUBLISHER_METADATA.to_owned(), p.to_owned())].into())
            .unwrap_or_default();
        let channel_id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, &metadata)
            .map_err(Error::mcap(&self.path))?;
        self.channels
            .entry(topic.to_owned())
            .or_default()
            .insert(publisher_id.to_owned(), channel_id);
        Ok(channel_id)
    }

    fn write_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        times: (i64, i64),
        data: &[u8],
    ) -> Result<(), Error> {
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: times.0.max(0) as u64,
            publish_time: times.1.max(0) as u64,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(Error::mcap(&self.path))?;
        self.bytes_in_file += data.len() as u64;
        Ok(())
    }

    /// Writes a message of a Foxglove view (see [`crate::foxglove`]),
    /// with the times of the sample it shows.
    pub fn write_view(
        &mut self,
        view: &View,
        log_time_ns: i64,
        publish_time_ns: i64,
    ) -> Result<(), Error> {
        let channel_id = self.channel(&view.topic, None, VIEW_ENCODING, || {
            (
                view.schema_name.as_str(),
                VIEW_ENCODING,
                Cow::Borrowed(&view.schema[..]),
            )
        })?;
        self.write_message(channel_id, 0, (log_time_ns, publish_time_ns), &view.data)
    }

    /// Writes one sample of `publisher` on channel `key`. `log_time_ns` is
    /// the receive time, `publish_time_ns` the capture time from the envelope.
    #[allow(clippy::too_many_arguments)]
    pub fn write(
        &mut self,
        key: &str,
        publisher: &str,
        schema_name: &str,
        schema_json: &str,
        seq: u64,
        log_time_ns: i64,
        publish_time_ns: i64,
        data: &[u8],
    ) -> Result<(), Error> {
        let channel_id = self.channel(key, Some(publisher), MESSAGE_ENCODING, || {
            (
                schema_name,
                pwf_protocol::schema::ENCODING,
                Cow::Borrowed(schema_json.as_bytes()),
            )
        })?;
        // MCAP sequences are 32-bit; the full seq is in the payload.
        self.write_message(channel_id, seq as u32, (log_time_ns, publish_time_ns), data)
    }

    /// Whether the file has a channel for `publisher`'s samples on `key`.
    pub fn has_channel(&self, key: &str, publisher: &str) -> bool {
        self.channels
            .get(key)
            .is_some_and(|p| p.contains_key(publisher))
    }

    /// Writes a prepared pwf sample with its type's JSON Schema, and its
    /// Foxglove views: what becomes of every sample a recording holds. A
    /// type this build does not know takes `manifest_schema`, the JSON
    /// Schema its publisher's manifest gives, or else pwf's envelope.
    pub fn write_prepared(
        &mut self,
        sample: &Prepared,
        manifest_schema: Option<&str>,
    ) -> Result<(), Error> {
        let name = sample.schema_name.as_str();
        let channel_id = self.channel(
            &sample.key,
            Some(&sample.publisher),
            MESSAGE_ENCODING,
            || {
                let json = pwf_protocol::schema::json_schema_by_name(name)
                    .or_else(|| manifest_schema.map(str::to_owned))
                    .unwrap_or_else(|| envelope_schema(name));
                (
                    name,
                    pwf_protocol::schema::ENCODING,
                    Cow::Owned(json.into_bytes()),
                )
            },
        )?;
        // MCAP sequences are 32-bit; the full seq is in the payload.
        let times = (sample.log_time_ns, sample.capture_ns);
        self.write_message(channel_id, sample.seq as u32, times, &sample.payload)?;
        for view in &sample.views {
            self.write_view(view, sample.log_time_ns, sample.capture_ns)?;
        }
        Ok(())
    }

    /// Flushes if the flush interval has passed, and splits if the file is
    /// over its size or duration. Call it after every write and on idle;
    /// `stats` (the counters the closed file keeps) is asked for only when
    /// the file splits.
    pub fn tick(&mut self, stats: impl FnOnce() -> Stats) -> Result<(), Error> {
        let over_size = self
            .options
            .split_bytes
            .is_some_and(|b| self.bytes_in_file >= b);
        let over_time = self
            .options
            .split_duration
            .is_some_and(|d| self.file_opened.elapsed() >= d);
        if (over_size || over_time) && self.bytes_in_file > 0 {
            return self.split(&stats());
        }
        // Flushing every half interval keeps the promise of FLUSH_INTERVAL
        // when the recorder runs late: a sample written just after a flush
        // still reaches the OS within the interval, with half of it to spare
        // for a loaded machine (seen: 143 samples past a full interval).
        if self.last_flush.elapsed() >= FLUSH_INTERVAL / 2 {
            self.writer.flush().map_err(Error::mcap(&self.path))?;
            self.last_flush = Instant::now();
            let sync = match self.options.fsync {
                Fsync::Never => false,
                Fsync::EveryFlush => true,
                Fsync::Every(every) => self.last_sync.elapsed() >= every,
            };
            if sync {
                self.file.sync_data().map_err(Error::io(&self.path))?;
                self.last_sync = Instant::now();
            }
        }
        Ok(())
    }

    fn split(&mut self, stats: &Stats) -> Result<(), Error> {
        let next = split_path(&self.base, self.files.len());
        let (writer, file) = open(&next, &self.options)?;
        let mut old = std::mem::replace(&mut self.writer, writer);
        let old_file = std::mem::replace(&mut self.file, file);
        let old_path = std::mem::replace(&mut self.path, next.clone());
        write_stats(&mut old, stats, &old_path)?;
        old.finish().map_err(Error::mcap(&old_path))?;
        drop(old);
        if self.options.fsync != Fsync::Never {
            old_file.sync_all().map_err(Error::io(&old_path))?;
        }
        self.files.push(next);
        self.schemas.clear();
        self.channels.clear();
        self.bytes_in_file = 0;
        self.file_opened = Instant::now();
        for (name, map) in self.metadata.clone() {
            self.write_metadata(&name, &map)?;
        }
        Ok(())
    }

    /// Writes the final counters and the summary; returns every file written.
    pub fn finish(mut self, stats: &Stats) -> Result<Vec<PathBuf>, Error> {
        write_stats(&mut self.writer, stats, &self.path)?;
        self.writer.finish().map_err(Error::mcap(&self.path))?;
        drop(self.writer);
        if self.options.fsync != Fsync::Never {
            self.file.sync_all().map_err(Error::io(&self.path))?;
        }
        Ok(self.files)
    }
}

fn write_stats(
    writer: &mut Writer<BufWriter<File>>,
    stats: &Stats,
    path: &Path,
) -> Result<(), Error> {
    let metadata = mcap::records::Metadata {
        name: STATS_METADATA.to_owned(),
        metadata: stats
            .iter()
            .map(|(key, s)| {
                (
                    key.clone(),
                    serde_json::to_string(s).expect("stats serialise"),
                )
            })
            .collect(),
    };
    writer.write_metadata(&metadata).map_err(Error::mcap(path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::read;

    fn options(split_bytes: Option<u64>) -> SinkOptions {
        SinkOptions {
            split_bytes,
            ..SinkOptions::new(ChunkCompression::Lz4)
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pwf-sink-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir.join("run.mcap")
    }

    #[test]
    fn splitting_by_size_spreads_messages_over_files_with_metadata_in_each() {
        let base = scratch("split");
        let mut sink = McapSink::create(&base, options(Some(10_000))).unwrap();
        sink.add_metadata("pwf.run", [("rig".to_owned(), "lab1".to_owned())].into())
            .unwrap();
        let stats = Stats::new();
        for seq in 0..100u64 {
            sink.write(
                "pwf/lab1/arm/state",
                "p",
                "pwf.ArmState/1",
                "{}",
                seq,
                seq as i64,
                seq as i64,
                &[7u8; 1000],
            )
            .unwrap();
            sink.tick(|| stats.clone()).unwrap();
        }
        let files = sink.finish(&stats).unwrap();
        assert!(files.len() >= 9, "{} files", files.len());
        assert_eq!(files[1].file_name().unwrap(), "run-001.mcap");
        let mut total = 0;
        for file in &files {
            let recording = read::read(file).unwrap();
            assert_eq!(recording.metadata["pwf.run"]["rig"], "lab1");
            assert!(recording.metadata.contains_key(STATS_METADATA));
            total += recording.messages.len();
        }
        assert_eq!(total, 100, "no message lost across splits");
    }

    #[test]
    fn an_existing_recording_or_split_is_never_overwritten() {
        let base = scratch("exists");
        std::fs::create_dir_all(base.parent().unwrap()).unwrap();
        std::fs::write(&base, b"the first run").unwrap();
        let err = McapSink::create(&base, options(None)).err().unwrap();
        assert!(
            matches!(&err, Error::Exists { path } if *path == base),
            "{err}"
        );
        assert_eq!(std::fs::read(&base).unwrap(), b"the first run");

        std::fs::remove_file(&base).unwrap();
        let split = base.with_file_name("run-002.mcap");
        std::fs::write(&split, b"a split of the first run").unwrap();
        let err = McapSink::create(&base, options(None)).err().unwrap();
        assert!(
            matches!(&err, Error::Exists { path } if *path == split),
            "{err}"
        );
        assert!(!base.exists(), "nothing is created beside an old split");
    }

    #[test]
    fn fsync_policies_parse_from_their_flag() {
        assert_eq!("never".parse(), Ok(Fsync::Never));
        assert_eq!("flush".parse(), Ok(Fsync::EveryFlush));
        assert_eq!("2.5".parse(), Ok(Fsync::Every(Duration::from_millis(2500))));
        assert!("0".parse::<Fsync>().is_err());
        assert!("often".parse::<Fsync>().is_err());
    }

    #[test]
    fn log_time_is_receive_time_and_publish_time_is_capture_time() {
        let base = scratch("times");
        let mut sink = McapSink::create(&base, options(None)).unwrap();
        sink.write(
            "pwf/lab1/events",
            "p",
            "pwf.Event/1",
            "{}",
            0,
            2_000,
            1_000,
            b"x",
        )
        .unwrap();
        sink.finish(&Stats::new()).unwrap();
        let message = &read::read(&base).unwrap().messages[0];
        assert_eq!(
            (message.log_time_ns, message.publish_time_ns),
            (2_000, 1_000)
        );
    }
}
