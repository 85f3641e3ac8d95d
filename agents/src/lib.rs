//! pwf's own agents: the simulated world, and the arm, camera, microphone
//! and conductor agents.
//!
//! Each is built on the SDK, [`pwf_agent`], like any third-party agent: one
//! Zenoh session, a liveliness token, an `@info` manifest, `@cmd`, and
//! lossless, history-keeping streams. Simulated agents are on the SDK's
//! lock-step rig clock and compute their data from the shared [`world`]
//! ([`sim`]), so that arm forces, contact sounds and images of one run agree
//! physically and are identical at any clock speed.
//!
//! This crate depends on the SDK and the protocol: agents never import the
//! recorder or the analyzer. Each agent module exposes its clap arguments and
//! an async `run`, which the `pwf agent …` subcommands call.

pub mod arm;
pub mod camera;
pub mod conductor;
pub mod dmp;
pub mod frame_clock;
pub mod franka;
pub mod microphone;
pub mod ros2;
pub mod sim;
pub mod world;
