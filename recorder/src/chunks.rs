//! Reading a recording on every core: its chunks are read and decompressed
//! in parallel, and what the caller makes of their messages comes back in
//! file order.
//!
//! A recording of gigabytes is nearly all compressed chunks, and a reader
//! that decompresses one chunk at a time and then decodes its messages on
//! the same thread leaves every other core idle. The chunk index in the
//! file's summary says where every chunk lies, so [`map_messages`] reads
//! batches of chunks with positioned reads on rayon's threads, decompresses
//! them, and runs the caller's `map` (decoding a sample, say) on each
//! message right there, borrowing the message from its chunk rather than
//! copying it. The caller's thread meanwhile takes the previous batch's
//! results in file order, so `each` sees exactly what a sequential reader
//! would have given it.
//!
//! A file without a summary (a recording cut short, before `pwf recover`
//! mended it) is read sequentially, with the same results.
//!
//! ```no_run
//! # fn main() -> Result<(), pwf_recorder::Error> {
//! let mut audio_bytes = 0;
//! pwf_recorder::chunks::map_messages(
//!     std::path::Path::new("run.mcap"),
//!     |m| m.channel.topic.ends_with("/audio").then(|| m.data.len()),
//!     |_read| {},
//!     |len| audio_bytes += len,
//! )?;
//! # Ok(()) }
//! ```

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek};
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::{mpsc, Arc};

use mcap::records::{op, ChunkIndex, MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::{SummaryReadEvent, SummaryReader};
use rayon::prelude::*;

use crate::read::Message;
use crate::{sink, Error};

/// Chunks decompressed per batch, per thread: enough to keep every thread
/// busy while the caller works through the last batch, few enough that a
/// batch of 4 MiB chunks stays in tens of megabytes.
const CHUNKS_PER_THREAD: usize = 4;

/// What a message's channel says about it, shared by all its messages.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Channel topic: the pwf key.
    pub topic: String,
    /// Schema name, `pwf.<Type>/<major>`.
    pub schema: String,
    /// The publisher instance (empty for a file that does not say).
    pub publisher: String,
}

/// One pwf message, borrowed from its decompressed chunk.
#[derive(Debug, Clone, Copy)]
pub struct MessageRef<'a> {
    /// Its channel (an `Arc`, so that what `map` makes can keep it cheaply).
    pub channel: &'a Arc<ChannelInfo>,
    /// MCAP sequence (the low 32 bits of `seq`).
    pub sequence: u32,
    /// Receive time, ns.
    pub log_time_ns: u64,
    /// Capture time, ns.
    pub publish_time_ns: u64,
    /// The CBOR payload.
    pub data: &'a [u8],
    /// Whether it is the file's first pwf message (where a split recording
    /// tells whether the file continues the last): the first of its first
    /// chunk, which pwf's recorder never fills with Foxglove views alone
    /// (a view follows the sample it shows).
    pub first_in_file: bool,
}

impl MessageRef<'_> {
    /// The message, owned.
    pub fn to_message(&self) -> Message {
        Message {
            topic: self.channel.topic.clone(),
            schema: self.channel.schema.clone(),
            publisher: self.channel.publisher.clone(),
            sequence: self.sequence,
            log_time_ns: self.log_time_ns,
            publish_time_ns: self.publish_time_ns,
            data: self.data.to_vec(),
        }
    }
}

