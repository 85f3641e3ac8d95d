//! The typed bodies carried in a [`crate::Sample`].
//!
//! Each type implements [`Message`], which ties it to a versioned schema
//! name `pwf.<Type>/<major>`: the Zenoh encoding's schema on the wire and the
//! MCAP schema name in recordings. Adding an optional field keeps the major
//! version (readers ignore unknown fields); removing or retyping one bumps it.

mod arm;
mod audio;
mod clock;
mod command;
mod embedding;
mod event;
mod features;
mod image;
mod info;
mod tick;

pub use arm::{ArmState, JOINTS};
pub use audio::{AudioChunk, SampleFormat};
pub use clock::{ClockOffset, ClockReading};
pub use command::{
    Backlog, Command, CommandReply, GoalState, GoalStatus, InstanceCounts, STOP_ANSWER_WITHIN_MS,
};
pub use embedding::{Embedding, Prediction, TrialPredictions};
pub use event::{Action, Event, EventKind, Hardness, Juiciness, Trial, TrialKind};
pub use features::{ActionWindow, MissingFeature, TrialFeatures};
pub use image::{Image, ImageEncoding};
pub use info::{AgentInfo, InputInfo, StreamInfo};
pub use tick::{ActionPhase, Scene, SimTick};

use schemars::JsonSchema;
use serde::{de::DeserializeOwned, Serialize};

/// A message type of the protocol, with its stable schema identity.
pub trait Message: Serialize + DeserializeOwned + JsonSchema + Send + Sync + 'static {
    /// The type's name in schema names, e.g. `ArmState`.
    const TYPE_NAME: &'static str;
    /// The major version; readers reject any other.
    const MAJOR: u32;

    /// `pwf.<Type>/<major>`, the Zenoh encoding schema and MCAP schema name.
    fn wire_schema() -> String {
        format!("pwf.{}/{}", Self::TYPE_NAME, Self::MAJOR)
    }
}

macro_rules! message {
    ($ty:ty, $name:literal, $major:literal) => {
        impl Message for $ty {
            const TYPE_NAME: &'static str = $name;
            const MAJOR: u32 = $major;
        }
    };
}

message!(ArmState, "ArmState", 1);
message!(Image, "Image", 1);
message!(AudioChunk, "AudioChunk", 1);
message!(Event, "Event", 1);
message!(AgentInfo, "AgentInfo", 1);
message!(SimTick, "SimTick", 1);
message!(TrialFeatures, "TrialFeatures", 1);
message!(Embedding, "Embedding", 1);
message!(ClockReading, "ClockReading", 1);
message!(ClockOffset, "ClockOffset", 1);
message!(TrialPredictions, "TrialPredictions", 1);
message!(Command, "Command", 1);
message!(CommandReply, "CommandReply", 1);
