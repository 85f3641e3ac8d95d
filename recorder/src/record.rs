//! The recorder agent: subscribes to `pwf/<rig>/**` and writes MCAP.
//!
//! Samples arrive through a zenoh-ext advanced subscriber that asks late
//! publishers for their history and recovers missed samples on heartbeats.
//! Its callback puts each one in the [intake](crate::intake), a queue bounded
//! by bytes and by delay that pushes back on lossless publishers when the
//! writer falls behind, and drops (and counts) lossy samples instead. Behind
//! it, the [write path](crate::write_path) decodes each payload on one
//! thread (so malformed ones are counted, logged and kept out of the data
//! channels), accounts for it by publisher and `seq` and builds its views,
//! while another writes it with the receive time as `log_time` and the
//! capture time as `publish_time`; zstd chunks compress on threads of their
//! own. `@cmd` answers `Status` with per-key received counts, which
//! `pwf rig up` uses to know the recording is complete.
//!
//! A write error (a full disk) stops the recording at once and loudly: the
//! writer logs it, `Status` refuses with the cause, the intake closes and
//! the recorder exits non-zero, leaving a file `pwf recover` can read.
//!
//! Meanwhile it measures every agent's clock against its own over `@time`
//! ([`pwf_agent::clock`]) and publishes the offsets on
//! `pwf/<rig>/<recorder>/clock_offsets`, so they are recorded with the data
//! they align.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use pwf_agent::clock;
use pwf_agent::connect::ConnectArgs;
use pwf_agent::serve::query_body;
use pwf_agent::{shutdown_signal, Agent, StreamSpec};
use pwf_protocol::codec;
use pwf_protocol::keys::{ControlKey, RigName};
use pwf_protocol::messages::{AgentInfo, Backlog, ClockOffset, Command, CommandReply};
use pwf_protocol::time;
use zenoh::qos::CongestionControl;
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

use crate::intake::{Intake, IntakeLimits, IntakeReport, Pushed};
use crate::sink::{self, ChunkCompression, Fsync, McapSink, SinkOptions};
use crate::stats::{self, Stats};
use crate::topics::TopicArgs;
use crate::write_path::{self, Received};

/// The recorder's stream of clock offsets: one `pwf.ClockOffset/1` per
/// agent every [`clock::MEASURE_EVERY`], recorded like any other stream.
pub const CLOCK_OFFSETS_STREAM: &str = "clock_offsets";

/// Options of `pwf record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// Output file, which must not exist; splits are written beside it as
    /// `NAME-001.mcap`, …
    #[arg(long, short)]
    pub out: PathBuf,
    /// Chunk compression.
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: ChunkCompression,
    /// Threads compressing zstd chunks beside the writer (0: the writer
    /// compresses itself; default: one per core).
    #[arg(long)]
    pub compression_threads: Option<u32>,
    /// Compression level: zstd 1 (fastest) to 19, or lz4's; 0 is the
    /// library's default (zstd 3), about 1.9× slower here for a file 2.5 %
    /// smaller.
    #[arg(long, default_value_t = sink::DEFAULT_COMPRESSION_LEVEL)]
    pub compression_level: u32,
    /// Start a new file after this many MB of messages.
    #[arg(long)]
    pub split_size_mb: Option<u64>,
    /// Start a new file after this many seconds.
    #[arg(long)]
    pub split_duration_s: Option<u64>,
    /// Most payload held in memory between Zenoh and the disk, MiB (a
    /// quarter of it, at most 8 MiB, between the preparing and the writing
    /// thread). A full queue slows lossless publishers and drops (counting)
    /// lossy samples.
    #[arg(long, default_value_t = 256)]
    pub queue_mb: usize,
    /// Longest the oldest queued sample may wait before the queue takes no
    /// more lossless samples, ms: under load, about what a `kill -9` loses
    /// of them on top of the flush interval.
    #[arg(long, default_value_t = 1000)]
    pub queue_delay_ms: u64,
    /// Largest sample taken, MiB: a larger one is refused and counted as
    /// malformed (a 4K RGB frame is 25 MiB).
    #[arg(long, default_value_t = 64)]
    pub max_sample_mb: usize,
    /// When to force the file to disk: `never` (a killed recorder loses
    /// nothing the OS has; a power cut can lose ~30 s), `flush` (twice a
    /// second), or every N seconds.
    #[arg(long, default_value = "never")]
    pub fsync: Fsync,
    /// Agent name of the recorder.
    #[arg(long, default_value = "recorder")]
    pub name: String,
    /// Leave out the Foxglove views (images, audio, arm and events again
    /// in Foxglove's protobuf schemas, beside the CBOR channels): a
    /// smaller file that Foxglove cannot show.
    #[arg(long)]
    pub no_foxglove: bool,
    /// A fact about the run for the recording's `pwf.run` metadata, as
    /// KEY=VALUE (repeatable): what a reader needs to tell runs apart, such
    /// as the simulated world's seed, which `pwf rig up` adds itself.
    #[arg(long = "run-info", value_name = "KEY=VALUE", value_parser = parse_run_info)]
    pub run_info: Vec<(String, String)>,
    /// What to record of `pwf/<rig>/**` (the globs go into `pwf.run`).
    #[command(flatten)]
    pub topics: TopicArgs,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Keys of `pwf.run` that the recorder writes itself.
