//! pwf's wire contract, shared by every agent, the recorder and the analyzer.
//!
//! Everything that crosses Zenoh is defined here and nowhere else:
//!
//! - [`keys`]: the key space `pwf/<rig>/<agent>/<stream>` and its control
//!   keys (`@info`, `@cmd`, `@live`), built and parsed with validated names;
//! - [`Sample`]: the envelope every payload travels in (`seq`, capture time);
//! - [`messages`]: the typed bodies (arm state, images, audio, events, …);
//! - [`codec`]: CBOR encoding with versioned schema names, and decoding that
//!   never panics on hostile bytes;
//! - [`schema`]: a JSON Schema per message type, stored by the recorder in MCAP.
//!
//! This crate does no I/O and knows nothing of Zenoh sessions, so it can be
//! used from a recorder, a converter or a test without a network.
//!
//! ```
//! use pwf_protocol::{codec, keys::{AgentName, RigName, StreamKey}, messages::Event, Sample};
//! let key = StreamKey::new(RigName::new("lab1")?, AgentName::new("arm")?, "state")?;
//! assert_eq!(key.to_string(), "pwf/lab1/arm/state");
//! let bytes = codec::encode(&Sample { seq: 0, t_ns: 1, body: Event::run_start() });
//! let back: Sample<Event> = codec::decode(&bytes)?;
//! assert_eq!(back.seq, 0);
//! # Ok::<(), pwf_protocol::Error>(())
//! ```

pub mod codec;
mod error;
pub mod keys;
pub mod messages;
mod sample;
pub mod schema;
pub mod time;

pub use error::Error;
pub use sample::Sample;
