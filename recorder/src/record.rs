//! The recorder agent: subscribes to `pwf/<rig>/**` and writes MCAP.
//!
//! Samples arrive through a zenoh-ext advanced subscriber that asks late
//! publishers for their history and recovers missed samples on heartbeats.
//! A dedicated writer thread decodes each payload (so malformed ones are
//! counted, logged and kept out of the data channels), accounts for it by
//! `seq`, and writes it with the receive time as `log_time` and the capture
//! time as `publish_time`. `@cmd` answers `Status` with per-key received
//! counts, which `pwf rig up` uses to know the recording is complete.
//!
//! Meanwhile it measures every agent's clock against its own over `@time`
//! ([`pwf_agents::clock`]) and publishes the offsets on
//! `pwf/<rig>/<recorder>/clock_offsets`, so they are recorded with the data
//! they align.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use pwf_agents::clock;
use pwf_agents::connect::ConnectArgs;
use pwf_agents::runtime::{self, query_body, Agent, StreamSpec};
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::keys::{ControlKey, RigName, StreamKey};
use pwf_protocol::messages::{AgentInfo, ClockOffset, Command, CommandReply};
use pwf_protocol::time;
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

use crate::sink::{ChunkCompression, McapSink, SinkOptions};
use crate::stats::{self, Stats, Verdict};

/// The recorder's stream of clock offsets: one `pwf.ClockOffset/1` per
/// agent every [`clock::MEASURE_EVERY`], recorded like any other stream.
pub const CLOCK_OFFSETS_STREAM: &str = "clock_offsets";

/// Options of `pwf record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// Output file; splits are written beside it as `NAME-001.mcap`, …
    #[arg(long, short)]
    pub out: PathBuf,
    /// Chunk compression.
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: ChunkCompression,
    /// Start a new file after this many MB of messages.
    #[arg(long)]
    pub split_size_mb: Option<u64>,
    /// Start a new file after this many seconds.
    #[arg(long)]
    pub split_duration_s: Option<u64>,
    /// Agent name of the recorder.
    #[arg(long, default_value = "recorder")]
    pub name: String,
    /// Leave out the Foxglove views (images, audio, arm and events again
    /// in Foxglove's protobuf schemas, beside the CBOR channels): a
    /// smaller file that Foxglove cannot show.
    #[arg(long)]
    pub no_foxglove: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

enum Incoming {
    Sample {
        key: String,
        encoding: String,
        payload: Vec<u8>,
        log_time_ns: i64,
    },
    Metadata(String, BTreeMap<String, String>),
}

/// What a finished recording wrote.
#[derive(Debug)]
pub struct RecordSummary {
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// Final counters.
    pub stats: Stats,
}

/// Decodes and accounts for one payload; returns what to write, or why not.
fn admit(
    stats: &mut Stats,
    key: &str,
    encoding: &str,
    payload: &[u8],
) -> Result<Option<(String, AnySample)>, String> {
    let entry = stats.entry(key.to_owned()).or_default();
    let verdict = (|| {
        StreamKey::parse(key).map_err(|e| e.to_string())?;
        let schema = codec::schema_of_encoding(encoding).map_err(|e| e.to_string())?;
        let sample = AnySample::decode(schema, payload).map_err(|e| e.to_string())?;
        Ok((schema.to_owned(), sample))
    })();
    match verdict {
        Ok((schema, sample)) => match entry.observe(sample.seq()) {
            Verdict::Duplicate => Ok(None),
            Verdict::Fresh | Verdict::Recovered => Ok(Some((schema, sample))),
        },
        Err(reason) => {
            entry.malformed();
            Err(reason)
        }
    }
}

fn writer_thread(
    mut sink: McapSink,
    rx: mpsc::Receiver<Incoming>,
    stats: Arc<Mutex<Stats>>,
    foxglove_views: bool,
) -> Result<Vec<PathBuf>> {
    loop {
        let incoming = match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(incoming) => Some(incoming),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let mut stats = stats.lock().expect("stats lock");
        match incoming {
            Some(Incoming::Sample {
                key,
                encoding,
                payload,
                log_time_ns,
            }) => match admit(&mut stats, &key, &encoding, &payload) {
                Ok(Some((schema_name, sample))) => sink.write_sample(
                    &key,
                    &schema_name,
                    &sample,
                    &payload,
                    log_time_ns,
                    foxglove_views,
                )?,
                Ok(None) => {}
                Err(reason) => {
                    let count = stats[&key].malformed;
                    if count <= 10 || count % 1000 == 0 {
                        tracing::warn!("malformed payload #{count} on {key}: {reason}");
                    }
                }
            },
            Some(Incoming::Metadata(name, map)) => sink.add_metadata(&name, map)?,
            None => {}
        }
        sink.tick(&stats)?;
    }
    let stats = stats.lock().expect("stats lock").clone();
    Ok(sink.finish(&stats)?)
}

