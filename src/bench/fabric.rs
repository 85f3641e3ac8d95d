//! `pwf bench fabric`: pwf's publish path against its baselines, measured
//! in one run on this machine.
//!
//! - throughput through a loopback zenohd: pwf streams (CBOR envelope,
//!   advanced publisher with history and miss detection, reliable + Block)
//!   against raw Zenoh puts of the same payload bytes, with the ratio;
//! - one-way 64 B latency (p50, p99) for both, paced so queues stay empty;
//! - the simulated rig at real time: losses, CPU, memory, the recorder's lag.
//!
//! The recorder's write path has a benchmark of its own: `pwf bench
//! recorder` ([`super::recorder`]).
//!
//! The machine is shared and noisy: read the ratios, not the absolute times.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};

use super::{percentile, simulated_rig, BenchArgs};
use pwf_agent::connect::ConnectArgs;
use pwf_agent::runtime::{Agent, StreamSpec};
use pwf_protocol::codec;
use pwf_protocol::messages::{Image, ImageEncoding};
use pwf_protocol::Sample;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

/// A loopback zenohd, stopped when dropped.
pub(super) struct Router {
    child: Child,
    /// Where it listens.
    pub(super) endpoint: String,
}

impl Drop for Router {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts zenohd on a free loopback port, scouting off.
pub(super) fn start_zenohd() -> Result<Router> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let child = Command::new("zenohd")
        .args([
            "--no-multicast-scouting",
            &format!("--cfg=listen/endpoints:[\"tcp/127.0.0.1:{port}\"]"),
        ])
        .arg("--cfg=scouting/gossip/enabled:false")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context(
            "starting zenohd (is it on PATH? cargo install zenohd --version 1.10.2 --locked)",
        )?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        if Instant::now() > deadline {
            bail!("zenohd did not listen on 127.0.0.1:{port}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(Router {
        child,
        endpoint: format!("tcp/127.0.0.1:{port}"),
    })
}

fn client(endpoint: &str) -> ConnectArgs {
    ConnectArgs::client_of("bench".parse().expect("valid rig"), endpoint)
}

/// A client session of the router at `endpoint`.
pub(super) async fn open(endpoint: &str) -> Result<zenoh::Session> {
    zenoh::open(client(endpoint).zenoh_config()?)
        .await
        .map_err(|e| anyhow!("{e}"))
}

/// Messages per second and bytes per second over a run.
#[derive(Debug, Clone, Copy)]
struct Rate {
    msgs_s: f64,
    bytes_s: f64,
}

fn rate(count: u64, bytes: u64, elapsed: Duration) -> Rate {
    let s = elapsed.as_secs_f64().max(1e-9);
    Rate {
        msgs_s: count as f64 / s,
        bytes_s: bytes as f64 / s,
    }
}

/// A subscriber that counts arrivals and remembers when the n-th came.
struct Counter {
    count: Arc<AtomicU64>,
}

impl Counter {
    async fn wait_for(&self, n: u64) -> Result<()> {
        let deadline = Instant::now() + Duration::from_secs(120);
        while self.count.load(Ordering::Relaxed) < n {
            if Instant::now() > deadline {
                bail!(
                    "only {} of {n} messages arrived",
                    self.count.load(Ordering::Relaxed)
                );
            }
            tokio::time::sleep(Duration::from_micros(200)).await;
        }
        Ok(())
    }
}

/// How a throughput run publishes and subscribes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    /// Raw bytes on a plain publisher, plain subscriber: the baseline.
    Raw,
    /// pwf's CBOR envelope on a plain publisher, plain subscriber: what the
    /// envelope alone costs.
    Envelope,
    /// An agent stream (envelope + advanced publisher with history and miss
    /// detection), plain subscriber.
    Stream,
    /// An agent stream read by the recorder's advanced subscriber.
    StreamRecovered,
}

fn blob(size: usize) -> Image {
    Image {
        width: 0,
        height: 0,
        encoding: ImageEncoding::Rgb8,
        frame_id: String::new(),
        data: vec![0xa5; size],
    }
}

