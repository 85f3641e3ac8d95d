//! The drain: after the protocol, waiting until the recorder holds every
//! sample the rig's agents say they published, telling a recorder that is
//! slow from one that is stuck.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use pwf_agent::{ask_until_answered, send_command_until_answered};
use pwf_protocol::codec;
use pwf_protocol::keys::{AgentName, ControlKey, RigName};
use pwf_protocol::messages::{AgentInfo, Command, CommandReply};
use pwf_recorder::stats::{Stats, StreamStats};

use super::latency::await_features;
use super::losses::Published;
use super::Plan;

/// How long the recorder (or the analyzer) may make no progress at all
/// after the protocol before `rig up` gives up on it. A slow one that is
/// still catching up is waited for however long it takes: stopping it
/// early would lose what it has not written yet.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(60);

/// Tells a slow process from a stuck one: the count it watches (samples
/// recorded, trials analysed) must grow at least once every
/// `STALL_TIMEOUT`.
pub struct StallWatch {
    count: u64,
    since: Instant,
}

impl StallWatch {
    pub fn new() -> Self {
        Self {
            count: 0,
            since: Instant::now(),
        }
    }

    /// Whether `count` has not grown for `STALL_TIMEOUT`.
    pub fn stalled(&mut self, count: u64) -> bool {
        if count > self.count {
            self.count = count;
            self.since = Instant::now();
        }
        self.since.elapsed() > STALL_TIMEOUT
    }
}

pub async fn status(
    session: &zenoh::Session,
    rig: &RigName,
    agent: &str,
) -> Result<BTreeMap<String, u64>> {
    Ok(status_reply(session, rig, agent).await?.counts)
}

async fn status_reply(
    session: &zenoh::Session,
    rig: &RigName,
    agent: &str,
) -> Result<CommandReply> {
    let agent = AgentName::lookup(agent)?;
    let body = send_command_until_answered(session, rig, &agent, &Command::Status).await?;
    if !body.ok {
        bail!(
            "{agent}: {}",
            body.detail.unwrap_or_else(|| "refused Status".into())
        );
    }
    Ok(body)
}

/// The recorder's counters as its `Status` reports them: received per
/// stream, and per publisher instance.
fn received_stats(reply: &CommandReply) -> Stats {
    reply
        .counts
        .iter()
        .map(|(key, &received)| {
            let by_instance = reply.instances.get(key).cloned().unwrap_or_default();
            let stats = StreamStats::reported(received, by_instance);
            (key.clone(), stats)
        })
        .collect()
}

/// What `agent` has published so far, per stream, from its manifest.
async fn published_by(
    session: &zenoh::Session,
    rig: &RigName,
    agent: &str,
) -> Result<BTreeMap<String, Published>> {
    let agent = AgentName::lookup(agent)?;
    let key = ControlKey::Info.key(rig, &agent);
    let sample = ask_until_answered(session, &agent, &key, None).await?;
    let info = codec::decode::<AgentInfo>(&sample.payload().to_bytes())?.body;
    Ok(info
        .streams
        .into_iter()
        .map(|s| {
            let published = Published {
                count: s.published,
                lossless: s.lossless,
                instance: info.session.clone(),
            };
            (s.key, published)
        })
        .collect())
}

/// The streams the recorder has not accounted for yet, each as
/// `key received/published`, and how many of the published samples it has
/// accounted for: that grows only while it catches up, whatever else it
/// records. A lossless stream is accounted for when every sample is in; a
/// lossy one when every sample is in or known missed (dropped under load,
/// which no waiting brings back).
fn shortfall(published: &BTreeMap<String, Published>, received: &Stats) -> (Vec<String>, u64) {
    let mut behind = Vec::new();
    let mut held = 0;
    for (key, published) in published {
        let counts = received
            .get(key)
            .map(|s| published.held(s))
            .unwrap_or_default();
        let accounted = if published.lossless {
            counts.received
        } else {
            counts.received + counts.missed
        };
        let n = published.count;
        if accounted < n {
            behind.push(format!("{key} {}/{n}", counts.received));
        }
        held += accounted.min(n);
    }
    (behind, held)
}

