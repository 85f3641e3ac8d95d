//! MFCCs agree with `librosa.feature.mfcc(y=y, sr=sr)` (default parameters)
//! within 1e-3 on float64 signals generated here: four sample rates, lengths
//! from shorter than n_fft to a minute, silence, clipping and noise.

mod common;

use std::process::Command;

use pwf_analyzer::dsp::mfcc::{mfcc, MfccParams};

/// Deterministic noise in [-1, 1).
fn noise(n: usize, seed: u64) -> Vec<f64> {
    let mut state = seed;
    (0..n).map(|_| 2.0 * common::uniform(&mut state)).collect()
}

fn tone(n: usize, sr: u32, hz: f64, amplitude: f64) -> Vec<f64> {
    (0..n)
        .map(|i| amplitude * (std::f64::consts::TAU * hz * i as f64 / f64::from(sr)).sin())
        .collect()
}

fn chirp(n: usize, sr: u32) -> Vec<f64> {
    let duration = n as f64 / f64::from(sr);
    (0..n)
        .map(|i| {
            let t = i as f64 / f64::from(sr);
            let f = 100.0 + (f64::from(sr) / 2.5 - 100.0) * t / duration;
            0.5 * (std::f64::consts::PI * f * t).sin()
        })
        .collect()
}

#[test]
fn mfcc_matches_librosa_within_1e_3_on_float64_signals() {
    let dir = common::scratch("librosa");
    let mut cases: Vec<(String, u32, Vec<f64>)> = Vec::new();
    for sr in [16_000u32, 22_050, 44_100, 48_000] {
        cases.push((format!("tone-{sr}"), sr, tone(sr as usize, sr, 440.0, 0.5)));
        cases.push((format!("chirp-{sr}"), sr, chirp(sr as usize * 2, sr)));
        cases.push((format!("short-{sr}"), sr, noise(1000, u64::from(sr))));
    }
    cases.push(("silence".into(), 22_050, vec![0.0; 22_050]));
    cases.push((
        "clipped".into(),
        44_100,
        tone(44_100, 44_100, 220.0, 3.0)
            .iter()
            .map(|x| x.clamp(-1.0, 1.0))
            .collect(),
    ));
    cases.push(("noise".into(), 48_000, noise(48_000, 7)));
    cases.push(("minute".into(), 48_000, {
        let mut y = tone(48_000 * 60, 48_000, 523.25, 0.3);
        for (a, b) in y.iter_mut().zip(noise(48_000 * 60, 3)) {
            *a += 0.05 * b;
        }
        y
    }));
    let manifest: Vec<serde_json::Value> = cases
        .iter()
        .map(|(name, sr, y)| {
            let signal = dir.join(format!("{name}.f64"));
            std::fs::write(&signal, y.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
            serde_json::json!({"name": name, "sr": sr, "signal": signal, "out": dir.join(format!("{name}.mfcc.f64"))})
        })
        .collect();
    let manifest_path = dir.join("manifest.json");
    std::fs::write(&manifest_path, serde_json::to_string(&manifest).unwrap()).unwrap();
    let output = Command::new(common::python_with("librosa"))
        .arg(common::script("librosa_mfcc.py"))
        .arg(&manifest_path)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "librosa failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let done: Vec<serde_json::Value> = serde_json::from_slice(&output.stdout).unwrap();

    let mut worst = 0.0f64;
    for ((name, sr, y), case) in cases.iter().zip(&done) {
        let ours = mfcc(y, *sr, &MfccParams::default()).unwrap();
        let shape: Vec<usize> = serde_json::from_value(case["shape"].clone()).unwrap();
        assert_eq!(shape, vec![ours.n_mfcc, ours.frames], "{name}: shape");
        let bytes = std::fs::read(case["out"].as_str().unwrap()).unwrap();
        let reference: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let diff = ours
            .data
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff <= 1e-3, "{name}: max |ours - librosa| = {diff}");
        worst = worst.max(diff);
    }
    println!(
        "worst max abs difference over {} signals: {worst:e}",
        cases.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
