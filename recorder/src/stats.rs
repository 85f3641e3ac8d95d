//! Loss accounting per stream, from the envelope's `seq`.
//!
//! Every stream counts from `seq` 0, so a receiver knows exactly what it
//! should have: a jump is a gap (missed), a late arrival that fills a gap is
//! recovered (the advanced subscriber fetched it from the publisher's
//! history), and anything that did not decode is malformed.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

/// Counters of one stream.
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
    /// Next `seq` expected after the highest one seen.
    #[serde(skip)]
    next_seq: u64,
    /// The missing sequence numbers below `next_seq`.
    #[serde(skip)]
    gaps: BTreeSet<u64>,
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

impl StreamStats {
    /// Accounts for a valid sample with sequence number `seq`.
    pub fn observe(&mut self, seq: u64) -> Verdict {
        if seq >= self.next_seq {
            let skipped = seq - self.next_seq;
            if skipped > 0 {
                self.missed += skipped;
                self.gaps.extend(self.next_seq..seq);
            }
            self.next_seq = seq + 1;
            self.received += 1;
            Verdict::Fresh
        } else if self.gaps.remove(&seq) {
            self.missed -= 1;
            self.recovered += 1;
            self.received += 1;
            Verdict::Recovered
        } else {
            self.duplicates += 1;
            Verdict::Duplicate
        }
    }

    /// Accounts for a payload that is not a valid sample.
    pub fn malformed(&mut self) {
        self.malformed += 1;
    }

    /// The missing sequence numbers as inclusive ranges, for reports.
    pub fn gap_ranges(&self) -> Vec<(u64, u64)> {
        let mut ranges: Vec<(u64, u64)> = Vec::new();
        for &seq in &self.gaps {
            match ranges.last_mut() {
                Some((_, end)) if *end + 1 == seq => *end = seq,
                _ => ranges.push((seq, seq)),
            }
        }
        ranges
    }
}

/// Counters of every stream, by key.
pub type Stats = BTreeMap<String, StreamStats>;

/// A table of `stats`, one stream a line, for the end of a recording.
pub fn table(stats: &Stats) -> String {
    let mut out = format!(
        "{:<40} {:>10} {:>8} {:>10} {:>10}\n",
        "stream", "received", "missed", "recovered", "malformed"
    );
    for (key, s) in stats {
        out.push_str(&format!(
            "{:<40} {:>10} {:>8} {:>10} {:>10}\n",
            key, s.received, s.missed, s.recovered, s.malformed
        ));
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
            assert_eq!(s.observe(seq), Verdict::Fresh);
        }
        assert_eq!((s.received, s.missed), (4, 2));
        assert_eq!(s.gap_ranges(), vec![(2, 3)]);
        assert_eq!(s.observe(3), Verdict::Recovered);
        assert_eq!(s.observe(3), Verdict::Duplicate);
        assert_eq!(
            (s.received, s.missed, s.recovered, s.duplicates),
            (5, 1, 1, 1)
        );
    }

    #[test]
    fn a_stream_that_starts_late_counts_what_came_before_as_missed() {
        let mut s = StreamStats::default();
        s.observe(10);
        assert_eq!(s.missed, 10);
        assert_eq!(s.gap_ranges(), vec![(0, 9)]);
    }
}
