//! The simulated world that every simulated agent shares.
//!
//! Sensors of one simulated run agree physically without talking to each
//! other: each agent computes its data from the same pure functions of
//! (seed, trial, action, time). The arm's force curve, the microphones'
//! squish and drop sounds and the cameras' pictures of the slice all follow
//! from one [`item::Item`]'s physical values and one [`plan::ActionPlan`].
//!
//! - [`catalog`]: the paper's 21 foods and 7 boiled variants, and the 14
//!   slice types;
//! - [`item`]: each slice's own values and each trial's handling of it;
//! - [`contact`]: force versus compression of a slice;
//! - [`plan`]: the arm's trajectory for each skill, as a function of time;
//! - [`sound`]: contact-microphone signals (push, grasp, drop impact);
//! - [`render`]: overhead RGB-D and side-camera images;
//! - [`noise`]: counter-based noise, identical however samples are chunked.

pub mod catalog;
pub mod contact;
pub mod cut;
pub mod item;
pub mod noise;
pub mod plan;
pub mod render;
pub mod sound;
