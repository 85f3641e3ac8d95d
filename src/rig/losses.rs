//! What a run lost, set against what its agents published.
//!
//! Two kinds of stream are published (see the agents' manifests): lossless
//! ones (arm state, audio, events, captured frames), reliable with
//! congestion control *Block*, which must arrive whole; and lossy ones,
//! streamed camera frames, which zenoh drops under back-pressure by design
//! so that a slow link delays no one. A run that lost a lossless sample is
//! incomplete; frames dropped from a lossy stream are reported, and the run
//! stands.
//!
//! Each agent is judged by what its own instance published: the recorder
//! counts every publisher instance apart, so an agent restarted mid-run is
//! judged by its new run, and a sample some other peer put on its key (a
//! stray tool, a hostile one) neither fills nor opens a gap in its
//! sequence. What the recorder refused (malformed samples) is not the rig's
//! data: it is named, and the run stands.

use std::collections::{BTreeMap, BTreeSet};

use pwf_recorder::stats::{PublisherCounts, Stats, StreamStats};

/// One stream's published samples, and whether they may be dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// Samples the agent reports having published.
    pub count: u64,
    /// Whether the stream is lossless (never dropped by the transport).
    pub lossless: bool,
    /// The publishing instance (its Zenoh session id; empty if unknown).
    /// Its count is set against what the recorder received from that
    /// instance alone: an agent that restarted reports only its new run,
    /// and the old run's samples must not stand in for the new one's.
    pub instance: String,
}

impl Published {
    /// What of this stream the recorder holds from its publishing instance,
    /// and what it missed of it, given its counters for the whole stream.
    pub fn held(&self, stats: &StreamStats) -> PublisherCounts {
        if self.instance.is_empty() {
            return whole_stream(stats);
        }
        stats
            .by_publisher
            .get(&self.instance)
            .copied()
            .unwrap_or_default()
    }
}

/// A run's shortfalls, each as a line naming the stream.
#[derive(Debug, Default, PartialEq)]
pub struct Losses {
    /// What must not happen: lossless samples missing.
    pub lost: Vec<String>,
    /// What may: frames of lossy streams dropped under load.
    pub dropped: Vec<String>,
    /// What the recorder refused: payloads that were no valid sample.
    pub refused: Vec<String>,
    /// Keys on which two publisher instances published at once: two live
    /// agents of one name, or a stranger on an agent's key.
    pub conflicts: Vec<String>,
}

impl Losses {
    /// Sets the recording's counters (`recorded`; only `received` is known
    /// of a recorder on another host) against what was `published`.
    pub fn of(published: &BTreeMap<String, Published>, recorded: &Stats) -> Self {
        let mut losses = Losses::default();
        let keys: BTreeSet<&String> = published.keys().chain(recorded.keys()).collect();
        for key in keys {
            let stats = recorded.get(key).cloned().unwrap_or_default();
            if stats.malformed > 0 {
                losses
                    .refused
                    .push(format!("{key}: {} malformed", stats.malformed));
            }
            if stats.conflicts > 0 {
                losses.conflicts.push(format!(
                    "{key}: {} publishers, interleaved {} times",
                    stats.publishers, stats.conflicts
                ));
            }
            let (count, lossless, held) = match published.get(key) {
                Some(p) => (p.count, p.lossless, p.held(&stats)),
                None => (0, true, whole_stream(&stats)),
            };
            let short = count.saturating_sub(held.received);
            if short == 0 && held.missed == 0 {
                continue;
            }
            let line = match published.get(key) {
                Some(_) => format!(
                    "{key}: {}/{count} recorded, {} reported missed",
                    held.received, held.missed
                ),
                None => format!("{key}: {} reported missed", held.missed),
            };
            if lossless {
                losses.lost.push(line);
            } else {
                losses.dropped.push(line);
            }
        }
        losses
    }
}

