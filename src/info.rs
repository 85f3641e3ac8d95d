//! `pwf info FILE`: what a recording holds.

use std::path::PathBuf;

use anyhow::Result;

/// Options of `pwf info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The recording.
    pub file: PathBuf,
}

/// Prints channels, counts, rates, duration, gaps and the recorder's counters.
pub fn run(args: &InfoArgs) -> Result<()> {
    let recording = pwf_recorder::read::summarize(&args.file)?;
    let channels = &recording.channels;
    let first = channels
        .values()
        .map(|c| c.first_capture_ns)
        .min()
        .unwrap_or(0);
    let last = channels
        .values()
        .map(|c| c.last_capture_ns)
        .max()
        .unwrap_or(0);
    println!("file:      {}", args.file.display());
    println!("messages:  {}", recording.messages);
    println!(
        "duration:  {:.3} s (capture time)",
        (last.saturating_sub(first)) as f64 * 1e-9
    );
    println!("channels:  {}", channels.len());
    println!();
    let topic_width = channels.keys().map(String::len).max().unwrap_or(0).max(5);
    let schema_width = channels
        .values()
        .map(|c| c.schema.len())
        .max()
        .unwrap_or(0)
        .max(6);
    println!(
        "{:<topic_width$} {:<schema_width$} {:>9} {:>11} {:>9} {:>10} {:>6}",
        "topic", "schema", "messages", "MB", "rate Hz", "duration s", "gaps"
    );
    for (topic, c) in channels {
        println!(
            "{:<topic_width$} {:<schema_width$} {:>9} {:>11.3} {:>9.2} {:>10.3} {:>6}",
            topic,
            c.schema,
            c.count,
            c.bytes as f64 / 1e6,
            c.rate_hz(),
            c.duration_s(),
            c.gaps()
        );
    }
    let stats = recording.stats();
    if !stats.is_empty() {
        println!();
        println!("recorder counters:");
        print!("{}", pwf_recorder::stats::table(&stats));
    }
    for (name, map) in &recording.metadata {
        if name.starts_with("pwf.run") || name.starts_with("pwf.recovered") {
            println!();
            println!("{name}:");
            for (k, v) in map {
                println!("  {k}: {v}");
            }
        }
    }
    Ok(())
}
