//! Capture times of an audio stream from its frame position.
//!
//! A sound card counts frames on its own crystal, and the callbacks that
//! hand them over come late by a varying scheduling delay. Timestamping
//! each chunk with the time its callback ran would carry that jitter into
//! the data; counting frames at the nominal rate from one start time would
//! drift away from the wall clock by the crystal's error (tens of ppm, and
//! more on cheap interfaces). [`FrameClock`] does what audio servers do:
//! it fits a line, wall time against frame position, over the last
//! [`FIT_WINDOW_S`] of observations, and reads each chunk's time off it.
//! The line follows the device's true rate, so timestamps track the wall
//! clock, and the fit averages the jitter away. Times never go backwards.

use std::collections::VecDeque;

/// Seconds of observations the line is fitted over.
pub const FIT_WINDOW_S: f64 = 10.0;

/// Maps frame positions of one capture stream to wall-clock time.
#[derive(Debug, Clone)]
pub struct FrameClock {
    nominal_ns_per_frame: f64,
    /// (frame, wall ns) observations, relative to the first one.
    observations: VecDeque<(f64, f64)>,
    origin: Option<(u64, i64)>,
    /// The fitted line: wall ns (relative) = intercept + slope · frame (relative).
    intercept: f64,
    slope: f64,
    last_ns: Option<i64>,
}

impl FrameClock {
    /// A clock for a stream of `rate_hz` frames per second.
    pub fn new(rate_hz: u32) -> Self {
        let nominal = 1e9 / f64::from(rate_hz.max(1));
        Self {
            nominal_ns_per_frame: nominal,
            observations: VecDeque::new(),
            origin: None,
            intercept: 0.0,
            slope: nominal,
            last_ns: None,
        }
    }

    /// Records that frame `frame` was captured at wall time `wall_ns`, as
    /// far as one callback can tell, and refits the line.
    pub fn observe(&mut self, frame: u64, wall_ns: i64) {
        let (frame0, wall0) = *self.origin.get_or_insert((frame, wall_ns));
        let x = frame as f64 - frame0 as f64;
        let y = (wall_ns - wall0) as f64;
        self.observations.push_back((x, y));
        let window_frames = FIT_WINDOW_S * 1e9 / self.nominal_ns_per_frame;
        while self
            .observations
            .front()
            .is_some_and(|&(first, _)| x - first > window_frames)
        {
            self.observations.pop_front();
        }
        self.fit();
    }

    /// Least squares over the window; until it spans a second, the slope
    /// stays nominal and only the offset is averaged.
    fn fit(&mut self) {
        let n = self.observations.len() as f64;
        let mean_x = self.observations.iter().map(|o| o.0).sum::<f64>() / n;
        let mean_y = self.observations.iter().map(|o| o.1).sum::<f64>() / n;
        let span = self.observations.back().map_or(0.0, |o| o.0)
            - self.observations.front().map_or(0.0, |o| o.0);
        self.slope = if span * self.nominal_ns_per_frame < 1e9 {
            self.nominal_ns_per_frame
        } else {
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for &(x, y) in &self.observations {
                sxy += (x - mean_x) * (y - mean_y);
                sxx += (x - mean_x) * (x - mean_x);
            }
            sxy / sxx
        };
        self.intercept = mean_y - self.slope * mean_x;
    }

    /// Where the line puts frame `frame` on the wall clock, ns; `None`
    /// before any observation.
    pub fn predict(&self, frame: u64) -> Option<i64> {
        let (frame0, wall0) = self.origin?;
        let x = frame as f64 - frame0 as f64;
        Some(wall0 + (self.intercept + self.slope * x).round() as i64)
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

    /// A device whose crystal runs `ppm` fast, delivering 480-frame
    /// buffers to callbacks that run 0–4 ms late.
    fn run_device(ppm: f64, seconds: u64) -> Vec<(i64, i64)> {
        let rate = 48_000u32;
        let mut clock = FrameClock::new(rate);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let true_ns_per_frame = 1e9 / (f64::from(rate) * (1.0 + ppm * 1e-6));
        let start_ns = 1_700_000_000_000_000_000i64;
        let mut out = Vec::new();
        for buffer in 0..seconds * 100 {
            let frame = buffer * 480;
            let true_ns = start_ns + (frame as f64 * true_ns_per_frame) as i64;
            let late_ns = rng.random_range(0..4_000_000);
            clock.observe(frame, true_ns + late_ns);
            out.push((clock.time_of(frame).unwrap(), true_ns));
        }
        out
    }

    #[test]
    fn times_follow_a_fast_crystal_without_jitter_or_drift() {
        // 200 ppm: counting at the nominal rate would be 12 ms off after a minute.
        let times = run_device(200.0, 60);
        let (last_t, last_true) = times[times.len() - 1];
        // The fit's offset is the callbacks' mean lateness (2 ms); what
        // matters is that it does not grow: under 1 ms/s of drift, and
        // far less here.
        let (first_t, first_true) = times[200];
        let drift = ((last_t - last_true) - (first_t - first_true)) as f64 / 58.0;
        assert!(drift.abs() < 50_000.0, "drift {drift} ns/s");
        assert!((last_t - last_true - 2_000_000).abs() < 500_000);
        // Jitter is averaged: successive chunks are 10 ms apart to within
        // tens of microseconds, not the callbacks' 4 ms.
        for w in times[200..].windows(2) {
            let step = w[1].0 - w[0].0;
            assert!((step - 9_998_000).abs() < 50_000, "step {step}");
        }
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
        for buffer in 0..1_000u64 {
            let frame = buffer * 480;
            clock.observe(
                frame,
                (frame as f64 * 1e9 / 48_000.0 * (1.0 - 100e-6)) as i64,
            );
        }
        assert!(
            (clock.drift_ppm() + 100.0).abs() < 1.0,
            "{}",
            clock.drift_ppm()
        );
    }
}