const RUN_KEYS: [&str; 8] = [
    "rig",
    "recorder_version",
    "started_ns",
    "subscription",
    "topics",
    "exclude",
    "log_time",
    "publish_time",
];

fn parse_run_info(spec: &str) -> Result<(String, String)> {
    let (key, value) = spec
        .split_once('=')
        .filter(|(key, _)| !key.is_empty())
        .ok_or_else(|| anyhow!("--run-info {spec:?} is not of the form KEY=VALUE"))?;
    if RUN_KEYS.contains(&key) {
        bail!("--run-info {key}: the recorder writes {key} itself");
    }
    Ok((key.to_owned(), value.to_owned()))
}

impl RecordArgs {
    fn sink_options(&self) -> SinkOptions {
        SinkOptions {
            split_bytes: self.split_size_mb.map(|mb| mb * 1_000_000),
            split_duration: self.split_duration_s.map(Duration::from_secs),
            compression_threads: self
                .compression_threads
                .unwrap_or_else(sink::default_compression_threads),
            compression_level: self.compression_level,
            fsync: self.fsync,
            ..SinkOptions::new(self.compression)
        }
    }

    fn intake_limits(&self) -> IntakeLimits {
        IntakeLimits {
            max_bytes: self.queue_mb.saturating_mul(1 << 20),
            max_delay: Duration::from_millis(self.queue_delay_ms),
        }
    }
}

/// A metadata record for the file (the run, an agent's manifest).
type Metadata = (String, BTreeMap<String, String>);

/// What a finished recording wrote.
#[derive(Debug)]
pub struct RecordSummary {
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// Final counters.
    pub stats: Stats,
    /// How the intake between Zenoh and the writer fared.
    pub intake: IntakeReport,
}

/// Name of the metadata record of the intake's limits and report.
pub const INTAKE_METADATA: &str = "pwf.intake";

/// Test hook: the writer sleeps this many µs after each sample, a slow disk
/// for the tests of back-pressure. Unset in any real use.
pub const SLOW_WRITER_ENV: &str = "PWF_TEST_SLOW_WRITER_US";

/// What the writer thread shares with the rest of the recorder.
struct Shared {
    intake: Intake<Received>,
    /// Limits of the queue between the preparing and the writing thread.
    writing_stage: IntakeLimits,
    stats: Mutex<Stats>,
    /// The JSON Schemas the publishers' manifests give.
    schemas: write_path::ManifestSchemas,
    /// Why writing failed, once it has.
    failure: Mutex<Option<String>>,
}

