//! MFCC as `librosa.feature.mfcc(y=y, sr=sr)`: mel power spectrogram →
//! `power_to_db(ref=1.0, amin=1e-10, top_db=80)` with the floor taken over
//! the whole matrix → orthonormal DCT-II over the mel bands, keeping the
//! first `n_mfcc` coefficients.

use super::mel;
use super::stft::Stft;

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

/// Frames that go through the mel bands together; see [`MfccPlan::compute`].
const FRAME_BLOCK: usize = 8;

/// Computes the MFCCs of `y` sampled at `sample_rate_hz`.
pub fn mfcc(y: &[f64], sample_rate_hz: u32, params: &MfccParams) -> Result<Mfcc, MfccError> {
    MfccPlan::new(sample_rate_hz, params)?.compute(y)
}

/// Everything MFCC needs that does not depend on the signal — the FFT
/// plan, window, mel bands and DCT basis — made once, for computing the
/// MFCCs of many signals at one sample rate (the analyzer's windows).
pub struct MfccPlan {
    stft: Stft,
    bands: Vec<mel::Band>,
    /// The orthonormal DCT-II basis, band-major: `dct_by_band[m * n_mfcc + k]`
    /// weighs band `m` in coefficient `k`.
    dct_by_band: Vec<f64>,
    n_mfcc: usize,
    /// The CPU has AVX2: the kernels run their 256-bit build.
    wide: bool,
}

impl MfccPlan {
    /// Plans MFCCs of `params` for audio at `sample_rate_hz`.
    pub fn new(sample_rate_hz: u32, params: &MfccParams) -> Result<Self, MfccError> {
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
        if !(0.0 <= params.fmin_hz && params.fmin_hz < fmax && fmax <= nyquist)
            || sample_rate_hz == 0
        {
            return Err(MfccError::Params(format!(
                "need 0 ≤ fmin < fmax ≤ {nyquist} Hz"
            )));
        }
        let stft = Stft::new(params.n_fft, params.hop);
        let bands = mel::filterbank(
            f64::from(sample_rate_hz),
            params.n_fft,
            params.n_mels,
            params.fmin_hz,
            fmax,
        );
        let n = params.n_mels as f64;
        let mut dct_by_band = Vec::with_capacity(params.n_mels * params.n_mfcc);
        for m in 0..params.n_mels {
            dct_by_band.extend((0..params.n_mfcc).map(|k| {
                let scale = if k == 0 {
                    (1.0 / n).sqrt()
                } else {
                    (2.0 / n).sqrt()
                };
                scale * (std::f64::consts::PI * k as f64 * (2 * m + 1) as f64 / (2.0 * n)).cos()
            }));
        }
        Ok(Self {
            wide: kernels::wide_available(),
            stft,
            bands,
            dct_by_band,
            n_mfcc: params.n_mfcc,
        })
    }

    /// The MFCCs of `y`.
    pub fn compute(&mut self, y: &[f64]) -> Result<Mfcc, MfccError> {
        if let Some(i) = y.iter().position(|x| !x.is_finite()) {
            return Err(MfccError::NonFinite(i));
        }
        let n_mels = self.bands.len();
        let bins = self.stft.bins();
        let frames = self.stft.frames(y.len());
        // Mel power in dB, frame-major. Frames go through the mel bands
        // FRAME_BLOCK at a time, bin-major, so each weight multiplies a row
        // of independent frames and the sums vectorise instead of waiting
        // on one another; each sum still adds its bins in order.
        let mut db = vec![0.0; frames * n_mels];
        let mut block = vec![0.0; bins * FRAME_BLOCK];
        for first in (0..frames).step_by(FRAME_BLOCK) {
            let count = FRAME_BLOCK.min(frames - first);
            for f in 0..count {
                for (bin, c) in self.stft.spectrum(y, first + f).iter().enumerate() {
                    block[bin * FRAME_BLOCK + f] = c.norm_sqr();
                }
            }
            let rows = &mut db[first * n_mels..(first + count) * n_mels];
            kernels::mel_db(self.wide, &self.bands, &block, rows);
        }
        // librosa floors at 80 dB below the peak of the whole matrix.
        let peak = db.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut data = vec![0.0; self.n_mfcc * frames];
        kernels::dct(
            self.wide,
            &self.dct_by_band,
            self.n_mfcc,
            &db,
            peak - 80.0,
            &mut data,
        );
        Ok(Mfcc {
            n_mfcc: self.n_mfcc,
            frames,
            data,
        })
    }
}

/// The two hot loops, built for the baseline CPU and again with AVX2, the
/// one to run chosen at run time. Both builds do the same arithmetic in the
/// same order, so they give the same values.
mod kernels {
    use super::{mel, FRAME_BLOCK};

    /// `10 / ln 10`: dB from a natural logarithm, cheaper than `log10`.
    const DB_PER_NEPER: f64 = 4.342_944_819_032_518;

