//! `pwf bench recorder`: the recorder's write path against its baselines,
//! on a simulated rig's recording (arm at 1 kHz, two 48 kHz microphones,
//! overhead RGB-D, side camera 30 fps 1280×720), in one run, alternating:
//!
//! - plain sequential writes of the same payload bytes (the disk's floor);
//! - the plain `mcap` crate writing them with the recorder's chunking and
//!   zstd (the format's floor);
//! - the recorder's write path ([`pwf_recorder::write_path::write_all`]:
//!   decode, account per publisher and build views on one thread, write on
//!   another) without views, with 0 (inline), 1, 2 and N compression
//!   threads;
//! - the same with the Foxglove views, with `--fsync flush`, and at zstd's
//!   default level (3) rather than the recorder's (1).
//!
//! Each row reports throughput of payload bytes, its ratio to both
//! baselines, the file size, and the peak memory it took on top of the
//! loaded recording (the process's peak resident set is reset before each
//! run through `/proc/self/clear_refs`).

use std::io::Write;
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use pwf_recorder::intake::{Intake, IntakeLimits};
use pwf_recorder::sink::{self, ChunkCompression, Fsync, McapSink, SinkOptions};
use pwf_recorder::write_path::{self, Received};

use super::{median, simulated_rig, BenchArgs};

/// Runs of each row; the median time is reported.
const REPEATS: usize = 3;

/// One way of writing the recording.
#[derive(Clone, Copy)]
enum Way {
    PlainWrites,
    PlainMcap,
    Recorder {
        threads: u32,
        views: bool,
        fsync: Fsync,
        level: u32,
    },
}

impl Way {
    fn label(self) -> String {
        match self {
            Way::PlainWrites => "plain sequential writes (baseline)".into(),
            Way::PlainMcap => format!(
                "plain mcap crate, zstd level {} (baseline)",
                sink::DEFAULT_COMPRESSION_LEVEL
            ),
            Way::Recorder {
                threads,
                views,
                fsync,
                level,
            } => format!(
                "recorder, {}, {} compression thread{}{}{}",
                if views { "views" } else { "--no-foxglove" },
                threads,
                if threads == 1 { "" } else { "s" },
                if fsync == Fsync::EveryFlush {
                    ", --fsync flush"
                } else {
                    ""
                },
                if level == sink::DEFAULT_COMPRESSION_LEVEL {
                    String::new()
                } else {
                    format!(", --compression-level {level}")
                }
            ),
        }
    }

    /// Writes `samples` to `path` this way; the recorder takes them from
    /// `queued`, where they wait as Zenoh would have left them.
    fn write(self, path: &Path, samples: &[Received], queued: Intake<Received>) -> Result<()> {
        match self {
            Way::PlainWrites => {
                let mut out =
                    std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(path)?);
                for s in samples {
                    out.write_all(&s.payload)?;
                }
                out.flush()?;
            }
            Way::PlainMcap => {
                let file = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(path)?);
                let mut writer = mcap::WriteOptions::new()
                    .compression(Some(mcap::Compression::Zstd))
                    .compression_level(sink::DEFAULT_COMPRESSION_LEVEL)
                    .chunk_size(Some(4 * 1024 * 1024))
                    .compression_threads(sink::default_compression_threads())
                    .create(file)?;
                let mut channels = std::collections::HashMap::new();
                for s in samples {
                    let channel = match channels.get(&s.key) {
                        Some(&id) => id,
                        None => {
                            let schema = writer.add_schema(&s.encoding, "jsonschema", b"{}")?;
                            let id =
                                writer.add_channel(schema, &s.key, "cbor", &Default::default())?;
                            channels.insert(s.key.clone(), id);
                            id
                        }
                    };
                    let header = mcap::records::MessageHeader {
                        channel_id: channel,
                        sequence: 0,
                        log_time: s.log_time_ns as u64,
                        publish_time: s.log_time_ns as u64,
                    };
                    writer.write_to_known_channel(&header, &s.payload)?;
                }
                writer.finish()?;
            }
            Way::Recorder {
                threads,
                views,
                fsync,
                level,
            } => {
                let options = SinkOptions {
                    compression_threads: threads,
                    compression_level: level,
                    fsync,
                    ..SinkOptions::new(ChunkCompression::Zstd)
                };
                let mut sink = McapSink::create(path, options)?;
                let stats = Mutex::default();
                write_path::write_all(
                    &mut sink,
                    &queued,
                    &stats,
                    &write_path::ManifestSchemas::default(),
                    views,
                    writing_stage(),
                    |sink| sink.tick(|| stats.lock().expect("stats").clone()),
                )?;
                let stats = stats.into_inner().expect("stats");
                sink.finish(&stats)?;
            }
        }
        Ok(())
    }
}

/// The recorder's writing stage at its default `--queue-mb`.
fn writing_stage() -> IntakeLimits {
    write_path::split_limits(IntakeLimits {
        max_bytes: 256 << 20,
        max_delay: Duration::from_secs(1),
    })
    .1
}

