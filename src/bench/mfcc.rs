//! `pwf bench mfcc`: MFCC throughput on 60 s of 48 kHz audio, against
//! librosa in the same run and against the floor of the frames' FFTs.
//!
//! librosa runs in a Python subprocess with one thread, timed per call
//! after an untimed warm-up call (numba compilation excluded), on the same
//! samples as float64 (what pwf computes in) and float32 (what
//! `librosa.load` returns). pwf runs on this thread, one core: planning,
//! STFT, mel, dB and DCT — the whole `mfcc()` call. The floor is pwf's own
//! windowed real FFT of every frame and nothing else.
//!
//! A batch of clips then runs as `pwf features` runs its trials' windows:
//! on a rayon pool, one MFCC plan per thread, once on one thread and once
//! on every core, for the throughput ratio.

use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use pwf_analyzer::dsp::mfcc::{mfcc, MfccParams, MfccPlan};
use pwf_analyzer::dsp::stft::Stft;
use rayon::prelude::*;

use super::{median, on_pool, BenchArgs};

const SAMPLE_RATE_HZ: u32 = 48_000;
const SECONDS: usize = 60;
/// Timed runs per measurement; the median is reported.
const REPEATS: usize = 7;
const LIBROSA_TIMING: &str = include_str!("../../python/tests/bench_librosa_mfcc.py");

/// Sixty seconds of a contact-microphone-like signal: a chirp, a tone and
/// deterministic noise.
fn signal() -> Vec<f64> {
    let n = SAMPLE_RATE_HZ as usize * SECONDS;
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    (0..n)
        .map(|i| {
            let t = i as f64 / f64::from(SAMPLE_RATE_HZ);
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let chirp = (std::f64::consts::TAU * (200.0 + 60.0 * t) * t).sin();
            0.3 * chirp + 0.1 * (std::f64::consts::TAU * 440.0 * t).sin() + 0.05 * noise
        })
        .collect()
}

fn time_median(mut run: impl FnMut()) -> f64 {
    run();
    median(
        (0..REPEATS)
            .map(|_| {
                let start = Instant::now();
                run();
                start.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// librosa's median seconds per call, float64 and float32.
fn librosa_times(python: &str, y: &[f64]) -> Result<(f64, f64)> {
    let dir = std::env::temp_dir().join(format!("pwf-bench-mfcc-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let signal = dir.join("signal.f64");
    let script = dir.join("bench_librosa_mfcc.py");
    std::fs::write(
        &signal,
        y.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )?;
    std::fs::write(&script, LIBROSA_TIMING)?;
    let output = Command::new(python)
        .arg(&script)
        .arg(&signal)
        .arg(SAMPLE_RATE_HZ.to_string())
        .arg(REPEATS.to_string())
        .envs(
            [
                "OMP_NUM_THREADS",
                "OPENBLAS_NUM_THREADS",
                "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS",
            ]
            .map(|k| (k, "1")),
        )
        .output()
        .with_context(|| format!("running {python} (set --python to a Python with librosa)"))?;
    let _ = std::fs::remove_dir_all(&dir);
    if !output.status.success() {
        bail!(
            "librosa timing failed with {}: {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let times: serde_json::Value =
        serde_json::from_slice(&output.stdout).context("reading librosa's timings")?;
    let runs = |dtype: &str| -> Result<f64> {
        let runs: Vec<f64> = times[dtype]
            .as_array()
            .context("librosa timings lack a dtype")?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        if runs.is_empty() {
            bail!("librosa reported no {dtype} timings");
        }
        Ok(median(runs))
    };
    Ok((runs("float64")?, runs("float32")?))
}

/// Median seconds for the MFCC of every clip of `clips` on a pool of
/// `threads` threads, a plan per thread.
fn batch_seconds(clips: &[&[f64]], params: &MfccParams, threads: usize) -> f64 {
    on_pool(threads, || {
        time_median(|| {
            let all: Vec<_> = clips
                .par_iter()
                .map_init(
                    || MfccPlan::new(SAMPLE_RATE_HZ, params).expect("valid parameters"),
                    |plan, clip| plan.compute(clip).expect("finite samples"),
                )
                .collect();
            std::hint::black_box(all);
        })
    })
}

/// Runs `pwf bench mfcc` and prints its table.
pub fn run(args: &BenchArgs) -> Result<()> {
    let y = signal();
    let params = MfccParams::default();
    let (librosa64, librosa32) = librosa_times(&args.python(), &y)?;
    let ours = time_median(|| {
        let m = mfcc(&y, SAMPLE_RATE_HZ, &params).expect("valid parameters");
        std::hint::black_box(m);
    });
    let mut stft = Stft::new(params.n_fft, params.hop);
    let frames = stft.frames(y.len());
    let floor = time_median(|| {
        for frame in 0..frames {
            std::hint::black_box(stft.spectrum(&y, frame));
        }
    });
    let audio_s = SECONDS as f64;
    // Clips of 5 s, as a trial's windows are a few seconds each.
    let clips: Vec<&[f64]> = y.chunks(5 * SAMPLE_RATE_HZ as usize).collect();
    let cores = rayon::current_num_threads();
    let batch_one = batch_seconds(&clips, &params, 1);
    let batch_all = batch_seconds(&clips, &params, cores);
    println!(
        "pwf bench mfcc — {SECONDS} s of {} kHz audio ({frames} frames, n_fft {}, hop {}, {} mels, {} coefficients), one core, median of {REPEATS}",
        SAMPLE_RATE_HZ / 1000,
        params.n_fft,
        params.hop,
        params.n_mels,
        params.n_mfcc
    );
    println!();
    println!("| MFCC of 60 s | time | audio s per s | pwf speed-up |");
    println!("|---|---|---|---|");
    for (name, t) in [
        ("librosa 0.11, float64", librosa64),
        ("librosa 0.11, float32", librosa32),
    ] {
        println!(
            "| {name} | {:.1} ms | {:.0} | {:.1}× |",
            t * 1e3,
            audio_s / t,
            t / ours
        );
    }
    println!(
        "| pwf, float64 | {:.1} ms | {:.0} | 1.0× |",
        ours * 1e3,
        audio_s / ours
    );
    println!(
        "| FFT floor (window + real FFT of every frame) | {:.1} ms | {:.0} | pwf = {:.2}× the floor |",
        floor * 1e3,
        audio_s / floor,
        ours / floor
    );
    println!();
    println!(
        "| batch of {} clips of 5 s | time | audio s per s | all cores against one |",
        clips.len()
    );
    println!("|---|---|---|---|");
    println!(
        "| pwf, 1 thread | {:.1} ms | {:.0} | 1.00× |",
        batch_one * 1e3,
        audio_s / batch_one
    );
    println!(
        "| pwf, {cores} threads | {:.1} ms | {:.0} | {:.2}× |",
        batch_all * 1e3,
        audio_s / batch_all,
        batch_one / batch_all
    );
    println!();
    println!(
        "targets: one core within 1.5× of the FFT floor (now {:.2}×); a batch on {cores} cores at least 1.8× one core's throughput (now {:.2}×)",
        ours / floor,
        batch_one / batch_all
    );
    Ok(())
}
