//! `pwf mfcc IN.wav OUT.npy`: librosa-exact MFCCs of a WAV file, written as
//! a float32 `.npy` of shape `(n_mfcc, frames)`, the array
//! `librosa.feature.mfcc(y=y, sr=sr)` returns for the file at its own rate.

use std::path::PathBuf;

use anyhow::Result;
use pwf_analyzer::dsp::mfcc::{mfcc, MfccParams};
use pwf_analyzer::wav::{read_wav, ChannelChoice};

/// Options of `pwf mfcc`.
#[derive(Debug, clap::Args)]
pub struct MfccArgs {
    /// Input WAV (integer or float PCM, any rate).
    pub input: PathBuf,
    /// Output `.npy` (float32, shape n_mfcc × frames).
    pub output: PathBuf,
    /// Use this channel of a multichannel file (0-based).
    #[arg(long, conflicts_with = "mix")]
    pub channel: Option<usize>,
    /// Average all channels of a multichannel file.
    #[arg(long)]
    pub mix: bool,
    /// Coefficients kept.
    #[arg(long, default_value_t = 20)]
    pub n_mfcc: usize,
    /// Mel bands.
    #[arg(long, default_value_t = 128)]
    pub n_mels: usize,
    /// FFT size.
    #[arg(long, default_value_t = 2048)]
    pub n_fft: usize,
    /// Hop, samples.
    #[arg(long, default_value_t = 512)]
    pub hop: usize,
    /// Lowest mel edge, Hz.
    #[arg(long, default_value_t = 0.0)]
    pub fmin: f64,
    /// Highest mel edge, Hz (default: Nyquist).
    #[arg(long)]
    pub fmax: Option<f64>,
}

/// Runs `pwf mfcc`.
pub fn run(args: &MfccArgs) -> Result<()> {
    let choice = match (args.channel, args.mix) {
        (Some(k), _) => Some(ChannelChoice::Only(k)),
        (None, true) => Some(ChannelChoice::Mix),
        (None, false) => None,
    };
    let (signal, sample_rate_hz) = read_wav(&args.input, choice)?;
    let params = MfccParams {
        n_mfcc: args.n_mfcc,
        n_mels: args.n_mels,
        n_fft: args.n_fft,
        hop: args.hop,
        fmin_hz: args.fmin,
        fmax_hz: args.fmax,
    };
    let coefficients = mfcc(&signal, sample_rate_hz, &params)?;
    crate::npy::write(
        &args.output,
        &[coefficients.n_mfcc as u64, coefficients.frames as u64],
        coefficients.data.iter().map(|&c| c as f32),
    )?;
    println!(
        "{}: {} coefficients × {} frames at {sample_rate_hz} Hz → {}",
        args.input.display(),
        coefficients.n_mfcc,
        coefficients.frames,
        args.output.display()
    );
    Ok(())
}
