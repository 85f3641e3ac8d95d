//! What becomes of a received sample, in two stages on two threads.
//!
//! - **Preparing**: decode the CBOR (a malformed payload is counted and
//!   logged, never written to a data channel), account for it by publisher
//!   and `seq` (a duplicate goes no further), and build its Foxglove views
//!   (a depth PNG is decoded into a raw image, arm state becomes joint
//!   transforms).
//! - **Writing**: the MCAP records, the zstd chunks (compressed on threads
//!   of the mcap crate's own), the flushes and the splits.
//!
//! The two run side by side, joined by a small [`Intake`] that waits when
//! full, so a core prepares the next samples while another writes. The
//! recorder ([`crate::record`]) and `pwf bench recorder` both go through
//! [`write_all`], so the benchmark measures what the recorder does.
//!
//! A type this build does not know (a third party's) is written with the
//! JSON Schema its publisher's manifest gives ([`ManifestSchemas`]). The
//! manifest is fetched when the publisher's liveliness token appears, which
//! may be after its first samples: those wait, in order, until it comes
//! (at most [`SCHEMA_WAIT`], then pwf's envelope schema stands in).
//!
//! The counters are updated when a sample is prepared, a little ahead of
//! the writing: a split's counters can include the few samples (at most
//! [`WRITING_STAGE_MAX_BYTES`]) that land in the next file. The counters
//! of the last file, which `pwf info` and `rig up` judge by, are written
//! once everything is.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use pwf_protocol::codec::{self, Decoded};
use pwf_protocol::keys::StreamKey;
use pwf_protocol::messages::AgentInfo;

use crate::intake::{Intake, IntakeLimits, Pushed};
use crate::sink::{McapSink, Prepared};
use crate::stats::{Stats, Verdict};
use crate::Error;

/// A sample as Zenoh delivered it, waiting for the writer.
#[derive(Debug, Clone)]
pub struct Received {
    /// Its key.
    pub key: String,
    /// The publisher instance: its Zenoh session id, if the sample says.
    pub publisher: String,
    /// Its Zenoh encoding, `application/cbor;pwf.<Type>/<major>`.
    pub encoding: String,
    /// The CBOR payload.
    pub payload: Vec<u8>,
    /// When the recorder received it, ns on its clock.
    pub log_time_ns: i64,
}

/// Most payload (views included) prepared and waiting to be written. Small:
/// it only has to keep the writing thread busy while the next samples are
/// prepared; the recorder's memory bound is the intake's.
pub const WRITING_STAGE_MAX_BYTES: usize = 8 << 20;

/// How long a stage waits for work before it looks around (for a flush, a
/// closed intake).
const IDLE_POLL: Duration = Duration::from_millis(200);

/// Longest wait for the manifest of a stream of a type this build does not
/// know, before its samples are written with pwf's envelope schema: the
/// recorder's manifest query times out by then.
pub const SCHEMA_WAIT: Duration = Duration::from_secs(6);

/// Most bytes of samples waiting for their manifest: past it they are
/// written at once, so that waiting never costs the recorder's memory bound.
pub const SCHEMA_WAIT_MAX_BYTES: usize = 8 << 20;

/// What the publishers' manifests say of their streams: per key, the JSON
/// Schema of its samples, if the manifest gives one. Filled as manifests
/// arrive, read by the writing stage.
#[derive(Debug, Default)]
pub struct ManifestSchemas(Mutex<HashMap<String, Option<String>>>);

impl ManifestSchemas {
    /// Learns the streams of `info`; a key's first manifest wins.
    pub fn learn(&self, info: &AgentInfo) {
        let mut known = self.0.lock().unwrap_or_else(|e| e.into_inner());
        for stream in &info.streams {
            known
                .entry(stream.key.clone())
                .or_insert_with(|| stream.json_schema.clone());
        }
    }

    /// `None` while no manifest has listed `key`; then its JSON Schema, if
    /// the manifest gave one.
    fn of(&self, key: &str) -> Option<Option<String>> {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(key)
            .cloned()
    }
}

/// Samples of types this build does not know whose manifest has not come
/// yet, per key, in the order they came.
#[derive(Default)]
struct AwaitingSchema {
    keys: HashMap<String, (Instant, Vec<Prepared>)>,
    bytes: usize,
}

