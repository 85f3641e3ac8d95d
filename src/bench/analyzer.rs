//! `pwf bench analyzer`: how long after a trial's `TrialEnd` event its
//! features are out, as the rig's own router sees both, on the simulated
//! rig at real time (the condition of a real rig) and at `--speed max`
//! (every process competing for the two cores).
//!
//! The baseline is the work alone: the same recording run through
//! `pwf features`' pipeline (read and decode every source sample, compute
//! every trial), per trial. Live latency beyond it is waiting and transport.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use pwf_analyzer::features::FeatureConfig;
use pwf_analyzer::offline::Offline;
use pwf_analyzer::sources::SourceArgs;

use super::{simulated_rig, BenchArgs};

/// Seconds per trial to compute a recording's features offline.
fn offline_seconds_per_trial(recording: &Path) -> Result<f64> {
    let sources = SourceArgs {
        arm: "arm".into(),
        mics: "mic-board,mic-hand".into(),
        cut_mics: "mic-board,mic-knife,mic-tongs".into(),
    }
    .sources()?;
    let started = Instant::now();
    let mut offline = Offline::new(sources, FeatureConfig::default());
    pwf_recorder::read::for_each_message(recording, |m| {
        offline.message(&m.topic, &m.publisher, &m.schema, &m.data)
    })?;
    let trials = offline.finish().len().max(1);
    Ok(started.elapsed().as_secs_f64() / trials as f64)
}

/// Runs `pwf bench analyzer` and prints its table.
pub async fn run(args: &BenchArgs) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("pwf-bench-analyzer-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let real_time_trials = args.rig_seconds.div_ceil(10).max(1);
    let mut rows = Vec::new();
    for (label, trials, speed) in [
        ("real time", real_time_trials, "1"),
        ("--speed max", real_time_trials * 3, "max"),
    ] {
        let report = simulated_rig(&dir, trials, speed).await?;
        let baseline = offline_seconds_per_trial(&dir.join(format!("rig-{speed}/lab1.mcap")))?;
        rows.push((label, report.analyzer_latency_ms, baseline));
        println!();
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!("| simulated rig | TrialEnd → features, live | offline read + decode + compute per trial | target |");
    println!("|---|---|---|---|");
    for (label, latency, baseline) in rows {
        let line = crate::rig::latency_line(&latency).unwrap_or_else(|| "no trials".into());
        println!(
            "| {label} | {line} | {:.1} ms | p99 < 50 ms |",
            baseline * 1e3
        );
    }
    Ok(())
}
