//! The Slaney mel filterbank, as `librosa.filters.mel(sr, n_fft, n_mels,
//! fmin, fmax, htk=False, norm="slaney")`: the Auditory Toolbox mel scale
//! (linear below 1 kHz, logarithmic above) and triangles scaled to unit area.

/// Hz per mel on the linear part of the scale.
const F_SP: f64 = 200.0 / 3.0;
/// Where the scale turns logarithmic, Hz (and its mel value).
const MIN_LOG_HZ: f64 = 1000.0;
const MIN_LOG_MEL: f64 = MIN_LOG_HZ / F_SP;

/// Mels per natural-log step above 1 kHz.
fn logstep() -> f64 {
    6.4f64.ln() / 27.0
}

/// Hz → mel on the Slaney scale.
pub fn hz_to_mel(hz: f64) -> f64 {
    if hz >= MIN_LOG_HZ {
        MIN_LOG_MEL + (hz / MIN_LOG_HZ).ln() / logstep()
    } else {
        hz / F_SP
    }
}

/// Mel → Hz on the Slaney scale.
pub fn mel_to_hz(mel: f64) -> f64 {
    if mel >= MIN_LOG_MEL {
        MIN_LOG_HZ * (logstep() * (mel - MIN_LOG_MEL)).exp()
    } else {
        F_SP * mel
    }
}

/// One mel band: its triangle's weights over the FFT bins it covers.
///
/// Only the non-zero span is kept; a band touches a few bins, not all
/// `n_fft / 2 + 1`, which makes the mel step cheap next to the FFT (see the
/// mel kernel of [`super::mfcc`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// The first FFT bin with a non-zero weight.
    pub first_bin: usize,
    /// Weights of bins `first_bin..first_bin + weights.len()`.
    pub weights: Vec<f64>,
}

/// The filterbank, `n_mels` bands over `n_fft / 2 + 1` bins.
pub fn filterbank(
    sample_rate_hz: f64,
    n_fft: usize,
    n_mels: usize,
    fmin_hz: f64,
    fmax_hz: f64,
) -> Vec<Band> {
    let bins = n_fft / 2 + 1;
    let fft_freqs: Vec<f64> = (0..bins)
        .map(|i| i as f64 * sample_rate_hz / n_fft as f64)
        .collect();
    let (mel_min, mel_max) = (hz_to_mel(fmin_hz), hz_to_mel(fmax_hz));
    let mel_f: Vec<f64> = (0..n_mels + 2)
        .map(|i| mel_to_hz(mel_min + (mel_max - mel_min) * i as f64 / (n_mels + 1) as f64))
        .collect();
    (0..n_mels)
        .map(|m| {
            let (lo, centre, hi) = (mel_f[m], mel_f[m + 1], mel_f[m + 2]);
            let area_norm = 2.0 / (hi - lo);
            let dense: Vec<f64> = fft_freqs
                .iter()
                .map(|&f| {
                    let lower = (f - lo) / (centre - lo);
                    let upper = (hi - f) / (hi - centre);
                    lower.min(upper).max(0.0) * area_norm
                })
                .collect();
            let first_bin = dense.iter().position(|&w| w > 0.0).unwrap_or(0);
            let last_bin = dense.iter().rposition(|&w| w > 0.0).unwrap_or(0);
            Band {
                first_bin,
                weights: dense[first_bin..=last_bin.max(first_bin)].to_vec(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slaney_scale_is_linear_below_1_khz_and_round_trips() {
        assert!((hz_to_mel(500.0) - 7.5).abs() < 1e-12);
        assert!((hz_to_mel(1000.0) - 15.0).abs() < 1e-12);
        for hz in [0.0, 300.0, 999.0, 1000.0, 4000.0, 22_050.0] {
            assert!((mel_to_hz(hz_to_mel(hz)) - hz).abs() < 1e-9 * hz.max(1.0));
        }
    }
}
