//! The clock offsets a recording carries, and capture times put on one
//! clock with them.
//!
//! Each agent stamps capture times on its own machine's clock. The recorder
//! measures every agent's offset (agent clock minus recorder clock) every
//! few seconds and records it on `pwf/<rig>/<recorder>/clock_offsets`. To
//! compare streams from different machines, move each capture time onto the
//! recorder's clock: subtract the agent's offset at that moment, linearly
//! interpolated between the measurements around it (so a clock that drifts
//! is followed), and held constant before the first and after the last.

use std::collections::BTreeMap;

use pwf_protocol::codec;
use pwf_protocol::messages::{ClockOffset, Message};

/// Whether messages of `schema` are clock offsets: measurements of the
/// recording machines' clocks rather than data of the rig. It runs on every
/// message of a file, so the schema name is built once.
pub fn is_clock_offset(schema: &str) -> bool {
    static NAME: std::sync::LazyLock<String> = std::sync::LazyLock::new(ClockOffset::wire_schema);
    schema == NAME.as_str()
}

/// One measurement of one agent's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Measurement {
    /// When it was made, on the recorder's clock, ns.
    pub measured_ns: i64,
    /// Agent clock minus recorder clock, ns.
    pub offset_ns: i64,
    /// Round trip of the exchange, ns: the offset is exact to half of it.
    pub rtt_ns: i64,
}

/// Every agent's measurements, in the order they were made.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClockOffsets {
    by_agent: BTreeMap<String, Vec<Measurement>>,
}

impl ClockOffsets {
    /// Takes in a recorded message if it is a clock offset; others are ignored.
    pub fn add_message(&mut self, schema: &str, data: &[u8]) {
        if !is_clock_offset(schema) {
            return;
        }
        match codec::decode::<ClockOffset>(data) {
            Ok(sample) => self.add(sample.t_ns, &sample.body),
            Err(e) => tracing::warn!("skipping a clock offset that does not decode: {e}"),
        }
    }

    /// Adds one measurement made at `measured_ns` on the recorder's clock.
    pub fn add(&mut self, measured_ns: i64, offset: &ClockOffset) {
        let series = self.by_agent.entry(offset.agent.clone()).or_default();
        // Recorded in order, so this is almost always the end.
        let at = series.partition_point(|m| m.measured_ns <= measured_ns);
        series.insert(
            at,
            Measurement {
                measured_ns,
                offset_ns: offset.offset_ns,
                rtt_ns: offset.rtt_ns,
            },
        );
    }

    /// The agents measured, each with its measurements in time order.
    pub fn agents(&self) -> impl Iterator<Item = (&str, &[Measurement])> {
        self.by_agent
            .iter()
            .map(|(a, m)| (a.as_str(), m.as_slice()))
    }

    /// Whether no offset was recorded.
    pub fn is_empty(&self) -> bool {
        self.by_agent.is_empty()
    }

    /// `agent`'s capture time `t_ns` on the recorder's clock, or `None`
    /// when the agent was never measured.
    pub fn to_recorder_clock(&self, agent: &str, t_ns: i64) -> Option<i64> {
        let series = self.by_agent.get(agent)?;
        let first = series.first()?;
        // Where t_ns falls on the recorder's clock, to pick the measurements
        // around it; the offset changes slowly, so one step is enough.
        let near = t_ns.saturating_sub(first.offset_ns);
        let after = series.partition_point(|m| m.measured_ns <= near);
        let offset = match (
            after.checked_sub(1).map(|i| series[i]),
            series.get(after).copied(),
        ) {
            (Some(a), Some(b)) => {
                // In f64: whatever a file holds, nothing overflows.
                let span = b.measured_ns as f64 - a.measured_ns as f64;
                let along = (near as f64 - a.measured_ns as f64) / span;
                let change = (b.offset_ns as f64 - a.offset_ns as f64) * along;
                a.offset_ns.saturating_add(change.round() as i64)
            }
            (Some(only), None) | (None, Some(only)) => only.offset_ns,
            (None, None) => unreachable!("the series is not empty"),
        };
        Some(t_ns.saturating_sub(offset))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn offset(agent: &str, offset_ns: i64) -> ClockOffset {
        ClockOffset {
            agent: agent.into(),
            offset_ns,
            rtt_ns: 100_000,
            exchanges: 8,
        }
    }

    #[test]
    fn a_drifting_clock_is_followed_between_measurements() {
        let mut offsets = ClockOffsets::default();
        // 250 ms ahead at t = 10 s, 252 ms ahead at t = 12 s (1 ms/s drift).
        offsets.add(12_000_000_000, &offset("arm", 252_000_000));
        offsets.add(10_000_000_000, &offset("arm", 250_000_000));
        let aligned = |t| offsets.to_recorder_clock("arm", t).unwrap();
        // Captured at recorder time 11 s, stamped 251 ms ahead.
        assert!((aligned(11_251_000_000) - 11_000_000_000).abs() <= 10_000);
        // Before the first and after the last, the nearest offset holds.
        assert_eq!(aligned(5_250_000_000), 5_000_000_000);
        assert_eq!(aligned(20_252_000_000), 20_000_000_000);
        assert_eq!(offsets.to_recorder_clock("camera", 0), None);
    }

    #[test]
    fn only_clock_offsets_are_taken_from_a_recording() {
        let mut offsets = ClockOffsets::default();
        let sample = pwf_protocol::Sample {
            seq: 0,
            t_ns: 7,
            body: offset("mic-board", -3),
        };
        offsets.add_message("pwf.ClockOffset/1", &codec::encode(&sample));
        offsets.add_message("pwf.Event/1", b"not an offset");
        let agents: Vec<_> = offsets.agents().collect();
        assert_eq!(
            agents,
            vec![(
                "mic-board",
                &[Measurement {
                    measured_ns: 7,
                    offset_ns: -3,
                    rtt_ns: 100_000
                }][..]
            )]
        );
    }
}