impl AwaitingSchema {
    /// Writes `sample`, or holds it until its key's manifest comes.
    fn write(
        &mut self,
        sink: &mut McapSink,
        schemas: &ManifestSchemas,
        sample: Prepared,
    ) -> Result<(), Error> {
        if !sample.is_opaque() {
            return sink.write_prepared(&sample, None);
        }
        if let Some((_, held)) = self.keys.get_mut(sample.key()) {
            self.bytes += sample.bytes();
            held.push(sample);
            return Ok(());
        }
        // Per sample: once the file has the channel, its schema is written.
        if sink.has_channel(sample.key(), sample.publisher()) {
            return sink.write_prepared(&sample, None);
        }
        match schemas.of(sample.key()) {
            Some(json) => sink.write_prepared(&sample, json.as_deref()),
            None => {
                self.bytes += sample.bytes();
                let key = sample.key().to_owned();
                self.keys.insert(key, (Instant::now(), vec![sample]));
                Ok(())
            }
        }
    }

    /// Writes what waited, for the keys whose manifest came, that waited
    /// [`SCHEMA_WAIT`], or all of them when `everything` (the end) or when
    /// over [`SCHEMA_WAIT_MAX_BYTES`].
    fn release(
        &mut self,
        sink: &mut McapSink,
        schemas: &ManifestSchemas,
        everything: bool,
    ) -> Result<(), Error> {
        if self.keys.is_empty() {
            return Ok(());
        }
        let everything = everything || self.bytes > SCHEMA_WAIT_MAX_BYTES;
        let due: Vec<(String, Option<String>)> = self
            .keys
            .iter()
            .filter_map(|(key, (since, _))| match schemas.of(key) {
                Some(json) => Some((key.clone(), json)),
                None if everything || since.elapsed() >= SCHEMA_WAIT => {
                    tracing::warn!(
                        "no manifest gave the schema of {key} within {SCHEMA_WAIT:?}: \
                         it is recorded with pwf's envelope schema"
                    );
                    Some((key.clone(), None))
                }
                None => None,
            })
            .collect();
        for (key, json) in due {
            let (_, held) = self.keys.remove(&key).expect("a key just seen");
            for sample in held {
                self.bytes -= sample.bytes();
                sink.write_prepared(&sample, json.as_deref())?;
            }
        }
        Ok(())
    }
}

/// Decodes and accounts for one payload; returns what to write, or why not.
/// A type this build does not know is recorded by its envelope; a sample
/// of another type than its key's first is malformed.
fn admit(stats: &mut Stats, received: &Received) -> Result<Option<(String, Decoded)>, String> {
    // The key is copied once per stream, not once per sample.
    if !stats.contains_key(&received.key) {
        stats.insert(received.key.clone(), Default::default());
    }
    let entry = stats.get_mut(&received.key).expect("just inserted");
    let verdict = (|| {
        StreamKey::parse(&received.key).map_err(|e| e.to_string())?;
        let schema = codec::schema_of_encoding(&received.encoding).map_err(|e| e.to_string())?;
        let sample = codec::decode_any(schema, &received.payload).map_err(|e| e.to_string())?;
        match &entry.schema {
            Some(first) if first != schema => {
                Err(format!("a {schema} sample on a stream of {first}"))
            }
            Some(_) => Ok((schema.to_owned(), sample)),
            None => {
                entry.schema = Some(schema.to_owned());
                Ok((schema.to_owned(), sample))
            }
        }
    })();
    match verdict {
        Ok((schema, sample)) => match entry.observe(&received.publisher, sample.seq()) {
            Verdict::Duplicate => Ok(None),
            Verdict::Fresh | Verdict::Recovered => Ok(Some((schema, sample))),
        },
        Err(reason) => {
            entry.malformed();
            Err(reason)
        }
    }
}

/// The preparing stage's work on one sample: `None` for a duplicate or a
/// malformed payload, which are counted in `stats` (and the latter logged).
pub fn prepare(stats: &Mutex<Stats>, received: Received, views: bool) -> Option<Prepared> {
    let admitted = admit(
        &mut stats.lock().unwrap_or_else(|e| e.into_inner()),
        &received,
    );
    match admitted {
        Ok(Some((schema_name, Decoded::Known(sample)))) => Some(Prepared::new(
            received.key,
            received.publisher,
            schema_name,
            &sample,
            received.payload,
            received.log_time_ns,
            views,
        )),
        Ok(Some((schema_name, Decoded::Opaque(header)))) => Some(Prepared::opaque(
            received.key,
            received.publisher,
            schema_name,
            header,
            received.payload,
            received.log_time_ns,
        )),
        Ok(None) => None,
        Err(reason) => {
            let count = stats.lock().unwrap_or_else(|e| e.into_inner())[&received.key].malformed;
            if count <= 10 || count.is_multiple_of(1000) {
                tracing::warn!("malformed payload #{count} on {}: {reason}", received.key);
            }
            None
        }
    }
}

