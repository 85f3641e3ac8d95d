//! What a run lost, set against what its agents published.
//!
//! Two kinds of stream are published (see the agents' manifests): lossless
//! ones (arm state, audio, events, captured frames), reliable with
//! congestion control *Block*, which must arrive whole; and lossy ones,
//! streamed camera frames, which zenoh drops under back-pressure by design
//! so that a slow link delays no one. A run that lost a lossless sample, or
//! received a malformed one anywhere, is incomplete; frames dropped from a
//! lossy stream are reported, and the run stands.

use std::collections::{BTreeMap, BTreeSet};

use pwf_recorder::stats::Stats;

/// One stream's published samples, and whether they may be dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// Samples the agent reports having published.
    pub count: u64,
    /// Whether the stream is lossless (never dropped by the transport).
    pub lossless: bool,
}

/// A run's shortfalls, each as a line naming the stream.
#[derive(Debug, Default, PartialEq)]
pub struct Losses {
    /// What must not happen: lossless samples missing, malformed samples.
    pub lost: Vec<String>,
    /// What may: frames of lossy streams dropped under load.
    pub dropped: Vec<String>,
}

impl Losses {
    /// Sets the recording's counters (`recorded`; only `received` is known
    /// of a recorder on another host) against what was `published`.
    pub fn of(published: &BTreeMap<String, Published>, recorded: &Stats) -> Self {
        let mut losses = Losses::default();
        let keys: BTreeSet<&String> = published.keys().chain(recorded.keys()).collect();
        for key in keys {
            let stats = recorded.get(key).cloned().unwrap_or_default();
            let (count, lossless) = published
                .get(key)
                .map_or((0, true), |p| (p.count, p.lossless));
            if stats.malformed > 0 {
                losses
                    .lost
                    .push(format!("{key}: {} malformed", stats.malformed));
            }
            let short = count.saturating_sub(stats.received);
            if short == 0 && stats.missed == 0 {
                continue;
            }
            let line = match published.get(key) {
                Some(_) => format!(
                    "{key}: {}/{count} recorded, {} reported missed",
                    stats.received, stats.missed
                ),
                None => format!("{key}: {} reported missed", stats.missed),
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

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_recorder::stats::StreamStats;

    fn published(lossless: bool, count: u64) -> Published {
        Published { count, lossless }
    }

    fn recorded(received: u64, missed: u64, malformed: u64) -> StreamStats {
        let mut stats = StreamStats::default();
        (stats.received, stats.missed, stats.malformed) = (received, missed, malformed);
        stats
    }

    #[test]
    fn only_lossless_shortfalls_and_malformed_samples_are_lost() {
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
                "pwf/lab1/cam-overhead/color: 1 malformed",
                "pwf/lab1/recorder/clock_offsets: 2 reported missed",
            ]
        );
        assert_eq!(losses.dropped.len(), 1);
    }
}
