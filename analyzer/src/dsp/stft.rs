//! Short-time power spectrum as `np.abs(librosa.stft(y))**2` with librosa's
//! defaults: periodic Hann window of `n_fft`, centred frames (the signal
//! padded with `n_fft / 2` zeros on both sides), hop `hop`.

use rustfft::{num_complex::Complex, FftPlanner};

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

/// Power spectrogram, `n_fft / 2 + 1` bins per frame, frame-major
/// (`out[frame][bin]`).
pub fn power_spectrogram(y: &[f64], n_fft: usize, hop: usize) -> Vec<Vec<f64>> {
    let pad = n_fft / 2;
    let window = periodic_hann(n_fft);
    let fft = FftPlanner::new().plan_fft_forward(n_fft);
    let frames = frame_count(y.len(), n_fft, hop);
    let mut buffer = vec![Complex::new(0.0, 0.0); n_fft];
    let mut scratch = vec![Complex::new(0.0, 0.0); fft.get_inplace_scratch_len()];
    (0..frames)
        .map(|frame| {
            let start = frame * hop;
            for (k, slot) in buffer.iter_mut().enumerate() {
                // Index into the zero-padded signal.
                let sample = (start + k)
                    .checked_sub(pad)
                    .and_then(|i| y.get(i))
                    .copied()
                    .unwrap_or(0.0);
                *slot = Complex::new(sample * window[k], 0.0);
            }
            fft.process_with_scratch(&mut buffer, &mut scratch);
            buffer[..=n_fft / 2].iter().map(|c| c.norm_sqr()).collect()
        })
        .collect()
}
