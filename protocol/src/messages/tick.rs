use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{Action, Trial};

/// An action in progress (or the last one, held until the next begins).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ActionPhase {
    /// Which action.
    pub action: Action,
    /// When it started on the rig clock.
    pub start_ns: i64,
}

/// What is on the board and what the arm is doing: everything a simulated
/// sensor needs to compute its data from the shared world model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Scene {
    /// The current trial.
    pub trial: Trial,
    /// The current (or last) action of the trial.
    pub phase: Option<ActionPhase>,
}

/// One step of the simulated rig clock, sent to every simulated agent's
/// `@tick` queryable. An agent publishes all its samples with capture time
/// in `(previous until_ns, until_ns]`, then replies: the conductor waits for
/// every reply before the next tick, so agents stay in lock-step and the data
/// does not depend on how fast the clock runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SimTick {
    /// Advance the rig clock to this time.
    pub until_ns: i64,
    /// The scene during this step; `None` between trials.
    pub scene: Option<Scene>,
}
