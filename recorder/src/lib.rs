//! pwf's recorder: the rig's key space into MCAP files, and back.
//!
//! - [`stats`]: per-stream loss accounting from the envelope's `seq`;
//! - [`intake`]: the bounded queue between Zenoh and the writer, which
//!   slows lossless publishers and counts the lossy samples it drops;
//! - [`write_path`]: what becomes of a received sample, prepared (decoded,
//!   accounted for, its views built) on one thread and written on another;
//! - [`sink`]: MCAP writing (one channel per key, CBOR messages with their
//!   JSON Schema, compressed chunks flushed every second, size/time splits);
//! - [`record`]: the recorder agent that subscribes to `pwf/<rig>/**`;
//! - [`read`]: what a file holds, for `pwf info` and for tests;
//! - [`offsets`]: the agents' clock offsets a file carries, and capture
//!   times moved onto the recorder's clock with them;
//! - [`recover`]: turning a file cut off by a crash into a complete one;
//! - [`replay`]: publishing a file back on its keys at the recorded pace;
//! - [`topics`]: the globs that choose what `record` writes and `play`
//!   publishes.
//!
//! The recorder never loses a sample silently: everything it receives is
//! either written to its data channel or counted as malformed, and gaps in
//! `seq` are counted as missed (and as recovered when the publisher's
//! history fills them in later).
//!
//! It depends on `pwf-protocol` for the wire format and on the agent runtime
//! of `pwf-agents` for connection options and its own liveliness/`@cmd`.

pub mod chunks;
mod error;
pub mod foxglove;
pub mod intake;
pub mod offsets;
pub mod read;
pub mod record;
pub mod recover;
pub mod replay;
pub mod sink;
pub mod stats;
pub mod topics;
pub mod write_path;

pub use error::Error;