/// Waits until the recorder has every sample the agents published, and
/// returns what they published and what it received. Progress is watched
/// on the published samples only (the recorder's own streams grow for
/// ever): once none has come for `STALL_TIMEOUT`, what is still short was
/// lost in flight, and the report that follows says so.
async fn drain(
    session: &zenoh::Session,
    rig: &RigName,
    recorder: &str,
    agents: &[String],
) -> Result<(BTreeMap<String, Published>, Stats)> {
    let mut published = BTreeMap::new();
    for agent in agents {
        published.extend(published_by(session, rig, agent).await?);
    }
    let mut watch = StallWatch::new();
    loop {
        let received = received_stats(&status_reply(session, rig, recorder).await?);
        let (behind, held) = shortfall(&published, &received);
        if behind.is_empty() {
            return Ok((published, received));
        }
        if watch.stalled(held) {
            tracing::warn!(
                "the recorder has received nothing more of these for {STALL_TIMEOUT:?}: {}",
                behind.join(", ")
            );
            return Ok((published, received));
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// After the protocol: waits for the analyzer's features of every trial
/// (when the rig has an analyzer), then until the recorder holds every
/// sample the sources published; returns what they published and what it
/// received, per stream.
pub async fn settle(
    session: &zenoh::Session,
    plan: &Plan,
    trials: usize,
) -> Result<(BTreeMap<String, Published>, Stats)> {
    if plan.has_analyzer {
        await_features(session, &plan.rig, trials).await?;
    }
    let recorder = plan
        .recorder
        .as_deref()
        .context("the rig has no recorder")?;
    drain(session, &plan.rig, recorder, &plan.sources).await
}
#[cfg(test)]
mod tests {
    use super::*;

    fn counts(pairs: &[(&str, u64)]) -> Stats {
        pairs
            .iter()
            .map(|&(k, received)| {
                let stats = StreamStats::reported(received, Default::default());
                (k.to_owned(), stats)
            })
            .collect()
    }

    #[test]
    fn only_published_samples_count_as_catching_up() {
        let published = counts(&[("pwf/lab1/arm/state", 10), ("pwf/lab1/cam-side/color", 5)])
            .into_iter()
            .map(|(key, stats)| {
                let lossless = key.ends_with("state");
                let published = Published {
                    count: stats.received,
                    lossless,
                    instance: String::new(),
                };
                (key, published)
            })
            .collect();
        let first = counts(&[
            ("pwf/lab1/arm/state", 10),
            ("pwf/lab1/cam-side/color", 4),
            ("pwf/lab1/recorder/clock_offsets", 3),
        ]);
        let (behind, held) = shortfall(&published, &first);
        assert_eq!(behind, ["pwf/lab1/cam-side/color 4/5"]);
        assert_eq!(held, 14);
        // The recorder's own stream and samples past the published count
        // grow, but the frame lost in flight never comes: no progress.
        let later = counts(&[
            ("pwf/lab1/arm/state", 12),
            ("pwf/lab1/cam-side/color", 4),
            ("pwf/lab1/recorder/clock_offsets", 30),
        ]);
        assert_eq!(shortfall(&published, &later), (behind, held));
        let done = counts(&[("pwf/lab1/arm/state", 10), ("pwf/lab1/cam-side/color", 5)]);
        assert_eq!(shortfall(&published, &done), (vec![], 15));
        // A lossy frame known missed (dropped under load) is waited for no
        // longer; a lossless sample known missed is (it may be recovered).
        let known_missed = |received| {
            let counts = pwf_recorder::stats::PublisherCounts {
                received,
                missed: 1,
            };
            StreamStats::reported(received, [(String::new(), counts)].into())
        };
        let dropped: Stats = [
            ("pwf/lab1/arm/state".to_owned(), known_missed(9)),
            ("pwf/lab1/cam-side/color".to_owned(), known_missed(4)),
        ]
        .into();
        assert_eq!(
            shortfall(&published, &dropped),
            (vec!["pwf/lab1/arm/state 9/10".to_owned()], 14)
        );
    }
}
