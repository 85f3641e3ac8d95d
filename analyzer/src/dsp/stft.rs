//! The short-time Fourier transform as `librosa.stft(y)` with librosa's
//! defaults: periodic Hann window of `n_fft`, centred frames (the signal
//! padded with `n_fft / 2` zeros on both sides), hop `hop`. The MFCC
//! kernels take the power `|X|²` from it frame by frame.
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn power(stft: &mut Stft, y: &[f64], frame: usize) -> Vec<f64> {
        stft.spectrum(y, frame)
            .iter()
            .map(|c| c.norm_sqr())
            .collect()
    }

    #[test]
    fn frames_at_the_edges_are_zero_padded_and_a_tone_peaks_at_its_bin() {
        let n_fft = 64;
        // A cosine exactly on bin 8.
        let y: Vec<f64> = (0..256)
            .map(|n| (std::f64::consts::TAU * 8.0 * n as f64 / n_fft as f64).cos())
            .collect();
        let mut stft = Stft::new(n_fft, 16);
        let frames = stft.frames(y.len());
        assert_eq!(frames, frame_count(256, n_fft, 16));
        let middle = power(&mut stft, &y, frames / 2);
        let peak = (0..middle.len()).max_by(|&a, &b| middle[a].total_cmp(&middle[b]));
        assert_eq!(peak, Some(8));
        // The first frame sees only the second half of its window.
        let half: f64 = power(&mut stft, &y, 0).iter().sum();
        let full: f64 = power(&mut stft, &y, 8).iter().sum();
        assert!(half < 0.75 * full && half > 0.25 * full, "{half} vs {full}");
    }

    #[test]
    fn a_signal_shorter_than_the_window_still_gives_a_frame() {
        let mut stft = Stft::new(2048, 512);
        assert_eq!(stft.frames(10), 1);
        assert_eq!(stft.bins(), 1025);
        assert!(power(&mut stft, &[1.0; 10], 0)[0] > 0.0);
    }
}
