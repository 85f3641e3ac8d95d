//! Capture times of a device's stream from its own sample counter: a sound
//! card's frame position, a robot controller's millisecond clock.
//!
//! A sound card counts frames on its own crystal, and the callbacks that
//! hand them over come late by a varying scheduling delay; the backend's
//! estimate of when a block was captured also shifts by whole blocks when
//! the server changes its block size (PulseAudio's null sink moves by 8 ms
//! when a player starts). Stamping each chunk with its callback's time
//! would carry all of that into the data; counting frames at the nominal
//! rate from one start would drift from the wall clock by the crystal's
//! error. [`FrameClock`] reads each frame's time off a line:
//!
//! - its **slope**, the device's rate against the wall clock, is the least-
//!   squares fit over every observation so far, drawn toward nominal as if
//!   by [`SLOPE_PRIOR_S`] of nominal observations, so a step in the
//!   estimates cannot tilt it (a crystal's error is tens of ppm: 0.05 ms/s);
//! - its **offset** follows the mean residual of the last
//!   [`OFFSET_WINDOW_S`], freely for the first [`SETTLE_S`], then slewing
//!   at most [`MAX_SLEW_NS_PER_S`].
//!
//! So timestamps are as smooth as the frame count, track the wall clock,
//! drift from it by under 1 ms/s whatever the callbacks do, and never go
//! backwards.

use std::collections::VecDeque;

/// Seconds of nominal observations the slope is drawn toward.
pub const SLOPE_PRIOR_S: f64 = 30.0;
/// Seconds of recent observations the offset follows.
pub const OFFSET_WINDOW_S: f64 = 2.0;
/// Stream seconds during which the offset settles without a slew limit.
pub const SETTLE_S: f64 = 1.0;
/// Fastest the offset may move once settled, ns per second of stream.
pub const MAX_SLEW_NS_PER_S: f64 = 500_000.0;

/// What kind of counter a stream's frame positions come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tracking {
    /// A crystal, whose rate is nominal within ppm: the slope is fitted
    /// over the whole stream and the offset slews (see the module doc).
    Crystal,
    /// A counter that may fall behind real time for seconds (a simulator
    /// stepping slower than its nominal rate under load): the line is
    /// fitted to the last `window_s` of observations alone and read at the
    /// newest, so it smooths the arrival jitter and follows the rate as it
    /// changes.
    Stepped {
        /// Seconds of recent observations the line is fitted to.
        window_s: f64,
    },
}

/// Maps frame positions of one capture stream to wall-clock time.
#[derive(Debug, Clone)]
pub struct FrameClock {
    rate_hz: f64,
    tracking: Tracking,
    nominal_ns_per_frame: f64,
    /// The first observation: coordinates are relative to it.
    origin: Option<(u64, i64)>,
    /// Running sums over every observation: n, Σx, Σy, Σxx, Σxy.
    sums: [f64; 5],
    slope: f64,
    /// Recent (frame, wall ns) observations, relative.
    recent: VecDeque<(f64, f64)>,
    offset: f64,
    last_x: f64,
    last_ns: Option<i64>,
}

impl FrameClock {
    /// A clock for a stream of `rate_hz` frames per second, counted on a
    /// crystal.
    pub fn new(rate_hz: u32) -> Self {
        Self::tracking(rate_hz, Tracking::Crystal)
    }

    /// A clock for a stream of `rate_hz` frames per second, following the
    /// observations as `tracking` says.
    pub fn tracking(rate_hz: u32, tracking: Tracking) -> Self {
        let rate_hz = f64::from(rate_hz.max(1));
        Self {
            rate_hz,
            tracking,
            nominal_ns_per_frame: 1e9 / rate_hz,
            origin: None,
            sums: [0.0; 5],
            slope: 1e9 / rate_hz,
            recent: VecDeque::new(),
            offset: 0.0,
            last_x: 0.0,
            last_ns: None,
        }
    }

    /// Records that frame `frame` was captured at wall time `wall_ns`, as
    /// far as one callback can tell.
    pub fn observe(&mut self, frame: u64, wall_ns: i64) {
        let (frame0, wall0) = *self.origin.get_or_insert((frame, wall_ns));
        let x = frame as f64 - frame0 as f64;
        let y = (wall_ns - wall0) as f64;
        match self.tracking {
            Tracking::Crystal => self.follow_crystal(x, y),
            Tracking::Stepped { window_s } => self.follow_steps(x, y, window_s),
        }
        self.last_x = self.last_x.max(x);
    }