/// Publishes `n` payloads of `size` bytes along `path`; the rate at which
/// they all arrive.
async fn throughput(endpoint: &str, path: Route, size: usize, n: u64) -> Result<Rate> {
    let subscriber_session = open(endpoint).await?;
    let count = Arc::new(AtomicU64::new(0));
    let seen = count.clone();
    let count_it = move |_: zenoh::sample::Sample| {
        seen.fetch_add(1, Ordering::Relaxed);
    };
    let key = "pwf/bench/bench-pub/blob";
    if path == Route::StreamRecovered {
        subscriber_session
            .declare_subscriber(key)
            .history(HistoryConfig::default().detect_late_publishers())
            .recovery(RecoveryConfig::default().heartbeat())
            .subscriber_detection()
            .callback(count_it)
            .background()
            .await
    } else {
        subscriber_session
            .declare_subscriber(key)
            .callback(count_it)
            .background()
            .await
    }
    .map_err(|e| anyhow!("{e}"))?;
    let body = blob(size);
    let elapsed = if matches!(path, Route::Stream | Route::StreamRecovered) {
        let agent = Agent::start(&client(endpoint), "bench-pub", "bench", "bench").await?;
        let spec = StreamSpec {
            rate_hz: 0.0,
            units: "bytes",
            lossless: true,
        };
        let stream = agent.stream::<Image>("blob", spec).await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let started = Instant::now();
        for i in 0..n {
            stream.publish(i as i64, &body).await?;
        }
        Counter { count }.wait_for(n).await?;
        let elapsed = started.elapsed();
        agent.close().await?;
        elapsed
    } else {
        let session = open(endpoint).await?;
        let publisher = session
            .declare_publisher(key)
            .encoding(pwf_agent::runtime::encoding_of::<Image>())
            .reliability(Reliability::Reliable)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow!("{e}"))?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let raw = zenoh::bytes::ZBytes::from(vec![0xa5u8; size]);
        let started = Instant::now();
        for i in 0..n {
            let payload = match path {
                Route::Raw => raw.clone(),
                _ => codec::encode_with_capacity(
                    &Sample {
                        seq: i,
                        t_ns: i as i64,
                        body: &body,
                    },
                    size + 128,
                )
                .into(),
            };
            publisher.put(payload).await.map_err(|e| anyhow!("{e}"))?;
        }
        Counter { count }.wait_for(n).await?;
        let elapsed = started.elapsed();
        session.close().await.map_err(|e| anyhow!("{e}"))?;
        elapsed
    };
    subscriber_session
        .close()
        .await
        .map_err(|e| anyhow!("{e}"))?;
    Ok(rate(n, n * size as u64, elapsed))
}