/// The limits of the queue into the writer, and of the writing stage
/// behind it, for a recorder allowed `total` bytes between Zenoh and the
/// disk: the writing stage takes a quarter, at most
/// [`WRITING_STAGE_MAX_BYTES`], and the intake the rest.
pub fn split_limits(total: IntakeLimits) -> (IntakeLimits, IntakeLimits) {
    let writing = (total.max_bytes / 4).min(WRITING_STAGE_MAX_BYTES);
    let intake = IntakeLimits {
        max_bytes: total.max_bytes - writing,
        ..total
    };
    let writing = IntakeLimits {
        max_bytes: writing,
        // Bounded by bytes alone: the intake bounds the delay.
        max_delay: Duration::MAX,
    };
    (intake, writing)
}

/// Writes every sample of `intake` to `sink`, until the intake is closed
/// and drained: this thread writes while another prepares, the two joined
/// by a queue of `writing_stage` limits. Types this build does not know
/// take their JSON Schema from `schemas`. `between` runs on this thread
/// after each sample and when idle (metadata, the sink's flushes and
/// splits).
///
/// On a write error both queues are closed, releasing whoever waits to
/// push, and the error is returned.
pub fn write_all(
    sink: &mut McapSink,
    intake: &Intake<Received>,
    stats: &Mutex<Stats>,
    schemas: &ManifestSchemas,
    views: bool,
    writing_stage: IntakeLimits,
    mut between: impl FnMut(&mut McapSink) -> Result<(), Error>,
) -> Result<(), Error> {
    let prepared: Intake<Prepared> = Intake::new(writing_stage);
    std::thread::scope(|scope| {
        std::thread::Builder::new()
            .name("mcap-prepare".into())
            .spawn_scoped(scope, || prepare_all(intake, &prepared, stats, views))
            .map_err(|source| Error::Io {
                path: "(the preparing thread)".into(),
                source,
            })?;
        let mut awaiting = AwaitingSchema::default();
        let written = (|| loop {
            if let Some(sample) = prepared.pop(IDLE_POLL) {
                awaiting.write(sink, schemas, sample)?;
            } else if prepared.is_drained() {
                return awaiting.release(sink, schemas, true);
            }
            awaiting.release(sink, schemas, false)?;
            between(sink)?;
        })();
        if written.is_err() {
            intake.close();
            prepared.close();
        }
        written
    })
}