    /// Keeps `recent` to the observations of the last `window_s`.
    fn remember(&mut self, x: f64, y: f64, window_s: f64) {
        self.recent.push_back((x, y));
        let window = window_s * self.rate_hz;
        while self
            .recent
            .front()
            .is_some_and(|&(first, _)| x - first > window)
        {
            self.recent.pop_front();
        }
    }

    fn follow_crystal(&mut self, x: f64, y: f64) {
        for (sum, term) in self.sums.iter_mut().zip([1.0, x, y, x * x, x * y]) {
            *sum += term;
        }
        let [n, sx, sy, sxx, sxy] = self.sums;
        let prior_span = SLOPE_PRIOR_S * self.rate_hz;
        let prior = n * prior_span * prior_span / 12.0;
        // A new slope pivots the line about the latest frame, so the times
        // stamped there do not jump; only the slewing offset moves them.
        let pivot = self.offset + self.slope * self.last_x;
        self.slope =
            (sxy - sx * sy / n + prior * self.nominal_ns_per_frame) / (sxx - sx * sx / n + prior);
        self.offset = pivot - self.slope * self.last_x;

        self.remember(x, y, OFFSET_WINDOW_S);
        let target = self
            .recent
            .iter()
            .map(|&(x, y)| y - self.slope * x)
            .sum::<f64>()
            / self.recent.len() as f64;
        if x < SETTLE_S * self.rate_hz {
            self.offset = target;
        } else {
            let limit = MAX_SLEW_NS_PER_S * (x - self.last_x).max(0.0) / self.rate_hz;
            self.offset += (target - self.offset).clamp(-limit, limit);
        }
    }