/// One-way latency of 64 B messages at 1 kHz: (p50, p99) in µs.
async fn latency(endpoint: &str, pwf_path: bool, n: usize) -> Result<(f64, f64)> {
    let origin = Instant::now();
    let latencies = Arc::new(Mutex::new(Vec::with_capacity(n)));
    let sink = latencies.clone();
    let subscriber_session = open(endpoint).await?;
    let key = if pwf_path {
        "pwf/bench/latency/ping"
    } else {
        "bench/latency"
    };
    let on_sample = move |sample: zenoh::sample::Sample| {
        let bytes = sample.payload().to_bytes();
        let sent_ns = if pwf_path {
            codec::decode::<Image>(&bytes).map(|s| s.t_ns).unwrap_or(0)
        } else {
            i64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"))
        };
        let now_ns = origin.elapsed().as_nanos() as i64;
        sink.lock()
            .expect("lock")
            .push((now_ns - sent_ns) as f64 / 1e3);
    };
    if pwf_path {
        subscriber_session
            .declare_subscriber(key)
            .history(HistoryConfig::default().detect_late_publishers())
            .recovery(RecoveryConfig::default().heartbeat())
            .callback(on_sample)
            .background()
            .await
    } else {
        subscriber_session
            .declare_subscriber(key)
            .callback(on_sample)
            .background()
            .await
    }
    .map_err(|e| anyhow!("{e}"))?;
    let mut ticker = tokio::time::interval(Duration::from_millis(1));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    if pwf_path {
        let agent = Agent::start(&client(endpoint), "latency", "bench", "bench").await?;
        let stream = agent
            .stream::<Image>(
                "ping",
                StreamSpec {
                    rate_hz: 1000.0,
                    units: "bytes",
                    lossless: true,
                },
            )
            .await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        // 64 B on the wire: the envelope and an empty-ish body.
        let body = blob(
            64usize.saturating_sub(
                codec::encode(&Sample {
                    seq: 0,
                    t_ns: 0,
                    body: blob(0),
                })
                .len(),
            ),
        );
        for _ in 0..n {
            ticker.tick().await;
            stream
                .publish(origin.elapsed().as_nanos() as i64, &body)
                .await?;
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        agent.close().await?;
    } else {
        let session = open(endpoint).await?;
        let publisher = session
            .declare_publisher(key)
            .reliability(Reliability::Reliable)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow!("{e}"))?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        for _ in 0..n {
            ticker.tick().await;
            let mut payload = vec![0u8; 64];
            payload[..8].copy_from_slice(&(origin.elapsed().as_nanos() as i64).to_le_bytes());
            publisher.put(payload).await.map_err(|e| anyhow!("{e}"))?;
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        session.close().await.map_err(|e| anyhow!("{e}"))?;
    }
    subscriber_session
        .close()
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let mut values = latencies.lock().expect("lock").clone();
    if values.len() < n * 9 / 10 {
        bail!("only {} of {n} latency probes arrived", values.len());
    }
    values.sort_by(f64::total_cmp);
    Ok((percentile(&values, 0.5), percentile(&values, 0.99)))
}

const REPEATS: usize = 5;

fn median(mut rates: Vec<Rate>) -> Rate {
    rates.sort_by(|a, b| a.msgs_s.total_cmp(&b.msgs_s));
    rates[rates.len() / 2]
}

fn human_rate(r: Rate) -> String {
    format!("{:.0} msg/s, {:.1} MB/s", r.msgs_s, r.bytes_s / 1e6)
}

/// Runs `pwf bench fabric`.
pub async fn run(args: &BenchArgs) -> Result<()> {
    let scaled = |n: u64| ((n as f64 * args.scale) as u64).max(10);
    let router = start_zenohd()?;
    println!(
        "pwf bench fabric — through zenohd on {}, {} cores",
        router.endpoint,
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!();
    println!("Median of {REPEATS} alternating runs; every path is reliable with congestion control Block.");
    println!(
        "envelope = pwf's CBOR Sample on a plain publisher; stream = an agent stream (envelope +"
    );
    println!("zenoh-ext advanced publisher: history, miss detection, HLC timestamp); both read by a plain");
    println!("subscriber, like the raw baseline. recovered = a stream read by the recorder's advanced subscriber.");
    println!();
    println!(
        "| payload | raw zenoh | envelope | stream | stream / raw | recovered | recovered / raw |"
    );
    println!("|---|---|---|---|---|---|---|");
    let paths = [
        Route::Raw,
        Route::Envelope,
        Route::Stream,
        Route::StreamRecovered,
    ];
    for (size, n) in [
        (64usize, scaled(200_000)),
        (4096, scaled(100_000)),
        (1 << 20, scaled(1_000)),
    ] {
        let mut runs: Vec<Vec<Rate>> = vec![Vec::new(); paths.len()];
        for _ in 0..REPEATS {
            for (path, results) in paths.iter().zip(runs.iter_mut()) {
                results.push(throughput(&router.endpoint, *path, size, n).await?);
            }
        }
        let [raw, envelope, stream, recovered] = [0, 1, 2, 3].map(|i| median(runs[i].clone()));
        let label = match size {
            64 => "64 B".to_owned(),
            4096 => "4 KiB".to_owned(),
            _ => "1 MiB".to_owned(),
        };
        println!(
            "| {label} ×{n} | {} | {} | {} | {:.2}× | {} | {:.2}× |",
            human_rate(raw),
            human_rate(envelope),
            human_rate(stream),
            stream.msgs_s / raw.msgs_s,
            human_rate(recovered),
            recovered.msgs_s / raw.msgs_s
        );
    }
    println!();
    let probes = scaled(5_000) as usize;
    let (raw50, raw99) = latency(&router.endpoint, false, probes).await?;
    let (pwf50, pwf99) = latency(&router.endpoint, true, probes).await?;
    println!("| 64 B one-way latency at 1 kHz ({probes} probes) | p50 µs | p99 µs |");
    println!("|---|---|---|");
    println!("| raw zenoh | {raw50:.0} | {raw99:.0} |");
    println!("| pwf stream | {pwf50:.0} | {pwf99:.0} |");
    println!();
    let dir = std::env::temp_dir().join(format!("pwf-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    if args.rig_seconds > 0 {
        real_time_rig(&dir, args.rig_seconds).await?;
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The simulated rig at `--speed 1`: zero missed samples, recorder CPU,
/// analyzer latency.
async fn real_time_rig(dir: &Path, seconds: u32) -> Result<()> {
    // A trial takes about 10 s of rig time.
    let trials = seconds.div_ceil(10).max(1);
    println!();
    let report = simulated_rig(dir, trials, "1").await?;
    let missed: u64 = report.stats.values().map(|s| s.missed + s.malformed).sum();
    let recorder = report.cpu_s.get("recorder").copied().unwrap_or(f64::NAN) / report.protocol_s;
    println!();
    println!("| simulated rig at real time | value | target |");
    println!("|---|---|---|");
    println!(
        "| rig time / wall time | {:.1} s / {:.1} s | 1.0 |",
        report.rig_time_s, report.protocol_s
    );
    println!("| missed + malformed samples | {missed} | 0 |");
    println!(
        "| recorder CPU | {:.0}% of a core | < 50% |",
        100.0 * recorder
    );
    println!(
        "| recorder lag at the end | {:.1} s | < 2 s |",
        report.catch_up_s
    );
    if let Some(mib) = report.peak_rss_mib.get("recorder") {
        println!("| recorder peak memory | {mib:.0} MiB | < 1024 MiB |");
    }
    if let Some(line) = crate::rig::latency_line(&report.analyzer_latency_ms) {
        println!("| analyzer {line} | | p99 < 50 ms |");
    }
    for (name, cpu) in report
        .cpu_s
        .iter()
        .filter(|(name, _)| name.as_str() != "recorder")
    {
        println!(
            "| {name} CPU | {:.0}% of a core | |",
            100.0 * cpu / report.protocol_s
        );
    }
    Ok(())
}