/// The preparing stage: every sample of `intake` into `prepared`, which is
/// closed once the intake is drained.
fn prepare_all(
    intake: &Intake<Received>,
    prepared: &Intake<Prepared>,
    stats: &Mutex<Stats>,
    views: bool,
) {
    loop {
        if let Some(received) = intake.pop(IDLE_POLL) {
            if let Some(sample) = prepare(stats, received, views) {
                let bytes = sample.bytes();
                if let Pushed::Closed = prepared.push(sample, bytes, true) {
                    return;
                }
            }
        } else if intake.is_drained() {
            prepared.close();
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sink::{ChunkCompression, SinkOptions};
    use pwf_protocol::messages::{Event, EventKind, Message};
    use pwf_protocol::Sample;

    fn event(seq: u64) -> Received {
        let body = Event {
            kind: EventKind::TrialStart,
            trial: None,
            action: None,
            detail: None,
        };
        Received {
            key: "pwf/lab1/conductor/events".into(),
            publisher: "p".into(),
            encoding: format!("{};{}", codec::ENCODING, Event::wire_schema()),
            payload: codec::encode(&Sample {
                seq,
                t_ns: seq as i64,
                body,
            }),
            log_time_ns: seq as i64,
        }
    }

    #[test]
    fn a_type_pwf_does_not_know_takes_the_schema_its_manifest_gives() {
        let path =
            std::env::temp_dir().join(format!("pwf-manifest-schema-{}.mcap", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let wrench = |key: &str, seq: u64| Received {
            key: key.into(),
            publisher: "ft".into(),
            encoding: format!("{};pwf.Wrench/1", codec::ENCODING),
            payload: codec::encode(&Sample {
                seq,
                t_ns: seq as i64,
                body: [1.0, 2.0, 3.0],
            }),
            log_time_ns: seq as i64,
        };
        let (described, unlisted) = ("pwf/lab1/ft/wrench", "pwf/lab1/other/wrench");
        let (intake_limits, writing_stage) = split_limits(IntakeLimits {
            max_bytes: 1 << 20,
            max_delay: Duration::from_secs(1),
        });
        let intake = Intake::new(intake_limits);
        let (stats, schemas) = (Mutex::default(), ManifestSchemas::default());
        let mut sink = McapSink::create(&path, SinkOptions::new(ChunkCompression::Lz4)).unwrap();
        std::thread::scope(|scope| {
            scope.spawn(|| {
                for seq in 0..10 {
                    for key in [described, unlisted] {
                        intake.push(wrench(key, seq), 64, true);
                    }
                }
                // The manifest comes after the samples, as it may.
                std::thread::sleep(Duration::from_millis(300));
                schemas.learn(&AgentInfo {
                    name: "ft".into(),
                    kind: "force-torque".into(),
                    backend: "test".into(),
                    version: "0".into(),
                    host: "h".into(),
                    pid: 1,
                    session: "ft".into(),
                    streams: vec![pwf_protocol::messages::StreamInfo {
                        key: described.into(),
                        schema: "pwf.Wrench/1".into(),
                        rate_hz: 500.0,
                        units: "N".into(),
                        lossless: true,
                        published: 10,
                        json_schema: Some("{\"title\": \"Wrench\"}".into()),
                    }],
                    inputs: Vec::new(),
                    calibration: Default::default(),
                });
                std::thread::sleep(Duration::from_millis(500));
                intake.close();
            });
            write_all(
                &mut sink,
                &intake,
                &stats,
                &schemas,
                true,
                writing_stage,
                |_| Ok(()),
            )
            .unwrap();
        });
        sink.finish(&stats.into_inner().unwrap()).unwrap();
        let recording = crate::read::read(&path).unwrap();
        for key in [described, unlisted] {
            let seqs: Vec<u32> = recording
                .messages
                .iter()
                .filter(|m| m.topic == key)
                .map(|m| m.sequence)
                .collect();
            assert_eq!(seqs, (0..10).collect::<Vec<_>>(), "{key}: all, in order");
        }
        let bytes = std::fs::read(&path).unwrap();
        let schema_of = |key: &str| -> String {
            let message = mcap::MessageStream::new(&bytes)
                .unwrap()
                .map(Result::unwrap)
                .find(|m| m.channel.topic == key)
                .unwrap();
            let schema = message.channel.schema.as_ref().unwrap();
            String::from_utf8(schema.data.to_vec()).unwrap()
        };
        assert_eq!(schema_of(described), "{\"title\": \"Wrench\"}");
        assert!(schema_of(unlisted).contains("its envelope"));
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn every_queued_sample_is_written_once_through_both_stages() {
        let path = std::env::temp_dir().join(format!("pwf-write-path-{}.mcap", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let (intake_limits, writing_stage) = split_limits(IntakeLimits {
            max_bytes: 4096,
            max_delay: Duration::from_secs(1),
        });
        assert_eq!(
            (intake_limits.max_bytes, writing_stage.max_bytes),
            (3072, 1024)
        );
        let intake = Intake::new(intake_limits);
        let stats = Mutex::default();
        let mut sink = McapSink::create(&path, SinkOptions::new(ChunkCompression::Lz4)).unwrap();
        std::thread::scope(|scope| {
            // Far more than both queues hold: the pusher waits for the stages.
            scope.spawn(|| {
                for seq in (0..500).chain([7]) {
                    let sample = event(seq);
                    let bytes = sample.payload.len();
                    assert!(matches!(intake.push(sample, bytes, true), Pushed::Queued));
                }
                let mut garbage = event(500);
                garbage.payload = b"not cbor".to_vec();
                intake.push(garbage, 8, true);
                intake.close();
            });
            let schemas = ManifestSchemas::default();
            write_all(
                &mut sink,
                &intake,
                &stats,
                &schemas,
                true,
                writing_stage,
                |_| Ok(()),
            )
            .unwrap();
        });
        let stats = stats.into_inner().unwrap();
        sink.finish(&stats).unwrap();
        let s = &stats["pwf/lab1/conductor/events"];
        assert_eq!((s.received, s.duplicates, s.malformed), (500, 1, 1));
        let recording = crate::read::read(&path).unwrap();
        let mut seqs: Vec<u32> = recording
            .messages
            .iter()
            .filter(|m| m.topic == "pwf/lab1/conductor/events")
            .map(|m| m.sequence)
            .collect();
        seqs.sort_unstable();
        assert_eq!(seqs, (0..500).collect::<Vec<_>>());
        std::fs::remove_file(&path).unwrap();
    }
}