/// A stream's counters over all its publishers: how a stream no source
/// claims (the recorder's own), or of an unknown instance, is judged.
fn whole_stream(stats: &StreamStats) -> PublisherCounts {
    PublisherCounts {
        received: stats.received,
        missed: stats.missed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_recorder::stats::StreamStats;

    fn published(lossless: bool, count: u64) -> Published {
        Published {
            count,
            lossless,
            instance: String::new(),
        }
    }

    fn recorded(received: u64, missed: u64, malformed: u64) -> StreamStats {
        let mut stats = StreamStats::default();
        (stats.received, stats.missed, stats.malformed) = (received, missed, malformed);
        stats
    }

    #[test]
    fn only_lossless_shortfalls_are_lost_and_malformed_samples_are_refused() {
        let published: BTreeMap<String, Published> = [
            ("pwf/lab1/arm/state", published(true, 1000)),
            ("pwf/lab1/cam-side/color", published(false, 50)),
            ("pwf/lab1/cam-overhead/color", published(true, 4)),
        ]
        .into_iter()
        .map(|(k, p)| (k.to_owned(), p))
        .collect();
        let whole: Stats = [
            ("pwf/lab1/arm/state", recorded(1000, 0, 0)),
            ("pwf/lab1/cam-side/color", recorded(50, 0, 0)),
            ("pwf/lab1/cam-overhead/color", recorded(4, 0, 0)),
            // The recorder's own stream: published by no source.
            ("pwf/lab1/recorder/clock_offsets", recorded(7, 0, 0)),
        ]
        .into_iter()
        .map(|(k, s)| (k.to_owned(), s))
        .collect();
        assert_eq!(Losses::of(&published, &whole), Losses::default());

        let mut dropped_frame = whole.clone();
        dropped_frame.insert("pwf/lab1/cam-side/color".into(), recorded(49, 1, 0));
        assert_eq!(
            Losses::of(&published, &dropped_frame),
            Losses {
                lost: vec![],
                dropped: vec!["pwf/lab1/cam-side/color: 49/50 recorded, 1 reported missed".into()],
                refused: vec![],
                conflicts: vec![],
            }
        );

        let mut broken = dropped_frame.clone();
        broken.insert("pwf/lab1/arm/state".into(), recorded(999, 0, 0));
        broken.insert("pwf/lab1/cam-overhead/color".into(), recorded(4, 0, 1));
        broken.insert("pwf/lab1/recorder/clock_offsets".into(), recorded(7, 2, 0));
        let losses = Losses::of(&published, &broken);
        assert_eq!(
            losses.lost,
            [
                "pwf/lab1/arm/state: 999/1000 recorded, 0 reported missed",
                "pwf/lab1/recorder/clock_offsets: 2 reported missed",
            ]
        );
        assert_eq!(losses.dropped.len(), 1);
        assert_eq!(losses.refused, ["pwf/lab1/cam-overhead/color: 1 malformed"]);
    }

    #[test]
    fn a_restarted_agent_is_judged_by_what_its_new_instance_published() {
        let key = "pwf/lab1/arm/state".to_owned();
        let mut stats = StreamStats::default();
        for seq in 0..100 {
            stats.observe("old", seq);
        }
        let new = Published {
            count: 10,
            lossless: true,
            instance: "new".into(),
        };
        let published: BTreeMap<String, Published> = [(key.clone(), new)].into();
        let recorded: Stats = [(key.clone(), stats.clone())].into();
        assert_eq!(
            Losses::of(&published, &recorded).lost,
            ["pwf/lab1/arm/state: 0/10 recorded, 0 reported missed"],
            "the old run's 100 samples do not stand in for the new run's 10"
        );
        for seq in 0..10 {
            stats.observe("new", seq);
        }
        // A stranger's absurd seq on the same key opens no gap in the arm's;
        // its samples amid the arm's are a conflict, named.
        stats.observe("stranger", u64::MAX);
        stats.observe("new", 10);
        let recorded: Stats = [(key, stats)].into();
        let losses = Losses::of(&published, &recorded);
        assert_eq!((losses.lost.len(), losses.dropped.len()), (0, 0));
        assert_eq!(
            losses.conflicts,
            ["pwf/lab1/arm/state: 3 publishers, interleaved 1 times"]
        );
    }
}
