//! `pwf info FILE`: what a recording holds.

use std::path::PathBuf;

use anyhow::Result;
use pwf_recorder::offsets::ClockOffsets;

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
    let (first, last) = recording.capture_span_ns();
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
    if !recording.views.is_empty() {
        println!();
        println!(
            "Foxglove views (protobuf, for viewing): {} channels, {} messages",
            recording.views.len(),
            recording.views.values().sum::<u64>()
        );
        for (topic, count) in &recording.views {
            println!("  {topic:<topic_width$} {count:>9}");
        }
    }
    let stats = recording.stats();
    if !stats.is_empty() {
        println!();
        println!("recorder counters:");
        print!("{}", pwf_recorder::stats::table(&stats));
    }
    if !recording.clock_offsets.is_empty() {
        println!();
        print!("{}", offsets_table(&recording.clock_offsets));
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

/// Per agent: how often its clock was measured, its offset (median and
/// range) and the median round trip, in ms.
fn offsets_table(offsets: &ClockOffsets) -> String {
    let ms = |ns: i64| ns as f64 * 1e-6;
    let median = |mut values: Vec<i64>| {
        values.sort_unstable();
        values[values.len() / 2]
    };
    let width = offsets
        .agents()
        .map(|(a, _)| a.len())
        .max()
        .unwrap_or(0)
        .max(5);
    let mut out =
        String::from("clock offsets (agent clock − recorder clock, by @time exchanges):\n");
    out.push_str(&format!(
        "{:<width$} {:>8} {:>12} {:>12} {:>12} {:>10}\n",
        "agent", "measured", "median ms", "min ms", "max ms", "rtt ms"
    ));
    for (agent, series) in offsets.agents() {
        let offset: Vec<i64> = series.iter().map(|m| m.offset_ns).collect();
        let rtt: Vec<i64> = series.iter().map(|m| m.rtt_ns).collect();
        out.push_str(&format!(
            "{:<width$} {:>8} {:>+12.3} {:>+12.3} {:>+12.3} {:>10.3}\n",
            agent,
            series.len(),
            ms(median(offset.clone())),
            ms(*offset
                .iter()
                .min()
                .expect("a measured agent has measurements")),
            ms(*offset
                .iter()
                .max()
                .expect("a measured agent has measurements")),
            ms(median(rtt)),
        ));
    }
    out
}
