//! pwf's multi-process tests, one module per area, in one test binary:
//! each binary links zenoh and burn, so one link instead of fifteen takes
//! minutes off a cold build. Run one area with
//! `cargo test --workspace --all-features --test integration multihost::`
//! (the binary is built only with the `multi-process-tests` feature, which
//! `--all-features` turns on: plain `cargo test` skips this tier).

mod common;

mod analyzer;
mod calibration;
mod cli;
mod clock;
mod commands;
mod cutting;
mod dataset;
mod deploy;
mod determinism;
mod embed;
mod eval;
mod fabric;
mod foxglove;
mod handlers_fuzz;
mod interop;
mod microphone;
mod multihost;
mod recorder;
mod ros2;
mod simulated_franka;