    /// Whether this CPU runs the AVX2 builds.
    pub fn wide_available() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }

    /// Mel energies in dB of up to FRAME_BLOCK frames, from their power
    /// spectra stored bin-major in `block` (`block[bin * FRAME_BLOCK + f]`),
    /// into `rows` (frame-major, one row of bands per frame).
    ///
    /// Each weight multiplies a row of independent frames, so the sums
    /// vectorise instead of waiting on one another; each sum still adds
    /// its bins in order.
    #[inline(always)]
    fn mel_db_body(bands: &[mel::Band], block: &[f64], rows: &mut [f64]) {
        let n_mels = bands.len();
        let count = rows.len() / n_mels;
        for (m, band) in bands.iter().enumerate() {
            let mut energy = [0.0; FRAME_BLOCK];
            let first = band.first_bin * FRAME_BLOCK;
            let span = &block[first..first + band.weights.len() * FRAME_BLOCK];
            for (w, row) in band.weights.iter().zip(span.chunks_exact(FRAME_BLOCK)) {
                for (e, p) in energy.iter_mut().zip(row) {
                    *e += w * p;
                }
            }
            for (f, e) in energy[..count].iter().enumerate() {
                rows[f * n_mels + m] = DB_PER_NEPER * e.max(1e-10).ln();
            }
        }
    }

    /// The orthonormal DCT-II of every frame of `db` (frame-major), each
    /// value first floored at `floor`, into `data` (coefficient-major).
    /// The coefficients of a frame accumulate side by side over the bands.
    #[inline(always)]
    fn dct_body(basis_by_band: &[f64], n_mfcc: usize, db: &[f64], floor: f64, data: &mut [f64]) {
        let n_mels = basis_by_band.len() / n_mfcc;
        let frames = db.len() / n_mels;
        let mut coefficients = vec![0.0; n_mfcc];
        for (t, frame_db) in db.chunks_exact(n_mels).enumerate() {
            coefficients.fill(0.0);
            for (d, basis) in frame_db.iter().zip(basis_by_band.chunks_exact(n_mfcc)) {
                let d = d.max(floor);
                for (c, b) in coefficients.iter_mut().zip(basis) {
                    *c += b * d;
                }
            }
            for (k, c) in coefficients.iter().enumerate() {
                data[k * frames + t] = *c;
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn mel_db_avx2(bands: &[mel::Band], block: &[f64], rows: &mut [f64]) {
        mel_db_body(bands, block, rows)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn dct_avx2(basis_by_band: &[f64], n_mfcc: usize, db: &[f64], floor: f64, data: &mut [f64]) {
        dct_body(basis_by_band, n_mfcc, db, floor, data)
    }

    /// [`mel_db_body`], wide when `wide` (which [`wide_available`] vouches for).
    pub fn mel_db(wide: bool, bands: &[mel::Band], block: &[f64], rows: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if wide {
            // SAFETY: `wide` comes from `wide_available`: the CPU has AVX2.
            return unsafe { mel_db_avx2(bands, block, rows) };
        }
        let _ = wide;
        mel_db_body(bands, block, rows)
    }

    /// [`dct_body`], wide when `wide` (which [`wide_available`] vouches for).
    pub fn dct(
        wide: bool,
        basis_by_band: &[f64],
        n_mfcc: usize,
        db: &[f64],
        floor: f64,
        data: &mut [f64],
    ) {
        #[cfg(target_arch = "x86_64")]
        if wide {
            // SAFETY: `wide` comes from `wide_available`: the CPU has AVX2.
            return unsafe { dct_avx2(basis_by_band, n_mfcc, db, floor, data) };
        }
        let _ = wide;
        dct_body(basis_by_band, n_mfcc, db, floor, data)
    }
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
    fn the_wide_and_baseline_kernels_give_the_same_values() {
        let y: Vec<f64> = (0..30_000)
            .map(|n| (n as f64 * 0.031).sin() * (n as f64 * 0.0007).cos())
            .collect();
        // Turning the wide build on where the CPU lacks AVX2 would be
        // undefined behaviour, so this compares from the wide side.
        assert!(
            kernels::wide_available(),
            "this test compares the AVX2 kernels with the baseline: it needs an AVX2 CPU"
        );
        let mut plan = MfccPlan::new(44_100, &MfccParams::default()).unwrap();
        assert!(plan.wide);
        let wide = plan.compute(&y).unwrap();
        plan.wide = false;
        assert_eq!(plan.compute(&y).unwrap(), wide);
    }

    #[test]
    fn silence_is_the_floor_everywhere() {
        let out = mfcc(&vec![0.0; 10_000], 16_000, &MfccParams::default()).unwrap();
        // All-floor dB (-100) through the orthonormal DCT: only c0 is non-zero.
        assert!((out.data[0] - (-100.0 * 128f64.sqrt())).abs() < 1e-9);
        assert!(out.data[out.frames..].iter().all(|c| c.abs() < 1e-9));
    }
}
