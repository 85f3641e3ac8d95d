//! Replay: a recording published back on its original keys (or on another
//! rig), so that anything downstream treats it exactly like a live rig.
//!
//! Payloads are republished byte for byte — same `seq`, same capture time —
//! paced by the recorded receive times (`log_time`), scaled by `--rate` or
//! as fast as possible with `--max`.
//!
//! The file is streamed, never loaded: a first pass learns its topics (each
//! gets its publisher before the first put), then a reader thread feeds the
//! messages through a short queue to the publishing loop, so memory stays
//! bounded by that queue however large the recording. Every file of a split
//! recording is played, in order.
//!
//! The recorder's clock offsets are not replayed: they describe the
//! original machines' clocks, stay in the file for analysis, and would
//! collide with the offsets the recorder of the replay publishes itself.

use std::collections::BTreeMap;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use pwf_agent::connect::ConnectArgs;
use pwf_agent::{shutdown_signal, Agent, RawStream, StreamSpec};
use pwf_protocol::keys::{RigName, StreamKey};

use crate::offsets::is_clock_offset;
use crate::read;
use crate::topics::{TopicArgs, TopicFilter};

/// Options of `pwf play`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlayArgs {
    /// The recording to play.
    pub file: PathBuf,
    /// Pace: this many times the recorded speed.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// As fast as possible, ignoring the recorded pace.
    #[arg(long)]
    pub max: bool,
    /// Start again from the beginning at the end, until interrupted.
    #[arg(long = "loop")]
    pub repeat: bool,
    #[command(flatten)]
    pub topics: TopicArgs,
    /// Publish rig A's keys under rig B: `A=B`.
    #[arg(long, value_name = "A=B")]
    pub remap_rig: Option<String>,
    /// Agent name of the player.
    #[arg(long, default_value = "player")]
    pub name: String,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// What a replay published.
#[derive(Debug, Clone, Default)]
pub struct PlaySummary {
    /// Messages published, over all loops.
    pub messages: u64,
    /// Topics published on.
    pub topics: usize,
}

fn parse_remap(spec: &str) -> Result<(RigName, RigName)> {
    let (from, to) = spec
        .split_once('=')
        .ok_or_else(|| anyhow!("--remap-rig {spec:?} is not of the form A=B"))?;
    Ok((RigName::new(from)?, RigName::new(to)?))
}

fn target_key(topic: &str, remap: Option<&(RigName, RigName)>) -> Result<String> {
    let Some((from, to)) = remap else {
        return Ok(topic.to_owned());
    };
    let key = StreamKey::parse(topic)?;
    Ok(if &key.rig == from {
        key.with_rig(to.clone()).to_string()
    } else {
        topic.to_owned()
    })
}

/// Messages read ahead of the publishing loop, at most.
const READ_AHEAD: usize = 64;

/// Whether a message is played: on a chosen topic, and not a clock offset.
fn chosen(filter: &TopicFilter, m: &read::Message) -> bool {
    filter.takes(&m.topic) && !is_clock_offset(&m.schema)
}

/// The played topics with their schemas, and how many messages they hold.
fn topics(file: &Path, filter: &TopicFilter) -> Result<(BTreeMap<String, Topic>, u64)> {
    let mut topics = BTreeMap::new();
    let mut count = 0;
    for file in read::with_splits(&[file.to_owned()]) {
        read::for_each_message_with_schema(&file, |m, json| {
            if chosen(filter, &m) {
                count += 1;
                topics.entry(m.topic).or_insert_with(|| Topic {
                    schema: m.schema,
                    json_schema: json.map(|j| String::from_utf8_lossy(j).into_owned()),
                });
            }
        })?;
    }
    Ok((topics, count))
}

/// What a replayed stream is declared with: its schema name and, from the
/// file, its JSON Schema.
struct Topic {
    schema: String,
    json_schema: Option<String>,
}

