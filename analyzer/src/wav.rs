//! Reading WAV files into the `f64` signals the DSP takes, normalised as
//! `soundfile`/`librosa.load` do (integers divided by 2^(bits−1)), with an
//! explicit choice for multichannel files.

use std::path::{Path, PathBuf};

/// Which signal to take from a multichannel file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelChoice {
    /// One channel, 0-based.
    Only(usize),
    /// The mean of all channels (`librosa.to_mono`).
    Mix,
}

/// Why a WAV file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WavError {
    /// Not a readable WAV file.
    #[error("cannot read WAV {path}: {source}")]
    Read { path: PathBuf, source: hound::Error },
    /// A multichannel file without a channel choice.
    #[error("{path} has {channels} channels: pass --channel K (0..{}) or --mix", channels - 1)]
    Ambiguous { path: PathBuf, channels: usize },
    /// A channel the file does not have.
    #[error("{path} has {channels} channels, so there is no channel {wanted}")]
    NoSuchChannel {
        path: PathBuf,
        channels: usize,
        wanted: usize,
    },
}

/// Reads `path` as one signal and its sample rate.
pub fn read_wav(path: &Path, choice: Option<ChannelChoice>) -> Result<(Vec<f64>, u32), WavError> {
    let read_err = |source| WavError::Read {
        path: path.to_owned(),
        source,
    };
    let mut reader = hound::WavReader::open(path).map_err(read_err)?;
    let spec = reader.spec();
    let channels = usize::from(spec.channels.max(1));
    let interleaved: Vec<f64> = match spec.sample_format {
        hound::SampleFormat::Float => reader
            .samples::<f32>()
            .map(|s| s.map(f64::from))
            .collect::<Result<_, _>>()
            .map_err(read_err)?,
        hound::SampleFormat::Int => {
            let scale = f64::from(1u32 << (spec.bits_per_sample - 1));
            reader
                .samples::<i32>()
                .map(|s| s.map(|v| f64::from(v) / scale))
                .collect::<Result<_, _>>()
                .map_err(read_err)?
        }
    };
    let signal = match (channels, choice) {
        (1, None | Some(ChannelChoice::Mix) | Some(ChannelChoice::Only(0))) => interleaved,
        (_, None) => {
            return Err(WavError::Ambiguous {
                path: path.to_owned(),
                channels,
            })
        }
        (_, Some(ChannelChoice::Only(k))) if k >= channels => {
            return Err(WavError::NoSuchChannel {
                path: path.to_owned(),
                channels,
                wanted: k,
            })
        }
        (_, Some(ChannelChoice::Only(k))) => interleaved
            .iter()
            .skip(k)
            .step_by(channels)
            .copied()
            .collect(),
        (_, Some(ChannelChoice::Mix)) => interleaved
            .chunks_exact(channels)
            .map(|frame| frame.iter().sum::<f64>() / channels as f64)
            .collect(),
    };
    Ok((signal, spec.sample_rate))
}
