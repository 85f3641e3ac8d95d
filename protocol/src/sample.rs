use serde::{Deserialize, Serialize};

/// The envelope of every payload on a pwf data key.
///
/// `seq` counts from 0 per stream and per agent run, so a receiver can tell
/// exactly how many samples it missed. `t_ns` is the *capture* time: when the
/// sensor produced the data, in nanoseconds since the UNIX epoch on the
/// agent's clock (the rig clock in simulation). It is neither the Zenoh
/// publish timestamp nor the receive time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Sample<T> {
    /// Per-stream sequence number, from 0 at agent start, without gaps.
    pub seq: u64,
    /// Capture time, ns since the UNIX epoch on the agent's clock.
    pub t_ns: i64,
    /// The typed message.
    pub body: T,
}
