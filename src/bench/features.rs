//! `pwf bench features`: `pwf features` on a recording, against the floor
//! of any reader of it in the same run: reading the file, and reading it
//! with every chunk decompressed (zstd) and its records walked, but no
//! message decoded. Each is timed on every core and on one (the floor's
//! pool held to one thread, `pwf features` to one core by `taskset`);
//! `pwf features` runs as users run it, a child process writing its files
//! into a temporary directory.
//!
//! Without `--recording` it first records a small simulated run (8
//! trials), which shows the ratios but not a full set's scale.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::{on_pool, BenchArgs};

/// Seconds `work` took.
fn timed(work: impl FnOnce() -> Result<()>) -> Result<f64> {
    let start = Instant::now();
    work()?;
    Ok(start.elapsed().as_secs_f64())
}

/// Reads the whole file in large reads, decompressing nothing.
fn read_only(path: &Path) -> Result<()> {
    let mut file =
        std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut buffer = vec![0u8; 8 << 20];
    while file.read(&mut buffer)? > 0 {}
    Ok(())
}

/// Every chunk read and decompressed, its records walked, nothing decoded.
fn decompress_only(path: &Path) -> Result<()> {
    Ok(pwf_recorder::chunks::map_messages(
        path,
        |_| None::<()>,
        |_| {},
        |()| {},
    )?)
}

/// `pwf features` as a child process, on every core or held to one
/// (`taskset`, so that its reader and its threads share that core).
fn features(path: &Path, out: &Path, one_core: bool) -> Result<()> {
    let _ = std::fs::remove_dir_all(out);
    let pwf = std::env::current_exe()?;
    let mut command = if one_core {
        let mut taskset = Command::new("taskset");
        taskset.arg("--cpu-list").arg("0").arg(pwf);
        taskset
    } else {
        Command::new(pwf)
    };
    command
        .arg("features")
        .arg(path)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null());
    let status = command
        .status()
        .context("running pwf features (taskset, of util-linux, holds it to one core)")?;
    if !status.success() {
        bail!("pwf features on {} failed with {status}", path.display());
    }
    Ok(())
}

/// The recording to measure: `--recording`, or a small simulated run.
async fn recording(args: &BenchArgs, scratch: &Path) -> Result<PathBuf> {
    if let Some(path) = &args.recording {
        if !path.is_file() {
            bail!("--recording {}: no such file", path.display());
        }
        return Ok(path.clone());
    }
    super::simulated_rig(scratch, 8, "max").await?;
    Ok(scratch.join("rig-max/lab1.mcap"))
}

/// Runs `pwf bench features` and prints its table.
pub async fn run(args: &BenchArgs) -> Result<()> {
    let scratch = std::env::temp_dir().join(format!("pwf-bench-features-{}", std::process::id()));
    std::fs::create_dir_all(&scratch)?;
    let path = recording(args, &scratch).await?;
    let out = scratch.join("features");
    let bytes = std::fs::metadata(&path)?.len();
    let cores = rayon::current_num_threads();
    // Once untimed, so that every row below reads from the page cache alike.
    read_only(&path)?;
    let read = timed(|| read_only(&path))?;
    let floor_all = on_pool(cores, || timed(|| decompress_only(&path)))?;
    let floor_one = on_pool(1, || timed(|| decompress_only(&path)))?;
    let ours_all = timed(|| features(&path, &out, false))?;
    let ours_one = timed(|| features(&path, &out, true))?;
    let _ = std::fs::remove_dir_all(&scratch);
    let gib = bytes as f64 / f64::from(1 << 30);
    println!(
        "pwf bench features — {} ({gib:.2} GiB), {cores} cores",
        path.display()
    );
    println!();
    println!("| work | time | GiB/s | against the floor on {cores} cores |");
    println!("|---|---|---|---|");
    let row = |name: &str, t: f64| {
        println!(
            "| {name} | {t:.1} s | {:.2} | {:.2}× |",
            gib / t,
            t / floor_all
        );
    };
    row("read the file, nothing decompressed", read);
    row(
        &format!("floor: read and decompress every chunk, {cores} cores"),
        floor_all,
    );
    row("floor: read and decompress every chunk, 1 core", floor_one);
    row(&format!("pwf features, {cores} cores"), ours_all);
    row("pwf features, 1 core", ours_one);
    println!();
    println!(
        "target: pwf features within 2× of the floor (now {:.2}× the floor on {cores} cores, {:.2}× on 1); {:.2}× faster on {cores} cores than on 1",
        ours_all / floor_all,
        ours_all / floor_one,
        ours_one / ours_all
    );
    Ok(())
}
