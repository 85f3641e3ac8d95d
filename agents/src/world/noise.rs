//! Deterministic noise addressed by a counter instead of drawn from a
//! stream: `gaussian(seed, stream, n)` is the same number whatever order or
//! chunking the samples are generated in, which is what keeps a simulated
//! run identical at any clock speed.

/// splitmix64: a fast, well-mixed 64-bit hash of one word.
pub fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Hashes a seed, a stream id and a counter into one well-mixed word.
pub fn hash3(seed: u64, stream: u64, n: u64) -> u64 {
    mix(mix(mix(seed) ^ stream) ^ n)
}

/// Hashes a string (a trial id, a stream name) into a stream id.
pub fn hash_str(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}

/// A uniform number in [0, 1).
pub fn uniform(seed: u64, stream: u64, n: u64) -> f64 {
    (hash3(seed, stream, n) >> 11) as f64 / (1u64 << 53) as f64
}

/// A standard normal number (Box–Muller on two counter-addressed uniforms).
pub fn gaussian(seed: u64, stream: u64, n: u64) -> f64 {
    let u1 = uniform(seed, stream, 2 * n).max(1e-300);
    let u2 = uniform(seed, stream, 2 * n + 1);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Cheap zero-mean noise of unit variance (sum of three uniforms, scaled):
/// for per-pixel sensor noise, where Box–Muller's `ln` and `cos` cost more
/// than the rendering itself.
pub fn dither(seed: u64, stream: u64, n: u64) -> f64 {
    let h = hash3(seed, stream, n);
    let third = |shift: u32| ((h >> shift) & 0x1f_ffff) as f64 / (1u64 << 21) as f64;
    (third(0) + third(21) + third(42) - 1.5) * 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_depends_only_on_its_address() {
        assert_eq!(gaussian(1, 2, 3), gaussian(1, 2, 3));
        assert_ne!(gaussian(1, 2, 3), gaussian(1, 2, 4));
        assert_ne!(gaussian(1, 2, 3), gaussian(2, 2, 3));
    }

    #[test]
    fn gaussian_noise_has_unit_variance() {
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|i| gaussian(7, 0, i)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
    }
}
