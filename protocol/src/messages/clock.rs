use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// An agent's answer on `pwf/<rig>/<agent>/@time`: when the query arrived
/// and when the answer left, both on the agent's capture clock. With the
/// asker's own send and receive times these are the four timestamps of an
/// NTP exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ClockReading {
    /// The query's arrival, ns since the UNIX epoch on the agent's clock.
    pub received_ns: i64,
    /// The reply's departure, ns since the UNIX epoch on the agent's clock.
    pub sent_ns: i64,
}

/// One agent's clock against the recorder's, measured by the best of a few
/// `@time` exchanges. The sample's `t_ns` is when it was measured, on the
/// recorder's clock, so a reader can follow an offset that drifts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ClockOffset {
    /// The agent measured.
    pub agent: String,
    /// Agent clock minus recorder clock, ns: subtract it from the agent's
    /// capture times to put them on the recorder's clock.
    pub offset_ns: i64,
    /// Round-trip time of the exchange the offset comes from, ns. The
    /// offset is exact to within half of it.
    pub rtt_ns: i64,
    /// Exchanges made; the one with the shortest round trip is kept.
    pub exchanges: u32,
}
