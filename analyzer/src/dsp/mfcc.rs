//! MFCC as `librosa.feature.mfcc(y=y, sr=sr)`: mel power spectrogram →
//! `power_to_db(ref=1.0, amin=1e-10, top_db=80)` with the floor taken over
//! the whole matrix → orthonormal DCT-II over the mel bands, keeping the
//! first `n_mfcc` coefficients.

use super::{mel, stft};

/// MFCC parameters; the defaults are librosa's.
#[derive(Debug, Clone, PartialEq)]
pub struct MfccParams {
    /// Coefficients kept.
    pub n_mfcc: usize,
    /// Mel bands.
    pub n_mels: usize,
    /// FFT size (and window length).
    pub n_fft: usize,
    /// Hop between frames, samples.
    pub hop: usize,
    /// Lowest mel band edge, Hz.
    pub fmin_hz: f64,
    /// Highest mel band edge, Hz; `None` is the Nyquist frequency.
    pub fmax_hz: Option<f64>,
}

impl Default for MfccParams {
    fn default() -> Self {
        Self {
            n_mfcc: 20,
            n_mels: 128,
            n_fft: 2048,
            hop: 512,
            fmin_hz: 0.0,
            fmax_hz: None,
        }
    }
}

/// Why MFCCs cannot be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MfccError {
    /// A parameter out of range.
    #[error("invalid MFCC parameters: {0}")]
    Params(String),
    /// The signal holds NaN or infinity.
    #[error("the signal holds a non-finite sample at index {0}")]
    NonFinite(usize),
}

/// MFCCs, coefficient-major like librosa's `(n_mfcc, frames)` array.
#[derive(Debug, Clone, PartialEq)]
pub struct Mfcc {
    /// Rows.
    pub n_mfcc: usize,
    /// Columns.
    pub frames: usize,
    /// `data[c * frames + t]` is coefficient `c` of frame `t`.
    pub data: Vec<f64>,
}

/// Computes the MFCCs of `y` sampled at `sample_rate_hz`.
pub fn mfcc(y: &[f64], sample_rate_hz: u32, params: &MfccParams) -> Result<Mfcc, MfccError> {
    let nyquist = f64::from(sample_rate_hz) / 2.0;
    let fmax = params.fmax_hz.unwrap_or(nyquist);
    if params.n_fft < 2 || params.hop == 0 || params.n_mels == 0 || params.n_mfcc == 0 {
        return Err(MfccError::Params(
            "n_fft ≥ 2, hop, n_mels and n_mfcc > 0 are required".into(),
        ));
    }
    if params.n_mfcc > params.n_mels {
        return Err(MfccError::Params(format!(
            "n_mfcc {} exceeds n_mels {}",
            params.n_mfcc, params.n_mels
        )));
    }
    if !(0.0 <= params.fmin_hz && params.fmin_hz < fmax && fmax <= nyquist) || sample_rate_hz == 0 {
        return Err(MfccError::Params(format!(
            "need 0 ≤ fmin < fmax ≤ {nyquist} Hz"
        )));
    }
    if let Some(i) = y.iter().position(|x| !x.is_finite()) {
        return Err(MfccError::NonFinite(i));
    }
    let power = stft::power_spectrogram(y, params.n_fft, params.hop);
    let bank = mel::filterbank(
        f64::from(sample_rate_hz),
        params.n_fft,
        params.n_mels,
        params.fmin_hz,
        fmax,
    );
    // Mel power in dB, band-major; librosa floors at 80 dB below the peak
    // of the whole matrix.
    let frames = power.len();
    let mut db = vec![0.0; params.n_mels * frames];
    for (m, weights) in bank.iter().enumerate() {
        for (t, spectrum) in power.iter().enumerate() {
            let energy: f64 = weights.iter().zip(spectrum).map(|(w, p)| w * p).sum();
            db[m * frames + t] = 10.0 * energy.max(1e-10).log10();
        }
    }
    let peak = db.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    for value in &mut db {
        *value = value.max(peak - 80.0);
    }
    // Orthonormal DCT-II along the mel axis.
    let n = params.n_mels as f64;
    let mut data = vec![0.0; params.n_mfcc * frames];
    for k in 0..params.n_mfcc {
        let scale = if k == 0 {
            (1.0 / n).sqrt()
        } else {
            (2.0 / n).sqrt()
        };
        let basis: Vec<f64> = (0..params.n_mels)
            .map(|m| {
                scale * (std::f64::consts::PI * k as f64 * (2 * m + 1) as f64 / (2.0 * n)).cos()
            })
            .collect();
        for t in 0..frames {
            data[k * frames + t] = basis
                .iter()
                .enumerate()
                .map(|(m, b)| b * db[m * frames + t])
                .sum();
        }
    }
    Ok(Mfcc {
        n_mfcc: params.n_mfcc,
        frames,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_and_signals_are_clear_errors() {
        let p = MfccParams {
            n_mfcc: 200,
            ..MfccParams::default()
        };
        assert!(mfcc(&[0.0; 4096], 22_050, &p)
            .unwrap_err()
            .to_string()
            .contains("exceeds n_mels"));
        let err = mfcc(&[0.0, f64::NAN], 22_050, &MfccParams::default()).unwrap_err();
        assert_eq!(err, MfccError::NonFinite(1));
    }

    #[test]
    fn silence_is_the_floor_everywhere() {
        let out = mfcc(&vec![0.0; 10_000], 16_000, &MfccParams::default()).unwrap();
        // All-floor dB (-100) through the orthonormal DCT: only c0 is non-zero.
        assert!((out.data[0] - (-100.0 * 128f64.sqrt())).abs() < 1e-9);
        assert!(out.data[out.frames..].iter().all(|c| c.abs() < 1e-9));
    }
}
