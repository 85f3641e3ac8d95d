//! Loss accounting per stream and per publisher, from the envelope's `seq`.
//!
//! Every publisher counts `seq` from 0 per stream, so a receiver knows
//! exactly what it should have: a jump is a gap (missed), a late arrival
//! that fills a gap is recovered (the advanced subscriber fetched it from
//! the publisher's history), and anything that did not decode is malformed.
//!
//! Sequences are tracked per publisher *instance* (its Zenoh session id):
//! an agent that restarts counts from 0 again, and its new samples are new,
//! not duplicates of the old instance's. Two instances whose samples
//! interleave are two live publishers on one key, which is a conflict.
//! Gaps are kept as ranges, so an absurd `seq` jump costs one entry, not
//! one per missing number.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The publisher id of samples that carry none (a plain Zenoh put).
pub const UNKNOWN_PUBLISHER: &str = "";

/// Counters of one stream, summed over its publishers.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamStats {
    /// Valid samples received and written (including recovered ones).
    pub received: u64,
    /// Sequence numbers never received (still missing).
    pub missed: u64,
    /// Samples that arrived late and filled a gap.
    pub recovered: u64,
    /// Payloads that did not decode as a pwf sample; never written.
    pub malformed: u64,
    /// Samples received twice; written once.
    pub duplicates: u64,
    /// Samples of a lossy stream the recorder dropped itself because its
    /// intake was full (they are also missed).
    #[serde(default)]
    pub dropped: u64,
    /// Publisher instances seen: more than one after an agent restarted.
    #[serde(default)]
    pub publishers: u64,
    /// Counters of each publisher instance, by its id.
    #[serde(default)]
    pub by_publisher: BTreeMap<String, PublisherCounts>,
    /// Times a sample came from an older instance after a newer one had
    /// published: two live publishers on one key.
    #[serde(default)]
    pub conflicts: u64,
    /// The stream's schema, `pwf.<Type>/<major>`, from its first valid
    /// sample: one key carries one type, and a sample of another is
    /// malformed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    /// Per publisher instance, in the order they first published.
    #[serde(skip)]
    instances: Vec<(String, Sequence)>,
}

/// What one publisher instance of a stream delivered (the `Status` reply
/// carries the same counts).
pub use pwf_protocol::messages::InstanceCounts as PublisherCounts;

/// One publisher's sequence: what it should have sent, what is missing.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Sequence {
    /// Next `seq` expected after the highest one seen (past `u64::MAX`
    /// once that was seen).
    next_seq: u128,
    /// Missing sequence numbers below `next_seq`: start → end, inclusive.
    gaps: BTreeMap<u64, u64>,
}

/// What to do with a sample, given its `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// New: write it.
    Fresh,
    /// Filled a gap: write it.
    Recovered,
    /// Already have it: skip it.
    Duplicate,
}

impl Sequence {
    /// Accounts for `seq`; returns the verdict and how many numbers it
    /// newly skipped.
    fn observe(&mut self, seq: u64) -> (Verdict, u64) {
        if u128::from(seq) >= self.next_seq {
            // Below `seq`, so it fits in a u64.
            let next = self.next_seq as u64;
            let skipped = seq - next;
            if skipped > 0 {
                self.gaps.insert(next, seq - 1);
            }
            self.next_seq = u128::from(seq) + 1;
            return (Verdict::Fresh, skipped);
        }
        let Some((&start, &end)) = self.gaps.range(..=seq).next_back() else {
            return (Verdict::Duplicate, 0);
        };
        if seq > end {
            return (Verdict::Duplicate, 0);
        }
        self.gaps.remove(&start);
        if start < seq {
            self.gaps.insert(start, seq - 1);
        }
        if seq < end {
            self.gaps.insert(seq + 1, end);
        }
        (Verdict::Recovered, 0)
    }
}