/// Runs `map` on every pwf message of the file at `path` (the Foxglove
/// views are left out), on every core, and gives `each` what it returned,
/// in file order; `read` is told the bytes of the file each step took,
/// for a progress bar. See the [module docs](self).
pub fn map_messages<T: Send>(
    path: &Path,
    map: impl Fn(MessageRef<'_>) -> Option<T> + Sync,
    mut read: impl FnMut(usize),
    mut each: impl FnMut(T),
) -> Result<(), Error> {
    let mut file = File::open(path).map_err(Error::io(path))?;
    let Some(summary) = summary(&mut file, path)? else {
        return sequential(path, &map, read, each);
    };
    let channels: HashMap<u16, Arc<ChannelInfo>> = summary
        .channels
        .iter()
        .filter(|(_, c)| c.message_encoding == sink::MESSAGE_ENCODING)
        .map(|(&id, c)| {
            let info = ChannelInfo {
                topic: c.topic.clone(),
                schema: c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                publisher: c
                    .metadata
                    .get(sink::PUBLISHER_METADATA)
                    .cloned()
                    .unwrap_or_default(),
            };
            (id, Arc::new(info))
        })
        .collect();
    let mut chunks = summary.chunk_indexes;
    chunks.sort_by_key(|c| c.chunk_start_offset);
    // The producer below is a thread of its own (so that no pool thread
    // waits on the caller), decompressing on a pool as large as the
    // caller's: all cores, or what `RAYON_NUM_THREADS` or an installed
    // pool allow.
    let threads = rayon::current_num_threads();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("pwf-chunks-{i}"))
        .build()
        .map_err(|e| Error::io(path)(std::io::Error::other(e)))?;
    let batch = CHUNKS_PER_THREAD * threads;
    let (file, channels, map, pool) = (&file, &channels, &map, &pool);
    std::thread::scope(|scope| {
        // One batch decompressing while the caller works through the last.
        let (done, batches) = mpsc::sync_channel::<Result<(usize, Vec<T>), Error>>(1);
        scope.spawn(move || {
            for (b, batch) in chunks.chunks(batch).enumerate() {
                let results: Result<Vec<Vec<T>>, Error> = pool.install(|| {
                    batch
                        .par_iter()
                        .enumerate()
                        .map(|(i, chunk)| {
                            let first = b == 0 && i == 0;
                            read_chunk(file, path, chunk, channels, first, map)
                        })
                        .collect()
                });
                let bytes = batch.iter().map(|c| c.chunk_length as usize).sum();
                let sent = results.map(|r| (bytes, r.into_iter().flatten().collect()));
                let failed = sent.is_err();
                if done.send(sent).is_err() || failed {
                    return;
                }
            }
        });
        for batch in batches {
            let (bytes, items) = batch?;
            items.into_iter().for_each(&mut each);
            read(bytes);
        }
        Ok(())
    })
}

/// The file's summary section, or `None` when it has none, or no chunk
/// index to read by, or a footer that does not parse (a file cut short:
/// the sequential reader then says where it ends).
fn summary(file: &mut File, path: &Path) -> Result<Option<mcap::Summary>, Error> {
    let mut reader = SummaryReader::new();
    while let Some(event) = reader.next_event() {
        let Ok(event) = event else {
            return Ok(None);
        };
        match event {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(Error::io(path))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(Error::io(path))?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish().filter(|s| !s.chunk_indexes.is_empty()))
}

/// `map` of every pwf message in one chunk, in the chunk's order.
fn read_chunk<T>(
    file: &File,
    path: &Path,
    chunk: &ChunkIndex,
    channels: &HashMap<u16, Arc<ChannelInfo>>,
    first_chunk: bool,
    map: &(impl Fn(MessageRef<'_>) -> Option<T> + Sync),
) -> Result<Vec<T>, Error> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true),
    );
    // The chunk record is read straight into the reader, as it asks.
    let (mut at, end) = (
        chunk.chunk_start_offset,
        chunk.chunk_start_offset + chunk.chunk_length,
    );
    let mut out = Vec::new();
    let mut first = first_chunk;
    while let Some(event) = reader.next_event() {
        match event.map_err(Error::mcap(path))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min((end - at) as usize);
                file.read_exact_at(reader.insert(n), at)
                    .map_err(Error::io(path))?;
                reader.notify_read(n);
                at += n as u64;
            }
            LinearReadEvent::Record { data, opcode } if opcode == op::MESSAGE => {
                let Record::Message { header, data } =
                    mcap::parse_record(opcode, data).map_err(Error::mcap(path))?
                else {
                    unreachable!("a message opcode parses to a message");
                };
                let MessageHeader {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                } = header;
                let Some(channel) = channels.get(&channel_id) else {
                    continue;
                };
                out.extend(map(MessageRef {
                    channel,
                    sequence,
                    log_time_ns: log_time,
                    publish_time_ns: publish_time,
                    data: &data,
                    first_in_file: std::mem::take(&mut first),
                }));
            }
            LinearReadEvent::Record { .. } => {}
        }
    }
    Ok(out)
}

