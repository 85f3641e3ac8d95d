//! `pwf bench`: pwf against its baselines, measured in the same run.
//!
//! - [`fabric`]: publish paths against raw Zenoh, and the simulated rig at
//!   real time (losses, CPU, memory, analyzer latency);
//! - [`recorder`]: the recorder's write path against plain disk writes and
//!   the plain `mcap` crate, with and without views, by compression threads;
//! - [`mfcc`]: MFCC throughput against librosa, and the FFT floor;
//! - [`features`]: `pwf features` on a recording against reading and
//!   decompressing it;
//! - [`analyzer`]: the analyzer's latency from a trial's end to its
//!   features, on the simulated rig at real time and at full speed;
//! - [`embed`]: the embedding network's cost per overhead image;
//! - [`multihost`]: the real-time rig across network hosts, through zenohd
//!   with TLS and access control, against plain TCP;
//! - [`ros2`]: the ROS 2 bridge's throughput and added latency, against a
//!   plain subscriber of the robot's keys;
//! - [`world`]: the simulated world's render time per frame and chunk,
//!   against the JPEG encoding of the same frame and real time.
//!
//! The machine is shared and noisy: read the ratios, not the absolute times.

mod analyzer;
mod embed;
mod fabric;
mod features;
mod mfcc;
mod multihost;
mod recorder;
mod ros2;
mod world;

use std::path::Path;

use anyhow::{bail, Context, Result};

use crate::rig::RigReport;

/// Options of `pwf bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// What to measure: `fabric`, `recorder`, `mfcc`, `features`,
    /// `analyzer`, `embed`, `multihost`, `ros2` or `world`.
    pub what: String,
    /// Scale every message count by this factor (smaller is quicker, noisier).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Also run the simulated rig in real time (1 kHz arm, overhead RGB-D,
    /// side camera 30 fps 1280×720, two 48 kHz microphones, the analyzer)
    /// for about this many seconds, and report losses, CPU and analyzer
    /// latency; 0 skips it. For `multihost`, how long each of its two
    /// runs (plain TCP, TLS) lasts, at least 10 s; for `ros2`, how long
    /// each load runs at its real rate (5–120 s).
    #[arg(long, default_value_t = 60)]
    pub rig_seconds: u32,
    /// The Python with librosa (`pwf bench mfcc`) or the EfficientNet-Lite0
    /// weights package (`pwf bench embed`); by default
    /// `$PWF_VENV/bin/python`, else `~/.cache/pwf-venv/bin/python` (the
    /// venv `.ci/run` makes), else `python3`.
    #[arg(long)]
    pub python: Option<String>,
    /// The recording `pwf bench features` reads (by default it records a
    /// small simulated run first).
    #[arg(long, value_name = "FILE")]
    pub recording: Option<std::path::PathBuf>,
}

impl BenchArgs {
    /// The Python interpreter to run baselines with.
    pub fn python(&self) -> String {
        if let Some(python) = &self.python {
            return python.clone();
        }
        let venv = std::env::var("PWF_VENV")
            .map(std::path::PathBuf::from)
            .or_else(|_| {
                std::env::var("HOME").map(|h| std::path::Path::new(&h).join(".cache/pwf-venv"))
            });
        match venv {
            Ok(venv) if venv.join("bin/python").exists() => {
                venv.join("bin/python").display().to_string()
            }
            _ => "python3".into(),
        }
    }
}

/// Runs `pwf bench`.
pub async fn run(args: BenchArgs) -> Result<()> {
    match args.what.as_str() {
        "fabric" => fabric::run(&args).await,
        "recorder" => recorder::run(&args).await,
        "mfcc" => mfcc::run(&args),
        "features" => features::run(&args).await,
        "analyzer" => analyzer::run(&args).await,
        "embed" => embed::run(&args),
        "multihost" => multihost::run(&args).await,
        "ros2" => ros2::run(&args).await,
        "world" => world::run(&args),
        other => {
            bail!(
                "unknown benchmark {other:?}: try fabric, recorder, mfcc, features, analyzer, embed, multihost, ros2 or world"
            )
        }
    }
}

/// The `p` quantile (0–1) of ascending `sorted`, nearest rank.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// `work` on a rayon pool of its own, of `threads` threads: a measurement
/// on one core or on all, whatever the global pool is.
pub fn on_pool<R: Send>(threads: usize, work: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool starts")
        .install(work)
}

/// The median of `values`.
pub fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Runs the simulated rig (apple, slice 1, `trials` trials, side camera
/// 30 fps 1280×720) at `speed`, recording into `dir`.
pub async fn simulated_rig(dir: &Path, trials: u32, speed: &str) -> Result<RigReport> {
    use clap::Parser;
    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        up: crate::rig::UpArgs,
    }
    let out = dir.join(format!("rig-{speed}"));
    let up = Wrapper::try_parse_from([
        "rig-up",
        "--sim",
        "--foods",
        "apple",
        "--slices",
        "1",
        "--trials",
        &trials.to_string(),
        "--speed",
        speed,
        "--side-fps",
        "30",
        "--side-size",
        "1280x720",
        "--out",
        out.to_str().context("temp dir is not UTF-8")?,
    ])?
    .up;
    crate::rig::up_with_report(up).await
}
