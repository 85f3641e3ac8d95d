//! What the Foxglove views cost the recorder: a simulated rig's recording
//! (arm at 1 kHz, two microphones, overhead RGB-D, side camera 30 fps
//! 1280×720) written again three ways in one run, alternating:
//!
//! - the plain `mcap` crate writing the CBOR payloads (the baseline);
//! - pwf's `McapSink` as `pwf record --no-foxglove` writes;
//! - `McapSink` with the views, as `pwf record` writes by default.
//!
//! Reported: write time and file size of each, and the views' ratios.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use pwf_protocol::codec::AnySample;
use pwf_recorder::read::Message;
use pwf_recorder::sink::{ChunkCompression, McapSink, SinkOptions};

use super::median;

/// One way of writing, timed, with the file it wrote.
fn timed(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<(Duration, u64)> {
    let started = Instant::now();
    write(path)?;
    Ok((started.elapsed(), std::fs::metadata(path)?.len()))
}

/// The payloads as the plain `mcap` crate writes them: a channel per
/// topic, the same chunking and compression as the recorder's.
fn plain(path: &Path, messages: &[Message]) -> Result<()> {
    let file = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(path)?);
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4 * 1024 * 1024))
        .create(file)?;
    let mut channels = std::collections::HashMap::new();
    for m in messages {
        let channel = match channels.get(&m.topic) {
            Some(&id) => id,
            None => {
                let schema = writer.add_schema(&m.schema, "jsonschema", b"{}")?;
                let id = writer.add_channel(schema, &m.topic, "cbor", &Default::default())?;
                channels.insert(m.topic.clone(), id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: m.sequence,
            log_time: m.log_time_ns,
            publish_time: m.publish_time_ns,
        };
        writer.write_to_known_channel(&header, &m.data)?;
    }
    writer.finish()?;
    Ok(())
}

/// The messages as the recorder writes them, with or without the views.
fn recorder(path: &Path, messages: &[(Message, AnySample)], views: bool) -> Result<()> {
    let options = SinkOptions::new(ChunkCompression::Zstd);
    let mut sink = McapSink::create(path, options)?;
    let stats = Default::default();
    for (m, sample) in messages {
        sink.write_sample(
            &m.topic,
            "bench",
            &m.schema,
            sample,
            &m.data,
            m.log_time_ns as i64,
            views,
        )?;
        sink.tick(&stats)?;
    }
    sink.finish(&stats)?;
    Ok(())
}

/// Prints the table for the recording `source`, `repeats` alternating runs.
pub fn run(dir: &Path, source: &Path, repeats: usize) -> Result<()> {
    let mut messages = Vec::new();
    pwf_recorder::read::for_each_message(source, |m| messages.push(m))?;
    let decoded: Vec<(Message, AnySample)> = messages
        .iter()
        .filter_map(|m| Some((m.clone(), AnySample::decode(&m.schema, &m.data).ok()?)))
        .collect();
    let out = dir.join("views.mcap");
    let mut runs: [Vec<(Duration, u64)>; 3] = Default::default();
    for _ in 0..repeats {
        runs[0].push(timed(&out, |p| plain(p, &messages))?);
        runs[1].push(timed(&out, |p| recorder(p, &decoded, false))?);
        runs[2].push(timed(&out, |p| recorder(p, &decoded, true))?);
    }
    let [plain, bare, views] = runs.map(|r| {
        let time = median(r.iter().map(|(t, _)| t.as_secs_f64()).collect());
        (time, r[0].1 as f64)
    });
    // The rig's span, from the sensors' capture times (on the rig clock;
    // manifests and clock offsets carry wall-clock times).
    let duration_s = {
        let sensed = decoded.iter().filter(|(_, s)| {
            matches!(
                s,
                AnySample::ArmState(_) | AnySample::Image(_) | AnySample::AudioChunk(_)
            )
        });
        let times: Vec<i64> = sensed.map(|(_, s)| s.t_ns()).collect();
        let (first, last) = (times.iter().min(), times.iter().max());
        first.zip(last).map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9)
    };
    println!(
        "Foxglove views: a {duration_s:.1} s simulated rig recording ({} samples) written again, median of {repeats}.",
        messages.len()
    );
    println!("| recorder write | time s | file MB | time / plain | size / plain |");
    println!("|---|---|---|---|---|");
    for (label, (time, bytes)) in [
        ("plain mcap crate (baseline)", plain),
        ("pwf record --no-foxglove", bare),
        ("pwf record (views)", views),
    ] {
        println!(
            "| {label} | {time:.2} | {:.1} | {:.2}× | {:.2}× |",
            bytes / 1e6,
            time / plain.0,
            bytes / plain.1
        );
    }
    println!(
        "| views / --no-foxglove | | | {:.2}× | {:.2}× |",
        views.0 / bare.0,
        views.1 / bare.1
    );
    let _ = std::fs::remove_file(&out);
    Ok(())
}
