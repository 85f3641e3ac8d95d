use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{Action, Trial};

/// A request to an agent's `@cmd` queryable.
///
/// Times are capture-clock ns: in simulation the conductor says when the
/// action starts on the rig clock, and the reply says when it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", tag = "command")]
pub enum Command {
    /// Run one skill of the playing protocol on the current trial's slice.
    Skill {
        /// Which skill.
        action: Action,
        /// The trial whose slice is on the board.
        trial: Trial,
        /// When the skill starts.
        start_ns: i64,
    },
    /// Take one capture now (overhead camera).
    Capture {
        /// The trial whose slice is on the board.
        trial: Trial,
        /// Before or after the interaction.
        action: Action,
        /// Capture time.
        t_ns: i64,
    },
    /// Report progress: per-stream published counts (recorder: received).
    Status,
}

/// The answer to a [`Command`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CommandReply {
    /// Whether the command was carried out.
    pub ok: bool,
    /// When the commanded action ended (skills, captures).
    pub end_ns: Option<i64>,
    /// Per-stream counters, for `Status`: key → count.
    pub counts: std::collections::BTreeMap<String, u64>,
    /// Why it failed, or a note.
    pub detail: Option<String>,
    /// For the recorder's `Status`: per stream key, what it holds of each
    /// publisher instance (by its Zenoh session id).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub instances:
        std::collections::BTreeMap<String, std::collections::BTreeMap<String, InstanceCounts>>,
}

/// What a recorder holds of one publisher instance's stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct InstanceCounts {
    /// Valid samples received (including recovered ones).
    pub received: u64,
    /// Its sequence numbers known to be missing: gaps, and samples the
    /// publisher's heartbeat says were sent but never came.
    pub missed: u64,
}

impl CommandReply {
    /// A successful reply for an action that ended at `end_ns`.
    pub fn done(end_ns: i64) -> Self {
        Self {
            ok: true,
            end_ns: Some(end_ns),
            counts: Default::default(),
            detail: None,
            instances: Default::default(),
        }
    }

    /// A refusal, with the reason.
    pub fn refused(detail: impl Into<String>) -> Self {
        Self {
            ok: false,
            end_ns: None,
            counts: Default::default(),
            detail: Some(detail.into()),
            instances: Default::default(),
        }
    }
}
