//! The audio features `A_play` and `A_cut`: the MFCCs of each microphone
//! over a trial's feature windows (push, grasp and release of a playing
//! trial; the cut of a cutting trial), made fixed-size.
//!
//! Windows last as long as the action, which depends on the food (a soft
//! slice takes longer to push to 10 N, a tough one longer to cut through),
//! so a frame-by-frame matrix has no fixed shape. Each window is summarised
//! instead by the **mean and the standard deviation over frames**
//! (population, numpy's default `ddof=0`) of each coefficient: `2 × n_mfcc`
//! values per microphone and window. The vector is laid out microphone by
//! microphone, then window by window in protocol order, then all means
//! before all standard deviations; [`column_names`] spells it out. The mean
//! carries the timbre of the contact; the spread carries how much it
//! changes (crunch clicks, the drop's impact, the board's knock).
//!
//! Multichannel audio is mixed to mono (mean of the channels) first.

use pwf_protocol::messages::{Action, AudioChunk};
use pwf_protocol::Sample;

use crate::dsp::mfcc::MfccPlan;
use crate::trial::action_name;

/// A window's audio as mono samples, and its sample rate.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowAudio {
    /// Mono samples.
    pub samples: Vec<f64>,
    /// Frames per second.
    pub sample_rate_hz: u32,
}

/// Highest sample rate taken as audio; a chunk that claims more is refused.
pub const MAX_SAMPLE_RATE_HZ: u32 = 384_000;

/// Longest window of audio taken, in frames: ten minutes at 48 kHz. The
/// window comes from events and the frames from the microphone's chunks, both
/// a peer's word: a window past this is refused rather than allocated.
pub const MAX_WINDOW_FRAMES: u64 = 10 * 60 * 48_000;

/// Where a window of capture time lies in a microphone's frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameSpan {
    /// Index, in the chunks, of the chunk the frame times are anchored at:
    /// the last one stamped at or before the window's start.
    pub anchor: usize,
    /// The window's first frame, an absolute frame index.
    pub first: i64,
    /// The frame after the window's last.
    pub last: i64,
}

impl FrameSpan {
    /// Whether `chunk` holds any of the window's frames.
    pub fn overlaps(&self, chunk: &AudioChunk) -> bool {
        let chunk_first = chunk.first_frame as i64;
        chunk_first < self.last && chunk_first.saturating_add(chunk.frames() as i64) > self.first
    }
}

/// The frames of `chunks` (in capture order) whose capture time is in
/// `[start_ns, end_ns)`.
///
/// Frame times come from frame indices, anchored at the chunk in which the
/// window starts, so they do not depend on per-chunk timestamp jitter.
pub fn frame_span(
    chunks: &[Sample<AudioChunk>],
    start_ns: i64,
    end_ns: i64,
) -> Result<FrameSpan, String> {
    if chunks.is_empty() {
        return Err("no audio arrived".into());
    }
    let anchor = chunks.iter().rposition(|c| c.t_ns <= start_ns).unwrap_or(0);
    let (t_anchor, anchor_chunk) = (chunks[anchor].t_ns, &chunks[anchor].body);
    let rate = anchor_chunk.sample_rate_hz;
    if !(1..=MAX_SAMPLE_RATE_HZ).contains(&rate) {
        return Err(format!("the audio claims a sample rate of {rate} Hz"));
    }
    // The first frame at or after `t_ns`, as an absolute frame index; the
    // times and frame numbers are the publisher's, so nothing may overflow.
    let frame_at = |t_ns: i64| -> i64 {
        let offset = (i128::from(t_ns) - i128::from(t_anchor)) * i128::from(rate);
        let frame = i128::from(anchor_chunk.first_frame)
            + offset.div_euclid(1_000_000_000)
            + i128::from(offset.rem_euclid(1_000_000_000) != 0);
        frame.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64
    };
    Ok(FrameSpan {
        anchor,
        first: frame_at(start_ns),
        last: frame_at(end_ns),
    })
}

/// The frames of `chunks` (in capture order) whose capture time is in
/// `[start_ns, end_ns)`, mixed to mono; see [`frame_span`]. A window with
/// any frame missing is an error saying how many.
pub fn window_audio(
    chunks: &[Sample<AudioChunk>],
    start_ns: i64,
    end_ns: i64,
) -> Result<WindowAudio, String> {
    let span = frame_span(chunks, start_ns, end_ns)?;
    let (first, last) = (span.first, span.last);
    let rate = chunks[span.anchor].body.sample_rate_hz;
    let total = last.saturating_sub(first).max(0) as u64;
    if total == 0 {
        return Err("the window is shorter than one audio frame".into());
    }
    if total > MAX_WINDOW_FRAMES {
        return Err(format!(
            "the window spans {total} audio frames, more than {MAX_WINDOW_FRAMES}"
        ));
    }
    let total = total as usize;
    let mut samples = vec![0.0; total];
    let mut filled = vec![false; total];
    for chunk in chunks {
        let body = &chunk.body;
        if !span.overlaps(body) {
            continue;
        }
        if body.sample_rate_hz != rate {
            return Err(format!(
                "the sample rate changes from {rate} Hz to {} Hz in the window",
                body.sample_rate_hz
            ));
        }
        let channels = usize::from(body.channels.max(1));
        let interleaved = body.samples_f32();
        for (j, frame) in interleaved.chunks_exact(channels).enumerate() {
            let index = (body.first_frame as i64)
                .saturating_add(j as i64)
                .saturating_sub(first);
            if (0..total as i64).contains(&index) {
                let mono = frame.iter().map(|&x| f64::from(x)).sum::<f64>() / channels as f64;
                samples[index as usize] = mono;
                filled[index as usize] = true;
            }
        }
    }
    let absent = filled.iter().filter(|f| !**f).count();
    if absent > 0 {
        return Err(format!("{absent} of {total} audio frames are missing"));
    }
    Ok(WindowAudio {
        samples,
        sample_rate_hz: rate,
    })
}