impl StreamStats {
    /// The counters a recorder reported of a stream (its `Status`):
    /// `received` in all, and what it holds of each publisher instance.
    pub fn reported(received: u64, by_publisher: BTreeMap<String, PublisherCounts>) -> Self {
        let missed = by_publisher.values().map(|c| c.missed).sum();
        Self {
            received,
            missed,
            by_publisher,
            ..Self::default()
        }
    }

    /// Accounts for a valid sample with sequence number `seq` from
    /// `publisher` (its session id, or [`UNKNOWN_PUBLISHER`]).
    pub fn observe(&mut self, publisher: &str, seq: u64) -> Verdict {
        let at = self.instance(publisher);
        if at + 1 < self.instances.len() {
            self.conflicts += 1;
        }
        let (verdict, skipped) = self.instances[at].1.observe(seq);
        let counts = self.by_publisher.entry(publisher.to_owned()).or_default();
        match verdict {
            Verdict::Fresh => {
                self.missed = self.missed.saturating_add(skipped);
                counts.missed = counts.missed.saturating_add(skipped);
                self.received += 1;
                counts.received += 1;
            }
            Verdict::Recovered => {
                self.missed -= 1;
                counts.missed -= 1;
                self.recovered += 1;
                self.received += 1;
                counts.received += 1;
            }
            Verdict::Duplicate => self.duplicates += 1,
        }
        verdict
    }

    /// Accounts for a payload that is not a valid sample.
    pub fn malformed(&mut self) {
        self.malformed += 1;
    }

    /// Accounts for a lossy sample dropped because the intake was full: a
    /// known miss of `publisher` at `seq`, when its `seq` could be read.
    pub fn dropped(&mut self, publisher: &str, seq: Option<u64>) {
        self.dropped += 1;
        let Some(seq) = seq else { return };
        let at = self.instance(publisher);
        let sequence = &mut self.instances[at].1;
        let (verdict, skipped) = sequence.observe(seq);
        if verdict == Verdict::Fresh {
            sequence.gaps.insert(seq, seq);
            let counts = self.by_publisher.entry(publisher.to_owned()).or_default();
            counts.missed = counts.missed.saturating_add(skipped + 1);
            self.missed = self.missed.saturating_add(skipped + 1);
        }
    }

    /// The index of `publisher`'s sequence, added on its first sample.
    fn instance(&mut self, publisher: &str) -> usize {
        match self.instances.iter().position(|(id, _)| id == publisher) {
            Some(at) => at,
            None => {
                self.instances
                    .push((publisher.to_owned(), Sequence::default()));
                self.publishers += 1;
                self.instances.len() - 1
            }
        }
    }

    /// The missing sequence numbers as inclusive ranges, per publisher in
    /// the order they first published, for reports.
    pub fn gap_ranges(&self) -> Vec<(u64, u64)> {
        self.instances
            .iter()
            .flat_map(|(_, s)| s.gaps.iter().map(|(&a, &b)| (a, b)))
            .collect()
    }
}

/// Counters of every stream, by key.
pub type Stats = BTreeMap<String, StreamStats>;

