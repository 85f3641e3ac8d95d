//! What `rig up` measured, and the verdict it prints: complete, or what
//! was lost.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Result};
use pwf_protocol::keys::RigName;
use pwf_recorder::read::Summary;
use pwf_recorder::stats::Stats;

use super::losses::{Losses, Published};

/// What a finished `rig up` measured.
#[derive(Debug, Clone)]
pub struct RigReport {
    /// Wall time of the protocol, s.
    pub protocol_s: f64,
    /// How long after the protocol the recorder held every sample, s: its
    /// lag behind the rig.
    pub catch_up_s: f64,
    /// Rig-clock time covered, s.
    pub rig_time_s: f64,
    /// CPU time per process over the run, s.
    pub cpu_s: BTreeMap<String, f64>,
    /// Peak memory per process over the run, MiB.
    pub peak_rss_mib: BTreeMap<String, f64>,
    /// The recording's loss counters.
    pub stats: pwf_recorder::stats::Stats,
    /// Per trial, ms from the `TrialEnd` event to the analyzer's features
    /// for it, both as this process received them.
    pub analyzer_latency_ms: Vec<f64>,
}
/// Prints that the run is complete, naming what lossy streams dropped, or
/// fails if it lost what must not be lost; `held` says where the samples
/// are ("in the recording").
pub fn judge(losses: &Losses, held: &str) -> Result<()> {
    if !losses.lost.is_empty() {
        bail!("the recording is incomplete: {}", losses.lost.join("; "));
    }
    let mut line = if losses.dropped.is_empty() {
        format!("complete: every published sample is {held}")
    } else {
        format!(
            "complete: every lossless sample is {held}; streamed frames dropped under load (lossy streams, by design): {}",
            losses.dropped.join("; ")
        )
    };
    if !losses.refused.is_empty() {
        line += &format!(
            "; refused, as no valid sample (not the rig's data): {}",
            losses.refused.join("; ")
        );
    }
    if !losses.conflicts.is_empty() {
        line += &format!(
            "; conflicts, two live publishers on one key (each counted apart): {}",
            losses.conflicts.join("; ")
        );
    }
    println!("{line}");
    Ok(())
}

/// What the local processes used over the protocol's `protocol_s`.
pub struct Usage {
    /// Wall time of the protocol, s.
    pub protocol_s: f64,
    /// CPU time per process, s.
    pub cpu_s: BTreeMap<String, f64>,
    /// Peak memory per process, MiB.
    pub peak_rss_mib: BTreeMap<String, f64>,
}

impl Usage {
    /// `name 1.2 s (40%), …`: CPU time and share of one core.
    fn cpu_line(&self) -> String {
        let shares: Vec<String> = self
            .cpu_s
            .iter()
            .map(|(name, s)| {
                let share = 100.0 * s / self.protocol_s.max(1e-9);
                format!("{name} {s:.1} s ({share:.0}%)")
            })
            .collect();
        shares.join(", ")
    }

    /// `name 120, …`: peak memory, MiB.
    fn memory_line(&self) -> String {
        let peaks: Vec<String> = self
            .peak_rss_mib
            .iter()
            .map(|(name, mib)| format!("{name} {mib:.0}"))
            .collect();
        peaks.join(", ")
    }
}

/// Prints the report of a run whose recorder is on another host: what the
/// drain saw it receive of what the agents published, and the verdict.
pub fn remote(
    usage: &Usage,
    catch_up_s: f64,
    published: &BTreeMap<String, Published>,
    received: &Stats,
) -> Result<()> {
    println!(
        "protocol done in {:.1} s; the recorder is on another host, and held every sample {catch_up_s:.1} s later",
        usage.protocol_s
    );
    let width = published.keys().map(String::len).max().unwrap_or(0).max(6);
    println!(
        "{:<width$} {:>10} {:>10}",
        "stream", "published", "recorded"
    );
    for (key, p) in published {
        let got = received.get(key).map_or(0, |s| p.held(s).received);
        println!("{key:<width$} {:>10} {got:>10}", p.count);
    }
    println!(
        "CPU here (share of one core over the run): {}",
        usage.cpu_line()
    );
    println!("peak memory here (MiB): {}", usage.memory_line());
    judge(
        &Losses::of(published, received),
        "held by the recorder on another host",
    )
}

/// Prints the report of a run recorded here, from the finished file's
/// summary; returns the rig time it covers, s.
pub fn local(
    usage: &Usage,
    catch_up_s: f64,
    rig: &RigName,
    recording: &Path,
    file: &Summary,
    stats: &Stats,
) -> Result<f64> {
    println!(
        "protocol done in {:.1} s; the recorder held every sample {catch_up_s:.1} s later; wrote {} ({} messages, {:.1} MB)",
        usage.protocol_s,
        recording.display(),
        file.messages,
        std::fs::metadata(recording)?.len() as f64 / 1e6
    );
    print!("{}", pwf_recorder::stats::table(stats));
    // The conductor's events are on the rig clock, whatever clock the
    // free-running agents (a device, a program of the user's) stamp with.
    let (first_ns, last_ns) = file.channels.get(&rig.events_key()).map_or_else(
        || file.capture_span_ns(),
        |events| (events.first_capture_ns, events.last_capture_ns),
    );
    let rig_time_s = (last_ns - first_ns) as f64 * 1e-9;
    println!(
        "rig time {rig_time_s:.1} s; CPU (share of one core over the run): {}",
        usage.cpu_line()
    );
    println!("peak memory (MiB): {}", usage.memory_line());
    Ok(rig_time_s)
}
