//! A WAV file played as a live microphone: its 10 ms chunks are published
//! when a real microphone would have finished capturing them, paced by the
//! file's own sample rate from the moment playing began, so a recording
//! replays through the fabric (or a test gets a free-running source) exactly
//! as a device would deliver it.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use pwf_protocol::messages::{AudioChunk, SampleFormat};
use pwf_protocol::time;

use super::CHUNKS_PER_S;
use pwf_agent::Stream;

/// A whole WAV file in the stream's wire format.
pub(super) struct Clip {
    sample_rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    /// Interleaved samples, little-endian, in `format`.
    data: Vec<u8>,
}

impl Clip {
    /// Reads `path`: 16-bit integer files stay 16-bit, others become f32.
    pub(super) fn open(path: &Path) -> Result<Self> {
        let context = || format!("reading WAV file {}", path.display());
        let mut reader = hound::WavReader::open(path).with_context(context)?;
        let spec = reader.spec();
        if spec.sample_rate == 0 || spec.channels == 0 {
            bail!(
                "{}: the header gives no sample rate or channels",
                path.display()
            );
        }
        let (format, data) = match (spec.sample_format, spec.bits_per_sample) {
            (hound::SampleFormat::Int, 16) => (
                SampleFormat::S16le,
                reader
                    .samples::<i16>()
                    .map(|s| s.map(i16::to_le_bytes))
                    .collect::<Result<Vec<_>, _>>()
                    .with_context(context)?
                    .concat(),
            ),
            (hound::SampleFormat::Float, 32) => (
                SampleFormat::F32le,
                reader
                    .samples::<f32>()
                    .map(|s| s.map(f32::to_le_bytes))
                    .collect::<Result<Vec<_>, _>>()
                    .with_context(context)?
                    .concat(),
            ),
            (hound::SampleFormat::Int, bits @ 8..=32) => {
                let full_scale = (1u64 << (bits - 1)) as f32;
                (
                    SampleFormat::F32le,
                    reader
                        .samples::<i32>()
                        .map(|s| s.map(|s| (s as f32 / full_scale).to_le_bytes()))
                        .collect::<Result<Vec<_>, _>>()
                        .with_context(context)?
                        .concat(),
                )
            }
            (format, bits) => bail!(
                "{}: {bits}-bit {format:?} samples are not supported",
                path.display()
            ),
        };
        if data.is_empty() {
            bail!("{}: the file holds no audio", path.display());
        }
        Ok(Self {
            sample_rate_hz: spec.sample_rate,
            channels: spec.channels,
            format,
            data,
        })
    }

    /// Frames per second.
    pub(super) fn sample_rate_hz(&self) -> u32 {
        self.sample_rate_hz
    }

    fn frame_bytes(&self) -> usize {
        self.format.bytes_per_sample() * usize::from(self.channels)
    }

    /// Frames in the file.
    fn frames(&self) -> u64 {
        (self.data.len() / self.frame_bytes()) as u64
    }
}

/// Nanoseconds from frame 0 to frame `frame` at `rate_hz`.
fn frame_offset_ns(frame: u64, rate_hz: u32) -> u64 {
    u64::try_from(u128::from(frame) * 1_000_000_000 / u128::from(rate_hz)).unwrap_or(u64::MAX)
}

/// Plays `clip` on `audio` at its real rate: once, or over and over with
/// `repeat`. Chunk `k`'s capture time is the start of playing plus its
/// first frame's offset in the stream, on the wall clock.
pub(super) async fn play(audio: &Stream<AudioChunk>, clip: &Clip, repeat: bool) -> Result<()> {
    let rate = clip.sample_rate_hz;
    let chunk_frames = u64::from((rate / CHUNKS_PER_S).max(1));
    let frame_bytes = clip.frame_bytes();
    let started = tokio::time::Instant::now();
    let started_ns = time::now_ns();
    let mut first_frame = 0u64;
    loop {
        let in_file = first_frame % clip.frames();
        if in_file == 0 && first_frame > 0 && !repeat {
            return Ok(());
        }
        let frames = chunk_frames.min(clip.frames() - in_file);
        let bytes = in_file as usize * frame_bytes..(in_file + frames) as usize * frame_bytes;
        let chunk = AudioChunk {
            sample_rate_hz: rate,
            channels: clip.channels,
            format: clip.format,
            first_frame,
            data: clip.data[bytes].to_vec(),
        };
        // A chunk exists once its last frame has been "captured".
        let complete = Duration::from_nanos(frame_offset_ns(first_frame + frames, rate));
        tokio::time::sleep_until(started + complete).await;
        let t_ns = started_ns.saturating_add_unsigned(frame_offset_ns(first_frame, rate));
        audio.publish(t_ns, &chunk).await?;
        first_frame += frames;
    }
}