/// Aborts a task when dropped (a dropped `JoinHandle` lets it run on).
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Fetches an agent's manifest as JSON for the rig metadata.
async fn manifest(session: &zenoh::Session, rig: &RigName, name: &str) -> Option<String> {
    let key = format!("pwf/{rig}/{name}/@info");
    let replies = session
        .get(&key)
        .timeout(Duration::from_secs(5))
        .await
        .ok()?;
    let reply = replies.recv_async().await.ok()?;
    let sample = reply.result().ok()?;
    let info = codec::decode::<AgentInfo>(&sample.payload().to_bytes()).ok()?;
    serde_json::to_string(&info.body).ok()
}

/// Records until SIGINT/SIGTERM, then finishes the file and returns.
pub async fn run(args: RecordArgs) -> Result<RecordSummary> {
    let sink = McapSink::create(
        &args.out,
        SinkOptions {
            compression: args.compression,
            split_bytes: args.split_size_mb.map(|mb| mb * 1_000_000),
            split_duration: args.split_duration_s.map(Duration::from_secs),
        },
    )?;
    let agent = Agent::start(&args.connect, &args.name, "recorder", "mcap").await?;
    let rig = agent.rig().clone();
    let stats: Arc<Mutex<Stats>> = Arc::default();
    let (tx, rx) = mpsc::channel::<Incoming>();
    let foxglove_views = !args.no_foxglove;
    let writer = {
        let stats = stats.clone();
        std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || writer_thread(sink, rx, stats, foxglove_views))?
    };
    let run_metadata: BTreeMap<String, String> = [
        ("rig".to_owned(), rig.to_string()),
        (
            "recorder_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
        ("started_ns".to_owned(), time::now_ns().to_string()),
        ("subscription".to_owned(), rig.all_data()),
        (
            "log_time".to_owned(),
            "receive time on the recorder's clock".to_owned(),
        ),
        (
            "publish_time".to_owned(),
            "capture time t_ns on the agent's clock".to_owned(),
        ),
    ]
    .into();
    tx.send(Incoming::Metadata("pwf.run".into(), run_metadata))?;

    let sample_tx = Mutex::new(tx.clone());
    let subscriber = agent
        .session()
        .declare_subscriber(rig.all_data())
        .history(HistoryConfig::default().detect_late_publishers())
        .recovery(RecoveryConfig::default().heartbeat())
        .subscriber_detection()
        .callback(move |sample| {
            let incoming = Incoming::Sample {
                key: sample.key_expr().as_str().to_owned(),
                encoding: sample.encoding().to_string(),
                payload: sample.payload().to_bytes().into_owned(),
                log_time_ns: time::now_ns(),
            };
            let _ = sample_tx.lock().expect("sender lock").send(incoming);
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

    let shutdown = runtime::shutdown_signal();
    tokio::pin!(shutdown);
    let mut manifests = tokio::task::JoinSet::new();
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            token = liveliness.recv_async() => {
                let Ok(token) = token else { break };
                if token.kind() != zenoh::sample::SampleKind::Put {
                    continue;
                }
                let name = token.key_expr().as_str().rsplit('/').next().unwrap_or_default().to_owned();
                // Fetched aside: an agent slow to answer must not hold up
                // the commands (a `rig up` asking for the counts).
                let (session, rig, tx) = (agent.session().clone(), rig.clone(), tx.clone());
                manifests.spawn(async move {
                    if let Some(json) = manifest(&session, &rig, &name).await {
                        let manifest = [("manifest".to_owned(), json)].into();
                        // A writer gone has failed, and says so when joined.
                        let _ = tx.send(Incoming::Metadata(format!("pwf.agent.{name}"), manifest));
                    }
                });
            }
            query = commands.recv_async() => {
                let query = query.map_err(|e| anyhow!("command queryable closed: {e}"))?;
                let reply = match query_body::<Command>(&query) {
                    Ok(Command::Status) => {
                        let stats = stats.lock().expect("stats lock");
                        CommandReply {
                            ok: true,
                            end_ns: None,
                            counts: stats.iter().map(|(k, s)| (k.clone(), s.received)).collect(),
                            detail: None,
                        }
                    }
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
    while manifests.join_next().await.is_some() {}
    drop(tx);
    let files = writer
        .join()
        .map_err(|_| anyhow!("the MCAP writer thread panicked"))?
        .context("writing the recording")?;
    agent.close().await?;
    let stats = stats.lock().expect("stats lock").clone();
    Ok(RecordSummary { files, stats })
}

/// Prints a finished recording's files and loss table.
pub fn print_summary(summary: &RecordSummary) {
    for file in &summary.files {
        println!("wrote {}", file.display());
    }
    print!("{}", stats::table(&summary.stats));
}