    fn follow_steps(&mut self, x: f64, y: f64, window_s: f64) {
        self.remember(x, y, window_s);
        let n = self.recent.len() as f64;
        let (mean_x, mean_y) = self
            .recent
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / n, b + y / n));
        let (cov, var) = self.recent.iter().fold((0.0, 0.0), |(c, v), &(x, y)| {
            (
                c + (x - mean_x) * (y - mean_y),
                v + (x - mean_x) * (x - mean_x),
            )
        });
        self.slope = if var > 0.0 {
            cov / var
        } else {
            self.nominal_ns_per_frame
        };
        self.offset = mean_y - self.slope * mean_x;
    }

    /// Where the line puts frame `frame` on the wall clock, ns; `None`
    /// before any observation.
    pub fn predict(&self, frame: u64) -> Option<i64> {
        let (frame0, wall0) = self.origin?;
        let x = frame as f64 - frame0 as f64;
        Some(wall0 + (self.offset + self.slope * x).round() as i64)
    }

    /// The capture time of frame `frame`, ns: [`FrameClock::predict`], but
    /// later than any time returned before.
    pub fn time_of(&mut self, frame: u64) -> Option<i64> {
        let t = self.predict(frame)?;
        let t = self.last_ns.map_or(t, |last| t.max(last + 1));
        self.last_ns = Some(t);
        Some(t)
    }

    /// The device's rate against the wall clock, as the fit sees it, in
    /// parts per million off nominal (positive: the device runs slow).
    pub fn drift_ppm(&self) -> f64 {
        (self.slope / self.nominal_ns_per_frame - 1.0) * 1e6
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const START_NS: i64 = 1_700_000_000_000_000_000;

    /// A device whose crystal runs `ppm` fast, delivering 480-frame
    /// buffers to callbacks that run 0–4 ms late, whose capture estimates
    /// jump by `step_ns` after `step_at_s`. Returns (stamped, true) times.
    fn run_device(ppm: f64, seconds: u64, step_ns: i64, step_at_s: u64) -> Vec<(i64, i64)> {
        let rate = 48_000u32;
        let mut clock = FrameClock::new(rate);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let true_ns_per_frame = 1e9 / (f64::from(rate) * (1.0 + ppm * 1e-6));
        let mut out = Vec::new();
        for buffer in 0..seconds * 100 {
            let frame = buffer * 480;
            let true_ns = START_NS + (frame as f64 * true_ns_per_frame) as i64;
            let late_ns = rng.random_range(0..4_000_000);
            let step = if buffer >= step_at_s * 100 {
                step_ns
            } else {
                0
            };
            clock.observe(frame, true_ns + late_ns + step);
            out.push((clock.time_of(frame).unwrap(), true_ns));
        }
        out
    }

    /// The most the stamped times' error against the truth changes per
    /// second, over one-second steps after the first `from_s`.
    fn worst_drift_ns_per_s(times: &[(i64, i64)], from_s: usize) -> i64 {
        times[from_s * 100..]
            .iter()
            .step_by(100)
            .map(|(t, truth)| t - truth)
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .max()
            .unwrap()
    }

    #[test]
    fn times_follow_a_fast_crystal_without_its_jitter() {
        // 200 ppm: counting at the nominal rate would be 12 ms off after a minute.
        let times = run_device(200.0, 60, 0, 0);
        // The offset is the callbacks' mean lateness (2 ms); it holds.
        for (t, truth) in &times[200..] {
            assert!((t - truth - 2_000_000).abs() < 700_000, "{}", t - truth);
        }
        assert!(worst_drift_ns_per_s(&times, 1) < 1_000_000);
        // Jitter is averaged away: successive chunks are 10 ms apart to
        // within microseconds, not the callbacks' 4 ms.
        for w in times[100..].windows(2) {
            let step = w[1].0 - w[0].0;
            assert!((step - 9_998_000).abs() < 10_000, "step {step}");
        }
    }

    #[test]
    fn a_step_in_the_estimates_is_followed_at_a_bounded_slew() {
        // PulseAudio's estimates jump 8 ms when a player starts.
        let times = run_device(0.0, 60, 8_000_000, 5);
        // The slew limit, plus the slope learning the step's tilt: under
        // the 1 ms/s the fabric promises.
        let worst = worst_drift_ns_per_s(&times, 1);
        assert!(worst < 1_000_000, "{worst}");
        let (t, truth) = times[times.len() - 1];
        assert!((t - truth - 10_000_000).abs() < 700_000, "{}", t - truth);
    }

    #[test]
    fn times_never_go_backwards() {
        let mut clock = FrameClock::new(48_000);
        clock.observe(0, 1_000_000_000);
        let a = clock.time_of(480).unwrap();
        // A callback far earlier than the line expects pulls the fit back.
        clock.observe(480, 900_000_000);
        let b = clock.time_of(480).unwrap();
        assert!(b > a);
    }

    #[test]
    fn the_measured_drift_is_the_crystals() {
        let mut clock = FrameClock::new(48_000);
        for buffer in 0..30_000u64 {
            let frame = buffer * 480;
            clock.observe(
                frame,
                (frame as f64 * 1e9 / 48_000.0 * (1.0 - 100e-6)) as i64,
            );
        }
        // After 300 s the prior of 30 s weighs 1 %.
        assert!(
            (clock.drift_ppm() + 100.0).abs() < 2.0,
            "{}",
            clock.drift_ppm()
        );
    }

    #[test]
    fn a_stepped_counter_that_falls_behind_real_time_is_followed_within_10_ms() {
        // A simulator's 1 kHz step counter: real time for 2 s, then 60 % of
        // it for 5 s, then real time again; each state arrives 0-1 ms late.
        let mut clock = FrameClock::tracking(1000, Tracking::Stepped { window_s: 0.05 });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut wall_ns, mut worst_ns) = (START_NS, 0i64);
        for step in 0..6_000u64 {
            let ms_per_step = if (2_000..5_000).contains(&step) {
                1.0 / 0.6
            } else {
                1.0
            };
            wall_ns += (ms_per_step * 1e6) as i64;
            clock.observe(step, wall_ns + rng.random_range(0..1_000_000));
            let stamped = clock.time_of(step).unwrap();
            if step > 500 {
                worst_ns = worst_ns.max((stamped - wall_ns).abs());
            }
        }
        assert!(worst_ns < 10_000_000, "{worst_ns} ns off the wall clock");
    }
}