/// The `2 × n_mfcc` summary of one window: coefficient means, then
/// standard deviations, over frames.
pub fn mfcc_summary(audio: &WindowAudio, plan: &mut MfccPlan) -> Result<Vec<f64>, String> {
    let m = plan.compute(&audio.samples).map_err(|e| e.to_string())?;
    let frames = m.frames as f64;
    let rows: Vec<&[f64]> = m.data.chunks_exact(m.frames).collect();
    let means: Vec<f64> = rows
        .iter()
        .map(|row| row.iter().sum::<f64>() / frames)
        .collect();
    let spreads = rows
        .iter()
        .zip(&means)
        .map(|(row, mean)| (row.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / frames).sqrt());
    let mut out = means.clone();
    out.extend(spreads);
    Ok(out)
}

/// Names of the columns of an audio feature over `mics` and the windows of
/// `actions`: `mic-board/push/mean/c0`, …
pub fn column_names(mics: &[String], actions: &[Action], n_mfcc: usize) -> Vec<String> {
    let mut names = Vec::new();
    for mic in mics {
        for &action in actions {
            for stat in ["mean", "std"] {
                for c in 0..n_mfcc {
                    names.push(format!("{mic}/{}/{stat}/c{c}", action_name(action)));
                }
            }
        }
    }
    names
}

/// The name of one microphone's block of the audio feature `feature`
/// (`a_play`, `a_cut`), as in missing-feature reports.
pub fn block_name(feature: &str, mic: &str, action: Action) -> String {
    format!("{feature}/{mic}/{}", action_name(action))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dsp::mfcc::{mfcc, MfccParams};
    use pwf_protocol::messages::SampleFormat;

    const RATE: u32 = 48_000;
    const EPOCH: i64 = 1_000_000_000_000;

    /// 10 ms chunks of a ramp whose value is the frame index.
    fn chunks(first_chunk: u64, count: u64) -> Vec<Sample<AudioChunk>> {
        (first_chunk..first_chunk + count)
            .map(|n| {
                let first_frame = n * 480;
                let data = (0..480)
                    .flat_map(|j| ((first_frame + j) as f32).to_le_bytes())
                    .collect();
                Sample {
                    seq: n,
                    t_ns: EPOCH + n as i64 * 10_000_000,
                    body: AudioChunk {
                        sample_rate_hz: RATE,
                        channels: 1,
                        format: SampleFormat::F32le,
                        first_frame,
                        data,
                    },
                }
            })
            .collect()
    }

    #[test]
    fn the_window_holds_exactly_the_frames_captured_inside_it() {
        let audio = chunks(0, 10);
        // 15 ms to 35 ms: frames 720..1680.
        let w = window_audio(&audio, EPOCH + 15_000_000, EPOCH + 35_000_000).unwrap();
        assert_eq!(w.samples.len(), 960);
        assert_eq!(w.samples[0], 720.0);
        assert_eq!(*w.samples.last().unwrap(), 1679.0);
        // A start between frames rounds up to the next frame.
        let w = window_audio(&audio, EPOCH + 10, EPOCH + 1_000_000).unwrap();
        assert_eq!(w.samples[0], 1.0);
    }

    #[test]
    fn lost_chunks_and_absent_audio_are_reported_not_papered_over() {
        let mut audio = chunks(0, 10);
        audio.remove(3);
        let err = window_audio(&audio, EPOCH, EPOCH + 50_000_000).unwrap_err();
        assert_eq!(err, "480 of 2400 audio frames are missing");
        let err = window_audio(&audio, EPOCH + 90_000_000, EPOCH + 120_000_000).unwrap_err();
        assert_eq!(err, "960 of 1440 audio frames are missing");
        assert_eq!(window_audio(&[], 0, 1).unwrap_err(), "no audio arrived");
    }

    #[test]
    fn the_summary_is_per_coefficient_mean_then_spread() {
        let tone: Vec<f64> = (0..RATE).map(|n| (n as f64 * 0.05).sin() * 0.3).collect();
        let audio = WindowAudio {
            samples: tone.clone(),
            sample_rate_hz: RATE,
        };
        let mut plan = MfccPlan::new(RATE, &MfccParams::default()).unwrap();
        let summary = mfcc_summary(&audio, &mut plan).unwrap();
        let m = mfcc(&tone, RATE, &MfccParams::default()).unwrap();
        assert_eq!(summary.len(), 40);
        let c3 = &m.data[3 * m.frames..4 * m.frames];
        let mean = c3.iter().sum::<f64>() / m.frames as f64;
        let std = (c3.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / m.frames as f64).sqrt();
        assert_eq!(summary[3], mean);
        assert!((summary[23] - std).abs() < 1e-12);
        assert_eq!(
            column_names(&["m".into()], &crate::trial::FEATURE_ACTIONS, 20)[23],
            "m/push/std/c3"
        );
    }
}
