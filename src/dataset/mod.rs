//! Datasets in the paper's layout: `pwf export` writes recordings out as
//! folders by food, slice type and trial (WAV, PNG, CSV and `labels.json`),
//! and `pwf import` reads such a folder back into a recording.
//!
//! - [`layout`]: the folders, files and `labels.json`, shared by both;
//! - [`export`]: recordings → folders;
//! - [`import`]: folders → a recording.
//!
//! The round trip keeps every sample a trial's features are computed from,
//! bit for bit, so `pwf features` gives the same features on the imported
//! recording as on the original.

pub mod export;
pub mod import;
pub mod layout;
