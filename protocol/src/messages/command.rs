use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{Action, Trial};

/// A request to an agent's `@cmd` queryable.
///
/// Times are capture-clock ns: in simulation the conductor says when the
/// action starts on the rig clock.
///
/// Skills and captures are **goals**: each carries a goal id, unique to the
/// commander, so that a command asked again (its answer lost on the way)
/// is answered from its first execution and never carried out twice. The
/// agent answers at once that it took the goal ([`GoalState::Running`]);
/// [`Command::Result`] asks how it stands, [`Command::Cancel`] stops it,
/// and [`Command::Stop`] halts every motion of the agent.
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
        /// The goal's id: unique to the commander.
        goal: String,
    },
    /// Take one capture now (overhead camera).
    Capture {
        /// The trial whose slice is on the board.
        trial: Trial,
        /// Before or after the interaction.
        action: Action,
        /// Capture time.
        t_ns: i64,
        /// The goal's id: unique to the commander.
        goal: String,
    },
    /// Report progress: per-stream published counts (recorder: received).
    Status,
    /// How goal `goal` stands.
    Result {
        /// The goal's id.
        goal: String,
    },
    /// Stop goal `goal` where it is, if it is still running.
    Cancel {
        /// The goal's id.
        goal: String,
    },
    /// Emergency stop: halt every motion now and take no new goal until
    /// [`Command::Resume`]. Every agent answers it, within
    /// [`STOP_ANSWER_WITHIN_MS`].
    Stop,
    /// Take goals again after a [`Command::Stop`].
    Resume,
}

/// How soon every agent answers [`Command::Stop`], ms: its motion is
/// halted by then.
pub const STOP_ANSWER_WITHIN_MS: u64 = 250;

impl Command {
    /// The goal id of a skill or capture.
    pub fn goal(&self) -> Option<&str> {
        match self {
            Command::Skill { goal, .. } | Command::Capture { goal, .. } => Some(goal),
            _ => None,
        }
    }
}

/// Where a goal is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GoalState {
    /// Taken, under way.
    Running,
    /// Done as asked.
    Succeeded,
    /// Stopped by [`Command::Cancel`].
    Cancelled,
    /// Halted by [`Command::Stop`].
    Stopped,
    /// Not taken, or failed under way (the status says why).
    Failed,
}

impl GoalState {
    /// Whether the goal is over: nothing about it changes any more.
    pub fn is_over(self) -> bool {
        self != GoalState::Running
    }
}

/// How one goal stands, as its agent answers for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GoalStatus {
    /// The goal's id.
    pub goal: String,
    /// Where it is.
    pub state: GoalState,
    /// While running: when it is expected to end, if the agent knows (a
    /// plan's length); a hint, not a promise.
    pub expected_end_ns: Option<i64>,
    /// Once over: when it ended (for a cancel or stop, where it stopped).
    pub end_ns: Option<i64>,
    /// Why it failed, or a note.
    pub detail: Option<String>,
}

impl GoalStatus {
    /// A goal taken and under way, expected to end at `expected_end_ns`.
    pub fn running(goal: &str, expected_end_ns: Option<i64>) -> Self {
        Self {
            goal: goal.to_owned(),
            state: GoalState::Running,
            expected_end_ns,
            end_ns: None,
            detail: None,
        }
    }

    /// A goal over in `state` at `end_ns`.
    pub fn over(goal: &str, state: GoalState, end_ns: Option<i64>) -> Self {
        Self {
            goal: goal.to_owned(),
            state,
            expected_end_ns: None,
            end_ns,
            detail: None,
        }
    }

    /// A goal that failed, or was not taken, and why.
    pub fn failed(goal: &str, why: impl Into<String>) -> Self {
        Self {
            detail: Some(why.into()),
            ..Self::over(goal, GoalState::Failed, None)
        }
    }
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
    /// For a goal (a skill, a capture, `Result`, `Cancel`): how it stands.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<GoalStatus>,
    /// For the recorder's `Status`: what it holds in memory, not yet
    /// written, which is how far behind the rig it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backlog: Option<Backlog>,
}

/// What a recorder has received and not yet written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Backlog {
    /// Payload bytes queued.
    pub bytes: u64,
    /// How long the oldest of them has waited, ms.
    pub oldest_ms: u64,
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
            goal: None,
            backlog: None,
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
            goal: None,
            backlog: None,
        }
    }

    /// The answer for a goal: `ok` unless it failed.
    pub fn of_goal(status: GoalStatus) -> Self {
        Self {
            ok: status.state != GoalState::Failed,
            end_ns: status.end_ns,
            detail: status.detail.clone(),
            goal: Some(status),
            ..Self::done(0)
        }
    }
}
