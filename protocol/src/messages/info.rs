use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One stream an agent publishes, as listed in its manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StreamInfo {
    /// Full key, `pwf/<rig>/<agent>/<stream>`.
    pub key: String,
    /// Schema name of its samples, `pwf.<Type>/<major>`.
    pub schema: String,
    /// Nominal rate in Hz; 0 for on-demand streams (captures, events).
    pub rate_hz: f64,
    /// Units of the payload's values, free text.
    pub units: String,
    /// Published reliable with congestion control Block (never dropped).
    pub lossless: bool,
    /// Samples published so far in this run.
    pub published: u64,
    /// The JSON Schema of its samples (`Sample<T>`, envelope and body):
    /// what a recording of a type pwf does not know describes it with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub json_schema: Option<String>,
}

/// What an agent receives from outside the fabric (a ROS 2 topic, say),
/// with the counts by which a loss upstream of pwf shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct InputInfo {
    /// Where it comes from: a ROS topic name, a device.
    pub source: String,
    /// Its type there, e.g. `sensor_msgs/msg/JointState`.
    pub kind: String,
    /// Messages received.
    pub received: u64,
    /// Messages the source's sequence numbers say never arrived.
    pub missed: u64,
    /// Messages received that could not be used (bad bytes, wrong type).
    pub malformed: u64,
    /// Why the last malformed one could not be used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// What the counts cannot tell (a source without sequence numbers).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// An agent's manifest, answered on `pwf/<rig>/<agent>/@info`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AgentInfo {
    /// The agent's name (a key chunk).
    pub name: String,
    /// What kind of agent it is: `arm`, `camera`, `microphone`, …
    pub kind: String,
    /// The backend behind it: `sim`, `cpal`, `wav`, …
    pub backend: String,
    /// pwf version of the agent binary.
    pub version: String,
    /// Host name the agent runs on.
    pub host: String,
    /// Process id.
    pub pid: u32,
    /// The agent's Zenoh session id, new for every run of the process: the
    /// recorder counts each instance's samples apart, so a restarted agent's
    /// samples are new, not duplicates.
    #[serde(default)]
    pub session: String,
    /// Streams it publishes.
    pub streams: Vec<StreamInfo>,
    /// What it receives from outside the fabric, for a bridge.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inputs: Vec<InputInfo>,
    /// Calibration and configuration, key → value (intrinsics, mounting, …).
    pub calibration: std::collections::BTreeMap<String, String>,
}