/// Streams the chosen messages of `file` into a short queue, from a thread
/// of its own; the queue closes at the end (or on a read error, sent last).
fn read_ahead(
    file: PathBuf,
    filter: TopicFilter,
) -> tokio::sync::mpsc::Receiver<Result<read::Message>> {
    let (tx, rx) = tokio::sync::mpsc::channel(READ_AHEAD);
    std::thread::spawn(move || {
        for file in read::with_splits(&[file]) {
            let read = read::for_each_message(&file, |m| {
                if chosen(&filter, &m) {
                    // A closed queue means the player stopped: the rest is unread.
                    let _ = tx.blocking_send(Ok(m));
                }
            });
            if let Err(e) = read {
                let _ = tx.blocking_send(Err(e.into()));
                return;
            }
        }
    });
    rx
}

/// Plays the file; returns when it is done (or interrupted while looping).
pub async fn run(args: PlayArgs) -> Result<PlaySummary> {
    if !(args.rate > 0.0 && args.rate.is_finite()) {
        bail!("--rate {} must be a positive number", args.rate);
    }
    let filter = args.topics.filter()?;
    let remap = args.remap_rig.as_deref().map(parse_remap).transpose()?;
    let (topics, count) = {
        let (file, filter) = (args.file.clone(), filter.clone());
        tokio::task::spawn_blocking(move || topics(&file, &filter)).await??
    };
    if count == 0 {
        bail!(
            "{}: no messages to play{}",
            args.file.display(),
            if !filter.takes_all() {
                " on the chosen topics"
            } else {
                ""
            }
        );
    }

    let agent = Agent::start(&args.connect, &args.name, "player", "mcap").await?;
    let mut streams: HashMap<String, RawStream> = HashMap::new();
    for (
        topic,
        Topic {
            schema,
            json_schema,
        },
    ) in &topics
    {
        let key = target_key(topic, remap.as_ref())?;
        let spec = StreamSpec {
            rate_hz: 0.0,
            units: "replayed",
            lossless: true,
        };
        streams.insert(
            topic.clone(),
            agent
                .raw_stream(key, schema, json_schema.clone(), spec)
                .await?,
        );
    }
    // Nothing a player sends moves: an emergency stop is answered, and it plays on.
    pwf_agent::serve::serve_stop_only(&agent, || {}).await?;
    agent.announce().await?;
    // Let subscribers discover the new publishers before the first put.
    tokio::time::sleep(Duration::from_millis(500)).await;

    let mut summary = PlaySummary {
        messages: 0,
        topics: streams.len(),
    };
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    'outer: loop {
        let mut messages = read_ahead(args.file.clone(), filter.clone());
        let mut pace: Option<(Instant, u64)> = None;
        loop {
            let m = tokio::select! {
                m = messages.recv() => match m {
                    Some(m) => m?,
                    None => break,
                },
                _ = &mut shutdown => break 'outer,
            };
            let (started, first_log) = *pace.get_or_insert((Instant::now(), m.log_time_ns));
            if !args.max {
                let offset = (m.log_time_ns.saturating_sub(first_log)) as f64 * 1e-9 / args.rate;
                let due = started + Duration::from_secs_f64(offset);
                tokio::select! {
                    _ = tokio::time::sleep_until(due.into()) => {}
                    _ = &mut shutdown => break 'outer,
                }
            }
            let stream = streams.get(&m.topic).with_context(|| {
                format!(
                    "{}: {} appeared on a second read",
                    args.file.display(),
                    m.topic
                )
            })?;
            stream.put(m.data).await?;
            summary.messages += 1;
        }
        if !args.repeat {
            break;
        }
    }
    // Give the last samples and heartbeats time to leave before closing.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    agent.close().await?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remapping_moves_only_the_named_rig() {
        let remap = parse_remap("lab1=lab2").unwrap();
        assert_eq!(
            target_key("pwf/lab1/arm/state", Some(&remap)).unwrap(),
            "pwf/lab2/arm/state"
        );
        assert_eq!(
            target_key("pwf/lab1/events", Some(&remap)).unwrap(),
            "pwf/lab2/events"
        );
        assert_eq!(
            target_key("pwf/lab3/arm/state", Some(&remap)).unwrap(),
            "pwf/lab3/arm/state"
        );
        assert!(parse_remap("lab1").is_err());
        assert!(parse_remap("lab1=Lab 2").is_err());
    }
}
