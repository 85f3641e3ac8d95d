use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// How samples are laid out in [`AudioChunk::data`]: interleaved, little-endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum SampleFormat {
    /// 32-bit IEEE float in [-1, 1].
    F32le,
    /// 16-bit signed integer.
    S16le,
}

impl SampleFormat {
    /// Bytes per sample of one channel.
    pub fn bytes_per_sample(self) -> usize {
        match self {
            SampleFormat::F32le => 4,
            SampleFormat::S16le => 2,
        }
    }
}

/// A block of consecutive audio frames from one microphone.
///
/// `first_frame` is the index, in the stream, of the chunk's first frame:
/// together with the sample rate it says exactly where the chunk sits, so
/// gaps and overlaps are visible without trusting timestamps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AudioChunk {
    /// Frames per second.
    pub sample_rate_hz: u32,
    /// Interleaved channels per frame.
    pub channels: u16,
    /// Layout of `data`.
    pub format: SampleFormat,
    /// Index of this chunk's first frame since the stream started.
    pub first_frame: u64,
    /// Interleaved samples, a CBOR byte string.
    #[serde(with = "serde_bytes")]
    #[schemars(with = "Vec<u8>")]
    pub data: Vec<u8>,
}

impl AudioChunk {
    /// Number of frames in `data`.
    pub fn frames(&self) -> usize {
        let frame_bytes = self.format.bytes_per_sample() * usize::from(self.channels.max(1));
        self.data.len() / frame_bytes
    }

    /// The samples as `f32`, interleaved, whatever the wire format.
    pub fn samples_f32(&self) -> Vec<f32> {
        match self.format {
            SampleFormat::F32le => self
                .data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            SampleFormat::S16le => self
                .data
                .chunks_exact(2)
                .map(|b| f32::from(i16::from_le_bytes([b[0], b[1]])) / 32768.0)
                .collect(),
        }
    }
}