/// A table of `stats`, one stream a line, for the end of a recording.
pub fn table(stats: &Stats) -> String {
    let row = |cells: [&dyn std::fmt::Display; 8]| {
        format!(
            "{:<40} {:>10} {:>8} {:>10} {:>10} {:>8} {:>10} {:>9}\n",
            cells[0], cells[1], cells[2], cells[3], cells[4], cells[5], cells[6], cells[7]
        )
    };
    let mut out = row([
        &"stream",
        &"received",
        &"missed",
        &"recovered",
        &"malformed",
        &"dropped",
        &"publishers",
        &"conflicts",
    ]);
    for (key, s) in stats {
        out.push_str(&row([
            key,
            &s.received,
            &s.missed,
            &s.recovered,
            &s.malformed,
            &s.dropped,
            &s.publishers,
            &s.conflicts,
        ]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_missed_until_recovered() {
        let mut s = StreamStats::default();
        for seq in [0, 1, 4, 5] {
            assert_eq!(s.observe("a", seq), Verdict::Fresh);
        }
        assert_eq!((s.received, s.missed), (4, 2));
        assert_eq!(s.gap_ranges(), vec![(2, 3)]);
        assert_eq!(s.observe("a", 3), Verdict::Recovered);
        assert_eq!(s.observe("a", 3), Verdict::Duplicate);
        assert_eq!(s.gap_ranges(), vec![(2, 2)]);
        assert_eq!(
            (s.received, s.missed, s.recovered, s.duplicates),
            (5, 1, 1, 1)
        );
    }

    #[test]
    fn a_dropped_sample_is_a_known_miss_at_once() {
        let mut s = StreamStats::default();
        s.observe("a", 0);
        s.dropped("a", Some(1));
        s.dropped("a", Some(3));
        assert_eq!((s.received, s.missed, s.dropped), (1, 3, 2));
        assert_eq!(s.gap_ranges(), vec![(1, 1), (2, 2), (3, 3)]);
        assert_eq!(s.observe("a", 4), Verdict::Fresh);
        assert_eq!(s.missed, 3);
        s.dropped("a", None);
        assert_eq!((s.missed, s.dropped), (3, 3));
    }

    #[test]
    fn a_stream_that_starts_late_counts_what_came_before_as_missed() {
        let mut s = StreamStats::default();
        s.observe("a", 10);
        assert_eq!(s.missed, 10);
        assert_eq!(s.gap_ranges(), vec![(0, 9)]);
    }

    #[test]
    fn a_recovered_sample_in_the_middle_of_a_gap_splits_it() {
        let mut s = StreamStats::default();
        s.observe("a", 0);
        s.observe("a", 10);
        assert_eq!(s.observe("a", 5), Verdict::Recovered);
        assert_eq!(s.gap_ranges(), vec![(1, 4), (6, 9)]);
        assert_eq!(s.observe("a", 1), Verdict::Recovered);
        assert_eq!(s.observe("a", 9), Verdict::Recovered);
        assert_eq!(s.gap_ranges(), vec![(2, 4), (6, 8)]);
        assert_eq!(s.missed, 6);
    }

    #[test]
    fn an_absurd_seq_jump_costs_one_range_not_one_entry_per_number() {
        let mut s = StreamStats::default();
        s.observe("a", 0);
        assert_eq!(s.observe("a", u64::MAX), Verdict::Fresh);
        assert_eq!(s.missed, u64::MAX - 1);
        assert_eq!(s.gap_ranges(), vec![(1, u64::MAX - 1)]);
        assert_eq!(s.observe("a", u64::MAX), Verdict::Duplicate);
    }

    #[test]
    fn a_restarted_publisher_counts_from_zero_again_as_a_new_instance() {
        let mut s = StreamStats::default();
        for seq in 0..3 {
            s.observe("first", seq);
        }
        for seq in 0..3 {
            assert_eq!(s.observe("second", seq), Verdict::Fresh);
        }
        assert_eq!(
            (s.received, s.duplicates, s.publishers, s.conflicts),
            (6, 0, 2, 0)
        );
        let counts = PublisherCounts {
            received: 3,
            missed: 0,
        };
        assert_eq!(
            s.by_publisher,
            [("first".into(), counts), ("second".into(), counts)].into()
        );
    }

    #[test]
    fn two_live_publishers_on_one_key_are_a_conflict_and_each_keeps_its_own_count() {
        let mut s = StreamStats::default();
        s.observe("genuine", 0);
        s.observe("impostor", 1 << 62);
        assert_eq!(s.observe("genuine", 1), Verdict::Fresh);
        assert_eq!((s.received, s.conflicts, s.duplicates), (3, 1, 0));
        assert_eq!(
            s.by_publisher["genuine"].missed, 0,
            "the impostor's jump is its own"
        );
        assert_eq!(s.by_publisher["impostor"].missed, 1 << 62);
    }
}
