//! Short-time power spectrum as `np.abs(librosa.stft(y))**2` with librosa's
//! defaults: periodic Hann window of `n_fft`, centred frames (the signal
//! padded with `n_fft / 2` zeros on both sides), hop `hop`.
//!
//! [`Stft`] is planned once and reused frame after frame: a real-input FFT
//! (`realfft`, half the work of a complex one) into buffers it owns.

use std::sync::Arc;

use realfft::{num_complex::Complex, RealFftPlanner, RealToComplex};

/// The periodic ("DFT-even") Hann window of `n` points, as
/// `scipy.signal.get_window("hann", n, fftbins=True)`.
pub fn periodic_hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos())
        .collect()
}

/// Number of centred frames librosa produces for `len` samples.
pub fn frame_count(len: usize, n_fft: usize, hop: usize) -> usize {
    1 + (len + 2 * (n_fft / 2) - n_fft) / hop
}

/// A planned short-time Fourier transform.
pub struct Stft {
    n_fft: usize,
    hop: usize,
    window: Vec<f64>,
    fft: Arc<dyn RealToComplex<f64>>,
    frame: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl Stft {
    /// Plans frames of `n_fft` samples every `hop` samples.
    pub fn new(n_fft: usize, hop: usize) -> Self {
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(n_fft);
        Self {
            n_fft,
            hop,
            window: periodic_hann(n_fft),
            frame: fft.make_input_vec(),
            spectrum: fft.make_output_vec(),
            scratch: fft.make_scratch_vec(),
            fft,
        }
    }

    /// Frequency bins per frame, `n_fft / 2 + 1`.
    pub fn bins(&self) -> usize {
        self.n_fft / 2 + 1
    }

    /// Frames of a signal of `len` samples.
    pub fn frames(&self, len: usize) -> usize {
        frame_count(len, self.n_fft, self.hop)
    }

    /// The complex spectrum of frame `index` of `y`, windowed and centred.
    pub fn spectrum(&mut self, y: &[f64], index: usize) -> &[Complex<f64>] {
        // Frame `index` covers y[start - pad .. start - pad + n_fft], zero
        // outside the signal.
        let pad = self.n_fft / 2;
        let first = (index * self.hop) as isize - pad as isize;
        let lo = (-first).clamp(0, self.n_fft as isize) as usize;
        let hi = (y.len() as isize - first).clamp(0, self.n_fft as isize) as usize;
        self.frame[..lo].fill(0.0);
        if hi > lo {
            let signal = &y[(first + lo as isize) as usize..(first + hi as isize) as usize];
            for ((slot, x), w) in self.frame[lo..hi]
                .iter_mut()
                .zip(signal)
                .zip(&self.window[lo..hi])
            {
                *slot = x * w;
            }
        }
        self.frame[hi.max(lo)..].fill(0.0);
        self.fft
            .process_with_scratch(&mut self.frame, &mut self.spectrum, &mut self.scratch)
            .expect("buffers are sized by the plan");
        &self.spectrum
    }

    /// The power spectrum `|X|²` of frame `index` of `y`, into `out`.
    pub fn power(&mut self, y: &[f64], index: usize, out: &mut [f64]) {
        for (p, c) in out.iter_mut().zip(self.spectrum(y, index)) {
            *p = c.norm_sqr();
        }
    }
}

/// Power spectrogram, `n_fft / 2 + 1` bins per frame, frame-major
/// (`out[frame][bin]`).
pub fn power_spectrogram(y: &[f64], n_fft: usize, hop: usize) -> Vec<Vec<f64>> {
    let mut stft = Stft::new(n_fft, hop);
    (0..stft.frames(y.len()))
        .map(|frame| {
            let mut out = vec![0.0; stft.bins()];
            stft.power(y, frame, &mut out);
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_at_the_edges_are_zero_padded_and_a_tone_peaks_at_its_bin() {
        let n_fft = 64;
        // A cosine exactly on bin 8.
        let y: Vec<f64> = (0..256)
            .map(|n| (std::f64::consts::TAU * 8.0 * n as f64 / n_fft as f64).cos())
            .collect();
        let power = power_spectrogram(&y, n_fft, 16);
        assert_eq!(power.len(), frame_count(256, n_fft, 16));
        let middle = &power[power.len() / 2];
        let peak = (0..middle.len()).max_by(|&a, &b| middle[a].total_cmp(&middle[b]));
        assert_eq!(peak, Some(8));
        // The first frame sees only the second half of its window.
        let mut stft = Stft::new(n_fft, 16);
        let half: f64 = stft.spectrum(&y, 0).iter().map(|c| c.norm_sqr()).sum();
        let full: f64 = stft.spectrum(&y, 8).iter().map(|c| c.norm_sqr()).sum();
        assert!(half < 0.75 * full && half > 0.25 * full, "{half} vs {full}");
    }

    #[test]
    fn a_signal_shorter_than_the_window_still_gives_a_frame() {
        let mut stft = Stft::new(2048, 512);
        assert_eq!(stft.frames(10), 1);
        let mut out = vec![0.0; stft.bins()];
        stft.power(&[1.0; 10], 0, &mut out);
        assert!(out[0] > 0.0);
    }
}
