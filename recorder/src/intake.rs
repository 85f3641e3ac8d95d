//! The recorder's intake: the queue between Zenoh's callbacks and the
//! writer, bounded by the bytes it holds and by how long its oldest sample
//! has waited.
//!
//! Zenoh hands the recorder samples on its own threads as fast as the
//! network brings them; the writer drains them as fast as it can decode,
//! compress and write. Unbounded, the queue hid a writer that fell behind
//! until one rig process held 12.6 GB and a `kill -9` lost minutes. Bounded,
//! a full queue pushes back instead:
//! - a lossless sample (congestion control *Block*) waits in the callback
//!   until there is room. That stalls Zenoh's reception from the link, so the
//!   router and then the publisher are slowed by the same Block rule that
//!   brought the sample: nothing is dropped, the rig runs at the writer's pace;
//! - a lossy sample (*Drop*) is dropped at once and counted against its
//!   stream, as its publisher would have dropped it under the same load.
//!
//! The queue counts as full while it holds [`IntakeLimits::max_bytes`]; for
//! lossless samples also while its oldest sample has waited
//! [`IntakeLimits::max_delay`]. The first bounds memory, and only it drops
//! lossy samples: a burst that a loaded machine takes a second to write is
//! no reason to lose frames. The second bounds how far the writer lags
//! behind the lossless publishers, and so what a `kill -9` takes of them
//! under a steady load: none is admitted behind one that has waited that
//! long.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How much the intake may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntakeLimits {
    /// Bytes of payload queued at most (one sample larger than this is
    /// still taken, alone, so that no sample can wait for ever).
    pub max_bytes: usize,
    /// Longest the oldest queued sample may have waited before the queue
    /// takes no more.
    pub max_delay: Duration,
}

/// What became of a pushed sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pushed<T> {
    /// Queued for the writer.
    Queued,
    /// The queue was full and the sample may be dropped: here it is back,
    /// to be counted.
    Dropped(T),
    /// The intake is closed (the recorder stops, or its writer failed).
    Closed,
}

/// The byte- and delay-bounded FIFO; see the [module docs](self).
pub struct Intake<T> {
    limits: IntakeLimits,
    state: Mutex<State<T>>,
    /// Signalled when room is made or the intake closes.
    room: Condvar,
    /// Signalled when a sample is queued or the intake closes.
    ready: Condvar,
}

struct State<T> {
    items: VecDeque<Queued<T>>,
    bytes: usize,
    closed: bool,
    report: IntakeReport,
}

/// How the intake fared: the evidence of back-pressure, for the file's
/// metadata and the recorder's summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct IntakeReport {
    /// The most payload bytes queued at once.
    pub peak_bytes: usize,
    /// Pushes that found the queue full and waited for room.
    pub waits: u64,
    /// Time they waited, in all, ms.
    pub waited_ms: u64,
    /// Samples dropped because the queue was full.
    pub drops: u64,
}

struct Queued<T> {
    item: T,
    bytes: usize,
    since: Instant,
}

impl<T> State<T> {
    /// Whether `bytes` more do not fit: over the byte bound, or, for a
    /// sample that can wait (`lossless`), behind one that has waited the
    /// longest a sample may.
    fn full(&self, limits: &IntakeLimits, bytes: usize, lossless: bool) -> bool {
        let Some(oldest) = self.items.front() else {
            return false;
        };
        self.bytes + bytes > limits.max_bytes
            || (lossless && oldest.since.elapsed() >= limits.max_delay)
    }
}

