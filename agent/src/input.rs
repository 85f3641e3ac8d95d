//! What a bridge agent receives from outside the fabric, counted.
//!
//! A pwf stream's losses show in its own sequence numbers; a bridge (ROS 2,
//! a fieldbus) can lose or mangle messages before they are pwf samples at
//! all. [`Input`] counts, per source, what arrived, what the source's own
//! sequence numbers say is missing, and what could not be used; the
//! manifest (`@info`) lists the counts beside the streams, so `pwf ls` and
//! the recorder see a loss upstream of pwf as well as one inside it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use pwf_protocol::messages::InputInfo;

#[derive(Debug)]
struct Counts {
    source: String,
    kind: String,
    received: AtomicU64,
    missed: AtomicU64,
    malformed: AtomicU64,
    last_error: Mutex<Option<String>>,
    note: Mutex<Option<String>>,
}

/// One source's counters; clones count into the same totals.
#[derive(Debug, Clone)]
pub struct Input(Arc<Counts>);

impl Input {
    pub(crate) fn new(source: &str, kind: &str) -> Self {
        Self(Arc::new(Counts {
            source: source.to_owned(),
            kind: kind.to_owned(),
            received: AtomicU64::new(0),
            missed: AtomicU64::new(0),
            malformed: AtomicU64::new(0),
            last_error: Mutex::new(None),
            note: Mutex::new(None),
        }))
    }

    /// One message arrived.
    pub fn received(&self) {
        self.0.received.fetch_add(1, Ordering::Relaxed);
    }

    /// `count` messages the source numbered never arrived.
    pub fn missed(&self, count: u64) {
        self.0.missed.fetch_add(count, Ordering::Relaxed);
    }

    /// A message arrived that could not be used, for `why`.
    pub fn malformed(&self, why: impl ToString) {
        self.0.malformed.fetch_add(1, Ordering::Relaxed);
        *self.0.last_error.lock().expect("input lock") = Some(why.to_string());
    }

    /// Says what the counts cannot tell (a source without sequence
    /// numbers, states held back); the latest note stands.
    pub fn note(&self, note: impl ToString) {
        *self.0.note.lock().expect("input lock") = Some(note.to_string());
    }

    /// The counts as the manifest lists them.
    pub fn info(&self) -> InputInfo {
        InputInfo {
            source: self.0.source.clone(),
            kind: self.0.kind.clone(),
            received: self.0.received.load(Ordering::Relaxed),
            missed: self.0.missed.load(Ordering::Relaxed),
            malformed: self.0.malformed.load(Ordering::Relaxed),
            last_error: self.0.last_error.lock().expect("input lock").clone(),
            note: self.0.note.lock().expect("input lock").clone(),
        }
    }
}
