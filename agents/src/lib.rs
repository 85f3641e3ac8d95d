//! pwf's agents: the runtime they share, the simulated world, and the arm,
//! camera, microphone and conductor agents.
//!
//! An agent is one process with one Zenoh session ([`runtime::Agent`]). It
//! is built from the same parts whatever it senses: the shared connection
//! options ([`connect::ConnectArgs`]), a liveliness token, an `@info`
//! manifest, `@cmd`, and lossless, history-keeping streams. Simulated agents
//! add the lock-step rig clock of [`sim`] and compute their data from the
//! shared [`world`], so that arm forces, contact sounds and images of one run
//! agree physically and are identical at any clock speed.
//!
//! This crate depends only on `pwf-protocol`: agents never import the
//! recorder or the analyzer. Each agent module exposes its clap arguments and
//! an async `run`, which the `pwf agent …` subcommands call.

pub mod arm;
pub mod camera;
pub mod clock;
pub mod conductor;
pub mod connect;
pub mod dmp;
pub mod microphone;
pub mod runtime;
pub mod sim;
pub mod world;