/// [`map_messages`] on one thread, for a file without a summary.
fn sequential<T>(
    path: &Path,
    map: &impl Fn(MessageRef<'_>) -> Option<T>,
    read: impl FnMut(usize),
    mut each: impl FnMut(T),
) -> Result<(), Error> {
    let mut first = true;
    crate::read::for_each_message_counted(path, read, |m| {
        let channel = Arc::new(ChannelInfo {
            topic: m.topic,
            schema: m.schema,
            publisher: m.publisher,
        });
        let mapped = map(MessageRef {
            channel: &channel,
            sequence: m.sequence,
            log_time_ns: m.log_time_ns,
            publish_time_ns: m.publish_time_ns,
            data: &m.data,
            first_in_file: std::mem::take(&mut first),
        });
        mapped.into_iter().for_each(&mut each);
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::read;
    use crate::sink::{ChunkCompression, McapSink, SinkOptions};
    use crate::stats::Stats;

    /// A recording of several zstd chunks: 3000 messages of 4 KiB on two
    /// channels, one of them with two publishers.
    fn recording(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("pwf-chunks-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("run.mcap");
        let mut sink = McapSink::create(&path, SinkOptions::new(ChunkCompression::Zstd)).unwrap();
        for seq in 0..3000u64 {
            let (key, publisher) = match seq % 3 {
                0 => ("pwf/lab1/mic-board/audio", "a"),
                1 => ("pwf/lab1/arm/state", "b"),
                _ => ("pwf/lab1/arm/state", "c"),
            };
            // Noise, so that zstd keeps it at 4 KiB and the file spans chunks.
            let mut state = seq.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
            let data: Vec<u8> = (0..4096)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    state as u8
                })
                .collect();
            let t = 1_000 + seq as i64;
            sink.write(key, publisher, "pwf.Test/1", "{}", seq, t, t, &data)
                .unwrap();
        }
        sink.finish(&Stats::new()).unwrap();
        path
    }

    fn sequentially(path: &Path) -> Vec<Message> {
        let mut out = Vec::new();
        read::for_each_message(path, |m| out.push(m)).unwrap();
        out
    }

    #[test]
    fn every_message_comes_back_in_file_order_as_the_sequential_reader_gives_it() {
        let path = recording("order");
        let expected = sequentially(&path);
        assert_eq!(expected.len(), 3000);
        let mut read_bytes = 0;
        let mut firsts = Vec::new();
        let mut got = Vec::new();
        // A pool of 3 threads: batches of 12 chunks decompress side by side.
        rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| {
                map_messages(
                    &path,
                    |m| Some((m.to_message(), m.first_in_file)),
                    |n| read_bytes += n,
                    |(m, first)| {
                        firsts.push(first);
                        got.push(m);
                    },
                )
            })
            .unwrap();
        assert_eq!(got, expected);
        assert_eq!(firsts.iter().filter(|&&f| f).count(), 1);
        assert!(firsts[0], "the file's first message is marked");
        let size = std::fs::metadata(&path).unwrap().len();
        assert!(
            size > 8 << 20 && read_bytes as u64 > size * 9 / 10 && read_bytes as u64 <= size,
            "{read_bytes} of {size} bytes counted"
        );
        // What `map` leaves out never reaches `each`.
        let mut audio = 0;
        map_messages(
            &path,
            |m| m.channel.topic.ends_with("/audio").then_some(()),
            |_| {},
            |()| audio += 1,
        )
        .unwrap();
        assert_eq!(audio, 1000);
    }

    #[test]
    fn a_file_cut_short_without_its_summary_is_read_sequentially_all_the_same() {
        let path = recording("cut");
        let whole = sequentially(&path);
        // Cut the file inside its last chunk: the summary and footer are gone.
        let bytes = std::fs::read(&path).unwrap();
        let cut = path.with_file_name("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 9 / 10]).unwrap();
        let mut got = Vec::new();
        let result = map_messages(&cut, |m| Some(m.to_message()), |_| {}, |m| got.push(m));
        assert!(
            result.is_err(),
            "a cut file ends in an error, after what it holds"
        );
        assert!(!got.is_empty() && got.len() < whole.len());
        assert_eq!(got[..], whole[..got.len()]);
    }
}