impl Shared {
    fn stats(&self) -> std::sync::MutexGuard<'_, Stats> {
        self.stats.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn failure(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

/// Writes every sample of the intake until it is closed and drained,
/// through the two stages of [`write_path`]; then the metadata still to
/// come and the intake's report.
fn write_everything(
    sink: &mut McapSink,
    shared: &Shared,
    metadata: &mpsc::Receiver<Metadata>,
    foxglove_views: bool,
) -> Result<(), crate::Error> {
    let slow_writer = std::env::var(SLOW_WRITER_ENV)
        .ok()
        .and_then(|us| us.parse().ok())
        .map(Duration::from_micros);
    let between = |sink: &mut McapSink| {
        while let Ok((name, map)) = metadata.try_recv() {
            sink.add_metadata(&name, map)?;
        }
        if let Some(pause) = slow_writer {
            std::thread::sleep(pause);
        }
        sink.tick(|| shared.stats().clone())
    };
    write_path::write_all(
        sink,
        &shared.intake,
        &shared.stats,
        &shared.schemas,
        foxglove_views,
        shared.writing_stage,
        between,
    )?;
    while let Ok((name, map)) = metadata.try_recv() {
        sink.add_metadata(&name, map)?;
    }
    sink.add_metadata(INTAKE_METADATA, intake_metadata(&shared.intake))
}

/// The intake's limits and how it fared, as a metadata record.
fn intake_metadata(intake: &Intake<Received>) -> BTreeMap<String, String> {
    let (limits, report) = (intake.limits(), intake.report());
    [
        ("max_bytes", limits.max_bytes.to_string()),
        ("max_delay_ms", limits.max_delay.as_millis().to_string()),
        ("peak_bytes", report.peak_bytes.to_string()),
        ("waits", report.waits.to_string()),
        ("waited_ms", report.waited_ms.to_string()),
        ("drops", report.drops.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}

/// The writer thread: on a write error it records the cause, closes the
/// intake (releasing callbacks that wait for room) and wakes the recorder.
fn writer_thread(
    mut sink: McapSink,
    shared: Arc<Shared>,
    metadata: mpsc::Receiver<Metadata>,
    foxglove_views: bool,
    failed: Arc<tokio::sync::Notify>,
) -> Result<Vec<PathBuf>> {
    let written = write_everything(&mut sink, &shared, &metadata, foxglove_views).and_then(|()| {
        let stats = shared.stats().clone();
        sink.finish(&stats)
    });
    written.map_err(|e| {
        let cause = format!("{:#}", anyhow::Error::from(e));
        tracing::error!("the recording stopped: {cause}");
        *shared.failure.lock().unwrap_or_else(|e| e.into_inner()) = Some(cause.clone());
        shared.intake.close();
        failed.notify_one();
        anyhow!("writing the recording failed: {cause}")
    })
}

/// Aborts a task when dropped (a dropped `JoinHandle` lets it run on).
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Fetches an agent's manifest.
async fn manifest(session: &zenoh::Session, rig: &RigName, name: &str) -> Option<AgentInfo> {
    let key = format!("pwf/{rig}/{name}/@info");
    let replies = session
        .get(&key)
        .timeout(Duration::from_secs(5))
        .await
        .ok()?;
    let reply = replies.recv_async().await.ok()?;
    let sample = reply.result().ok()?;
    codec::decode::<AgentInfo>(&sample.payload().to_bytes())
        .ok()
        .map(|s| s.body)
}

/// Records until SIGINT/SIGTERM, then finishes the file and returns; fails
/// at once, with the cause, if the file cannot be written.
pub async fn run(args: RecordArgs) -> Result<RecordSummary> {
    let topics = args.topics.filter()?;
    let sink = McapSink::create(&args.out, args.sink_options())?;
    let agent = Agent::start(&args.connect, &args.name, "recorder", "mcap").await?;
    agent.calibrate("out", args.out.display());
    agent.calibrate("recording", "writing");
    let rig = agent.rig().clone();
    let (intake_limits, writing_stage) = write_path::split_limits(args.intake_limits());
    let shared = Arc::new(Shared {
        intake: Intake::new(intake_limits),
        writing_stage,
        stats: Mutex::default(),
        schemas: Default::default(),
        failure: Mutex::default(),
    });
    let (metadata_tx, metadata_rx) = mpsc::channel::<Metadata>();
    let failed = Arc::new(tokio::sync::Notify::new());
    let foxglove_views = !args.no_foxglove;
    let writer = {
        let (shared, failed) = (shared.clone(), failed.clone());
        std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || writer_thread(sink, shared, metadata_rx, foxglove_views, failed))?
    };
    let [chosen_topics, excluded_topics] = args.topics.metadata();
    let built_in = [
        ("rig".to_owned(), rig.to_string()),
        (
            "recorder_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
        ("started_ns".to_owned(), time::now_ns().to_string()),
        ("subscription".to_owned(), rig.all_data()),
        chosen_topics,
        excluded_topics,
        (
            "log_time".to_owned(),
            "receive time on the recorder's clock".to_owned(),
        ),
        (
            "publish_time".to_owned(),
            "capture time t_ns on the agent's clock".to_owned(),
        ),
    ];
    debug_assert!(built_in.iter().map(|(k, _)| k.as_str()).eq(RUN_KEYS));
    let run_metadata: BTreeMap<String, String> =
        built_in.into_iter().chain(args.run_info.clone()).collect();
    metadata_tx.send((sink::RUN_METADATA.into(), run_metadata))?;

    let intake = shared.clone();
    let max_sample = args.max_sample_mb.saturating_mul(1 << 20);
    let subscriber = agent
        .session()
        .declare_subscriber(rig.all_data())
        .history(HistoryConfig::default().detect_late_publishers())
        .recovery(RecoveryConfig::default().heartbeat())
        .subscriber_detection()
        .callback(move |sample| {
            if !topics.takes(sample.key_expr().as_str()) {
                return;
            }
            let publisher = sample
                .source_info()
                .map(|info| info.source_id().zid().to_string())
                .unwrap_or_default();
            let bytes = sample.payload().len();
            if bytes > max_sample {
                // Refused before it is copied: counted, never queued.
                let key = sample.key_expr().as_str();
                let mut stats = intake.stats();
                let entry = stats.entry(key.to_owned()).or_default();
                entry.malformed();
                if entry.malformed <= 10 {
                    tracing::warn!(
                        "refused a sample of {bytes} bytes on {key}: over --max-sample-mb"
                    );
                }
                return;
            }
            let payload = sample.payload().to_bytes().into_owned();
            let received = Received {
                key: sample.key_expr().as_str().to_owned(),
                publisher,
                encoding: sample.encoding().to_string(),
                payload,
                log_time_ns: time::now_ns(),
            };
            // Lossless samples wait for room: that is the back-pressure.
            let lossless = sample.congestion_control() == CongestionControl::Block;
            if let Pushed::Dropped(received) = intake.intake.push(received, bytes, lossless) {
                let seq = codec::peek_seq(&received.payload);
                let mut stats = intake.stats();
                stats
                    .entry(received.key)
                    .or_default()
                    .dropped(&received.publisher, seq);
            }
        })
        .await
        .map_err(|e| anyhow!("subscribing to {}: {e}", rig.all_data()))?;
    let _miss_listener = subscriber
        .sample_miss_listener()
        .callback(|miss| {
            tracing::warn!(
                "zenoh reports {} samples missed from {:?}",
                miss.nb(),
                miss.source()
            )
        })
        .await
        .map_err(|e| anyhow!("declaring miss listener: {e}"))?;
    let liveliness = agent
        .session()
        .liveliness()
        .declare_subscriber(rig.all_liveliness())
        .history(true)
        .await
        .map_err(|e| anyhow!("subscribing to liveliness: {e}"))?;
    let commands = agent.control(ControlKey::Cmd).await?;
    let offsets = agent
        .stream::<ClockOffset>(
            CLOCK_OFFSETS_STREAM,
            StreamSpec {
                rate_hz: 0.0,
                units: "ns, agent clock minus recorder clock",
                lossless: true,
            },
        )
        .await?;
    // Stopped when the recorder stops, however it stops.
    let clock = AbortOnDrop(tokio::spawn(clock::keep_measuring(
        agent.session().clone(),
        rig.clone(),
        agent.name().clone(),
        offsets,
    )));
    agent.announce().await?;

    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let mut manifests = tokio::task::JoinSet::new();
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = failed.notified() => {
                // Its manifest says so too, for whoever asks before it exits.
                agent.calibrate("recording", format!("stopped: {}", shared.failure().unwrap_or_default()));
                break;
            }
            token = liveliness.recv_async() => {
                let Ok(token) = token else { break };
                if token.kind() != zenoh::sample::SampleKind::Put {
                    continue;
                }
                let name = token.key_expr().as_str().rsplit('/').next().unwrap_or_default().to_owned();
                // Fetched aside: an agent slow to answer must not hold up
                // the commands (a `rig up` asking for the counts).
                let (session, rig, tx) = (agent.session().clone(), rig.clone(), metadata_tx.clone());
                let shared = shared.clone();
                manifests.spawn(async move {
                    if let Some(info) = manifest(&session, &rig, &name).await {
                        shared.schemas.learn(&info);
                        let json = serde_json::to_string(&info).expect("a manifest serialises");
                        let manifest = [("manifest".to_owned(), json)].into();
                        // A writer gone has failed, and says so when joined.
                        let _ = tx.send((format!("pwf.agent.{name}"), manifest));
                    }
                });
            }
            query = commands.recv_async() => {
                let query = query.map_err(|e| anyhow!("command queryable closed: {e}"))?;
                let reply = match query_body::<Command>(&query) {
                    Ok(Command::Status) if shared.failure().is_some() => CommandReply::refused(
                        format!("the recording stopped: {}", shared.failure().unwrap_or_default()),
                    ),
                    Ok(Command::Status) => {
                        let stats = shared.stats();
                        CommandReply {
                            ok: true,
                            end_ns: None,
                            counts: stats.iter().map(|(k, s)| (k.clone(), s.received)).collect(),
                            detail: None,
                            instances: stats.iter().map(|(k, s)| (k.clone(), s.by_publisher.clone())).collect(),
                            goal: None,
                            backlog: Some(Backlog {
                                bytes: shared.intake.bytes() as u64,
                                oldest_ms: shared.intake.oldest_wait().as_millis() as u64,
                            }),
                        }
                    }
                    // An emergency stop is answered by every agent: nothing of the recorder's moves.
                    Ok(Command::Stop | Command::Resume) => CommandReply::done(time::now_ns()),
                    Ok(other) => CommandReply::refused(format!("the recorder does not take {other:?}")),
                    Err(e) => CommandReply::refused(format!("{e:#}")),
                };
                agent.reply(&query, ControlKey::Cmd, &reply).await?;
            }
        }
    }
    drop(clock);
    subscriber
        .undeclare()
        .await
        .map_err(|e| anyhow!("undeclaring subscriber: {e}"))?;
    // Every manifest asked for is written (each query times out).
    if shared.failure().is_none() {
        while manifests.join_next().await.is_some() {}
    }
    drop(metadata_tx);
    shared.intake.close();
    let written = writer
        .join()
        .map_err(|_| anyhow!("the MCAP writer thread panicked"))?;
    agent.close().await?;
    let files = written?;
    let stats = shared.stats().clone();
    Ok(RecordSummary {
        files,
        stats,
        intake: shared.intake.report(),
    })
}

/// Prints a finished recording's files and loss table.
pub fn print_summary(summary: &RecordSummary) {
    for file in &summary.files {
        println!("wrote {}", file.display());
    }
    let intake = &summary.intake;
    println!(
        "intake: at most {:.1} MiB queued; {} waits for room ({} ms in all); {} lossy samples dropped",
        intake.peak_bytes as f64 / (1 << 20) as f64,
        intake.waits,
        intake.waited_ms,
        intake.drops
    );
    print!("{}", stats::table(&summary.stats));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_info_takes_key_value_and_refuses_the_recorders_own_keys() {
        assert_eq!(
            parse_run_info("world_seed=3").unwrap(),
            ("world_seed".to_owned(), "3".to_owned())
        );
        // A value may hold '=' itself.
        assert_eq!(parse_run_info("note=a=b").unwrap().1, "a=b");
        for bad in ["world_seed", "=3", "rig=lab2"] {
            let error = parse_run_info(bad).unwrap_err().to_string();
            assert!(error.starts_with("--run-info"), "{bad}: {error}");
        }
    }
}
