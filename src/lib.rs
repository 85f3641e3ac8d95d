//! `pwf`'s own logic above the agents: the rig supervisor (`rig up`), the
//! evaluation (`pwf eval`), the dataset layout (`export`/`import`),
//! features from recordings, the live tools, certificates and benchmarks.
//!
//! It is a library, not code of the binary, so that tests drive it through
//! its API, and the `pwf` binary (`src/main.rs`) is only its command line.
//! It stays one crate with the binary because every module here builds on
//! all of pwf's crates (agents, recorder, analyzer, embed) at once: a
//! crate of its own would add a compile unit and split nothing apart.

pub mod bench;
pub mod calibration;
pub mod cli;
pub mod dataset;
pub mod eval;
pub mod features;
pub mod foxglove_bridge;
pub mod franka_sim;
pub mod info;
pub mod live;
pub mod mfcc;
pub mod netns;
pub mod npy;
pub mod progress;
pub mod rig;
pub mod ros2_bag;
pub mod secure;