impl<T> Intake<T> {
    /// An empty, open intake.
    pub fn new(limits: IntakeLimits) -> Self {
        Self {
            limits,
            state: Mutex::new(State {
                items: VecDeque::new(),
                bytes: 0,
                closed: false,
                report: IntakeReport::default(),
            }),
            room: Condvar::new(),
            ready: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State<T>> {
        // A panic while holding the lock leaves plain data behind: go on.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues `item` of `bytes` payload bytes. When the queue is full it
    /// waits for room if `wait` (a lossless sample), or drops the item.
    pub fn push(&self, item: T, bytes: usize, wait: bool) -> Pushed<T> {
        let mut state = self.lock();
        let mut waiting_since = None;
        loop {
            if state.closed {
                return Pushed::Closed;
            }
            if !state.full(&self.limits, bytes, wait) {
                break;
            }
            if !wait {
                state.report.drops += 1;
                return Pushed::Dropped(item);
            }
            if waiting_since.is_none() {
                waiting_since = Some(Instant::now());
                state.report.waits += 1;
            }
            // Woken by the writer taking a sample; the timeout re-checks
            // the oldest sample's age, which changes with no signal.
            state = self
                .room
                .wait_timeout(state, Duration::from_millis(20))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        if let Some(since) = waiting_since {
            state.report.waited_ms += since.elapsed().as_millis() as u64;
        }
        state.bytes += bytes;
        state.report.peak_bytes = state.report.peak_bytes.max(state.bytes);
        state.items.push_back(Queued {
            item,
            bytes,
            since: Instant::now(),
        });
        drop(state);
        self.ready.notify_one();
        Pushed::Queued
    }

    /// The oldest item, waiting up to `timeout` for one; `None` on timeout
    /// or once the intake is closed and empty.
    pub fn pop(&self, timeout: Duration) -> Option<T> {
        let deadline = Instant::now() + timeout;
        let mut state = self.lock();
        loop {
            if let Some(queued) = state.items.pop_front() {
                state.bytes -= queued.bytes;
                drop(state);
                self.room.notify_all();
                return Some(queued.item);
            }
            let now = Instant::now();
            if state.closed || now >= deadline {
                return None;
            }
            state = self
                .ready
                .wait_timeout(state, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Takes no more items and wakes every waiting pusher; what is queued
    /// can still be popped.
    pub fn close(&self) {
        self.lock().closed = true;
        self.room.notify_all();
        self.ready.notify_all();
    }

    /// Whether the intake is closed and empty: the writer is done.
    pub fn is_drained(&self) -> bool {
        let state = self.lock();
        state.closed && state.items.is_empty()
    }

    /// Payload bytes queued now.
    pub fn bytes(&self) -> usize {
        self.lock().bytes
    }

    /// How long the oldest queued item has waited (zero when none is).
    pub fn oldest_wait(&self) -> Duration {
        self.lock()
            .items
            .front()
            .map_or(Duration::ZERO, |q| q.since.elapsed())
    }

    /// How the intake has fared so far.
    pub fn report(&self) -> IntakeReport {
        self.lock().report
    }

    /// Its limits.
    pub fn limits(&self) -> IntakeLimits {
        self.limits
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    fn limits(max_bytes: usize) -> IntakeLimits {
        IntakeLimits {
            max_bytes,
            max_delay: Duration::from_secs(60),
        }
    }

    #[test]
    fn a_full_queue_drops_what_may_drop_and_holds_back_what_may_not() {
        let intake = Arc::new(Intake::new(limits(100)));
        assert_eq!(intake.push(1, 60, true), Pushed::Queued);
        assert_eq!(intake.push(2, 60, false), Pushed::Dropped(2));
        let pusher = {
            let intake = intake.clone();
            std::thread::spawn(move || intake.push(3, 60, true))
        };
        std::thread::sleep(Duration::from_millis(100));
        assert!(!pusher.is_finished(), "a lossless push waits for room");
        assert_eq!(intake.bytes(), 60);
        assert_eq!(intake.pop(Duration::ZERO), Some(1));
        assert_eq!(pusher.join().unwrap(), Pushed::Queued);
        assert_eq!(intake.pop(Duration::ZERO), Some(3));
        let report = intake.report();
        assert_eq!(intake.bytes(), 0);
        assert_eq!((report.peak_bytes, report.waits, report.drops), (60, 1, 1));
        assert!(report.waited_ms >= 90, "{report:?}");
    }

    #[test]
    fn a_sample_larger_than_the_bound_is_taken_alone() {
        let intake = Intake::new(limits(10));
        assert_eq!(intake.push("big", 1000, true), Pushed::Queued);
        assert_eq!(intake.push("small", 1, false), Pushed::Dropped("small"));
    }

    #[test]
    fn the_oldest_sample_waiting_too_long_holds_back_lossless_samples_only() {
        let intake = Arc::new(Intake::new(IntakeLimits {
            max_bytes: 1 << 20,
            max_delay: Duration::from_millis(50),
        }));
        assert_eq!(intake.push(1, 1, true), Pushed::Queued);
        assert_eq!(intake.push(2, 1, true), Pushed::Queued);
        std::thread::sleep(Duration::from_millis(60));
        assert_eq!(intake.push(3, 1, false), Pushed::Queued, "a lossy one fits");
        let pusher = {
            let intake = intake.clone();
            std::thread::spawn(move || intake.push(4, 1, true))
        };
        std::thread::sleep(Duration::from_millis(50));
        assert!(!pusher.is_finished(), "a lossless one waits");
        while intake.pop(Duration::ZERO).is_some() {}
        assert_eq!(pusher.join().unwrap(), Pushed::Queued);
    }

    #[test]
    fn closing_releases_waiting_pushers_and_keeps_what_is_queued() {
        let intake = Arc::new(Intake::new(limits(1)));
        intake.push(1, 1, true);
        let pusher = {
            let intake = intake.clone();
            std::thread::spawn(move || intake.push(2, 1, true))
        };
        std::thread::sleep(Duration::from_millis(50));
        intake.close();
        assert_eq!(pusher.join().unwrap(), Pushed::Closed);
        assert!(!intake.is_drained());
        assert_eq!(intake.pop(Duration::from_secs(1)), Some(1));
        assert_eq!(intake.pop(Duration::from_secs(1)), None);
        assert!(intake.is_drained());
    }
}