/// A closed intake holding a copy of every sample, for the writer to drain.
fn queued(samples: &[Received]) -> Intake<Received> {
    let intake = Intake::new(IntakeLimits {
        max_bytes: usize::MAX,
        max_delay: Duration::MAX,
    });
    for s in samples {
        intake.push(s.clone(), s.payload.len(), true);
    }
    intake.close();
    intake
}

/// Resets this process's peak resident set to what it holds now.
fn reset_peak_memory() -> Result<()> {
    std::fs::write("/proc/self/clear_refs", "5").context("resetting the peak memory (clear_refs)")
}

/// The resident set now and its peak since the last reset, MiB.
fn memory_mib() -> Result<(f64, f64)> {
    let status = std::fs::read_to_string("/proc/self/status")?;
    let field = |name: &str| -> Result<f64> {
        let line = status
            .lines()
            .find(|l| l.starts_with(name))
            .with_context(|| format!("no {name} in /proc/self/status"))?;
        let kib: f64 = line
            .split_whitespace()
            .nth(1)
            .context("no value")?
            .parse()?;
        Ok(kib / 1024.0)
    };
    Ok((field("VmRSS:")?, field("VmHWM:")?))
}

/// What one row measured: median time, file size, most memory added.
struct Row {
    seconds: f64,
    file_bytes: u64,
    peak_extra_mib: f64,
}

fn measure(way: Way, path: &Path, samples: &[Received]) -> Result<Row> {
    let (mut times, mut peak_extra, mut file_bytes) = (Vec::new(), 0.0f64, 0);
    for _ in 0..REPEATS {
        let _ = std::fs::remove_file(path);
        let queued = queued(samples);
        reset_peak_memory()?;
        let (before, _) = memory_mib()?;
        let started = Instant::now();
        way.write(path, samples, queued)?;
        times.push(started.elapsed().as_secs_f64());
        let (_, peak) = memory_mib()?;
        peak_extra = peak_extra.max(peak - before);
        file_bytes = std::fs::metadata(path)?.len();
    }
    let _ = std::fs::remove_file(path);
    Ok(Row {
        seconds: median(times),
        file_bytes,
        peak_extra_mib: peak_extra,
    })
}

/// Runs `pwf bench recorder` and prints its table.
pub async fn run(args: &BenchArgs) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("pwf-bench-recorder-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let trials = (2.0 * args.scale).ceil().max(1.0) as u32;
    simulated_rig(&dir, trials, "max").await?;
    let mut samples = Vec::new();
    pwf_recorder::read::for_each_message(&dir.join("rig-max/lab1.mcap"), |m| {
        samples.push(Received {
            key: m.topic,
            publisher: "bench".into(),
            encoding: format!("{};{}", pwf_protocol::codec::ENCODING, m.schema),
            payload: m.data,
            log_time_ns: m.log_time_ns as i64,
        })
    })?;
    let bytes: u64 = samples.iter().map(|s| s.payload.len() as u64).sum();
    let n = sink::default_compression_threads();
    let recorder = |threads, views, fsync, level| Way::Recorder {
        threads,
        views,
        fsync,
        level,
    };
    let level = sink::DEFAULT_COMPRESSION_LEVEL;
    let mut ways = vec![Way::PlainWrites, Way::PlainMcap];
    let mut threads = vec![0, 1, 2];
    if n > 2 {
        threads.push(n);
    }
    ways.extend(
        threads
            .iter()
            .map(|&t| recorder(t, false, Fsync::Never, level)),
    );
    ways.push(recorder(n, true, Fsync::Never, level));
    ways.push(recorder(n, true, Fsync::EveryFlush, level));
    // zstd's own default level, for the choice of the recorder's.
    ways.push(recorder(n, true, Fsync::Never, 0));

    let path = dir.join("bench.mcap");
    let mut rows = Vec::new();
    for way in &ways {
        rows.push((way.label(), measure(*way, &path, &samples)?));
    }
    println!(
        "Recorder write path: a simulated rig's recording ({} samples, {:.1} MB of payload) written again, median of {REPEATS}; {n} cores.",
        samples.len(),
        bytes as f64 / 1e6
    );
    println!(
        "| way | MB/s of payload | time s | file MB | × plain writes | × plain mcap | peak memory over the loaded data, MiB |"
    );
    println!("|---|---|---|---|---|---|---|");
    let (writes_s, mcap_s) = (rows[0].1.seconds, rows[1].1.seconds);
    for (label, row) in &rows {
        println!(
            "| {label} | {:.0} | {:.2} | {:.1} | {:.2}× | {:.2}× | {:.0} |",
            bytes as f64 / 1e6 / row.seconds,
            row.seconds,
            row.file_bytes as f64 / 1e6,
            row.seconds / writes_s,
            row.seconds / mcap_s,
            row.peak_extra_mib
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
