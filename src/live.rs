//! Looking at a live rig: `pwf ls`, `pwf tap` and `pwf clock`; and
//! stopping it: `pwf stop`.

use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use pwf_agent::connect::ConnectArgs;
use pwf_protocol::codec::{self, Decoded};
use pwf_protocol::keys::AgentName;
use pwf_protocol::messages::AgentInfo;

/// Options of `pwf ls`.
#[derive(Debug, clap::Args)]
pub struct LsArgs {
    #[command(flatten)]
    connect: ConnectArgs,
}

/// Options of `pwf tap`.
#[derive(Debug, clap::Args)]
pub struct TapArgs {
    /// Key expression to tap, e.g. `pwf/lab1/arm/state` or `pwf/lab1/**`.
    key_expr: String,
    /// Stop after this many samples.
    #[arg(long)]
    count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long)]
    duration_s: Option<f64>,
    /// Print only the per-stream statistics, once a second.
    #[arg(long)]
    stats_only: bool,
    #[command(flatten)]
    connect: ConnectArgs,
}

/// Options of `pwf clock`.
#[derive(Debug, clap::Args)]
pub struct ClockArgs {
    /// NTP-style exchanges per agent; the shortest round trip is kept.
    #[arg(long, default_value_t = pwf_agent::clock::EXCHANGES)]
    exchanges: u32,
    #[command(flatten)]
    connect: ConnectArgs,
}

/// Options of `pwf stop`.
#[derive(Debug, clap::Args)]
pub struct StopArgs {
    /// Release the stop instead: the agents take goals again.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    connect: ConnectArgs,
}

/// Emergency stop: every agent of the rig halts its motion and takes no
/// goal until `pwf stop --resume`. Prints who answered and how soon; fails
/// unless every live agent answered within the stated time.
pub async fn stop(args: StopArgs) -> Result<()> {
    use pwf_protocol::messages::{Command, STOP_ANSWER_WITHIN_MS};
    let session = open(&args.connect).await?;
    let (command, done) = if args.resume {
        (Command::Resume, "resumed")
    } else {
        (Command::Stop, "halted")
    };
    // Late answers are still heard, and reported late.
    let wait = Duration::from_millis(4 * STOP_ANSWER_WITHIN_MS);
    let report = pwf_agent::tell_every_agent(&session, &args.connect.rig, &command, wait).await?;
    for (name, after) in &report.halted {
        println!("{name:<16} {done} in {:.1} ms", after.as_secs_f64() * 1e3);
    }
    for (name, why) in &report.refused {
        println!("{name:<16} refused: {why}");
    }
    for name in &report.silent {
        println!("{name:<16} did not answer");
    }
    if !report.all_halted_in_time() {
        anyhow::bail!(
            "not every agent of rig {} answered {command:?} within {STOP_ANSWER_WITHIN_MS} ms",
            args.connect.rig
        );
    }
    Ok(())
}

async fn open(connect: &ConnectArgs) -> Result<zenoh::Session> {
    zenoh::open(connect.zenoh_config()?)
        .await
        .map_err(|e| anyhow!("opening Zenoh session: {e}"))
}

/// How long `pwf ls` waits for the agents' manifests: one wait for all of
/// them, so agents that cannot answer (a host cut off, whose token the
/// router has not dropped yet) cost it once, not once each.
const MANIFEST_WAIT: Duration = Duration::from_secs(3);

/// Every live agent's manifest that arrives within [`MANIFEST_WAIT`], by
/// agent name: one query to all of them.
async fn manifests(session: &zenoh::Session, rig: &str) -> Result<BTreeMap<String, AgentInfo>> {
    let replies = session
        .get(format!("pwf/{rig}/*/@info"))
        .target(zenoh::query::QueryTarget::All)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(MANIFEST_WAIT)
        .await
        .map_err(|e| anyhow!("querying the agents' @info: {e}"))?;
    let mut found = BTreeMap::new();
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        let name = sample
            .key_expr()
            .as_str()
            .split('/')
            .nth(2)
            .unwrap_or_default();
        if let Ok(info) = codec::decode::<AgentInfo>(&sample.payload().to_bytes()) {
            found.insert(name.to_owned(), info.body);
        }
    }
    Ok(found)
}

/// Lists live agents (liveliness tokens) with their manifests.
pub async fn ls(args: LsArgs) -> Result<()> {
    let session = open(&args.connect).await?;
    let rig = &args.connect.rig;
    let names = pwf_agent::live_agents(&session, rig).await?;
    if names.is_empty() {
        println!("no live agents on rig {rig}");
    }
    let mut infos = manifests(&session, rig.as_str()).await?;
    for name in names {
        let info = infos.remove(name.as_str());
        match info {
            Some(i) => {
                println!(
                    "{} ({} {}) on {} pid {}",
                    i.name, i.kind, i.backend, i.host, i.pid
                );
                if !i.calibration.is_empty() {
                    let entries: Vec<String> = i
                        .calibration
                        .iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect();
                    println!("    {}", entries.join("  "));
                }
                for s in i.streams {
                    println!(
                        "    {:<36} {:<18} {:>8.1} Hz  {:>9} published{}",
                        s.key,
                        s.schema,
                        s.rate_hz,
                        s.published,
                        if s.lossless { "" } else { "  (may drop)" }
                    );
                }
                for input in i.inputs {
                    println!(
                        "    from {:<31} {:<18} {:>9} received  {} missed  {} malformed",
                        input.source, input.kind, input.received, input.missed, input.malformed
                    );
                    for (what, text) in [("last error", &input.last_error), ("note", &input.note)] {
                        if let Some(text) = text {
                            println!("        {what}: {text}");
                        }
                    }
                }
            }
            None => println!("{name} (no @info)"),
        }
    }
    session
        .close()
        .await
        .map_err(|e| anyhow!("closing session: {e}"))
}

/// Measures every live agent's clock against this machine's and prints
/// the offsets; an agent that does not answer `@time` is reported, and
/// makes the command fail once the others are printed.
pub async fn clock(args: ClockArgs) -> Result<()> {
    let session = open(&args.connect).await?;
    let rig = &args.connect.rig;
    let names = pwf_agent::live_agents(&session, rig).await?;
    if names.is_empty() {
        println!("no live agents on rig {rig}");
    }
    let width = names.iter().map(String::len).max().unwrap_or(0).max(5);
    println!(
        "{:<width$} {:>14} {:>12}   (agent clock − this machine's, best of {})",
        "agent", "offset ms", "rtt ms", args.exchanges
    );
    let mut silent = Vec::new();
    for name in &names {
        let agent = AgentName::lookup(name)?;
        match pwf_agent::clock::measure(&session, rig, &agent, args.exchanges).await {
            Ok(offset) => println!(
                "{name:<width$} {:>+14.3} {:>12.3}",
                offset.offset_ns as f64 * 1e-6,
                offset.rtt_ns as f64 * 1e-6
            ),
            Err(e) => {
                println!("{name:<width$} {e:#}");
                silent.push(name.clone());
            }
        }
    }
    session
        .close()
        .await
        .map_err(|e| anyhow!("closing session: {e}"))?;
    if !silent.is_empty() {
        anyhow::bail!("no clock reading from {}", silent.join(", "));
    }
    Ok(())
}

#[derive(Default)]
struct TapStream {
    count: u64,
    window_count: u64,
    next_seq: Option<u64>,
    gaps: u64,
    malformed: u64,
}

/// Prints decoded samples live, and per-stream rate and gap counts.
pub async fn tap(args: TapArgs) -> Result<()> {
    let session = open(&args.connect).await?;
    let subscriber = session
        .declare_subscriber(&args.key_expr)
        .await
        .map_err(|e| anyhow!("subscribing to {}: {e}", args.key_expr))?;
    let mut streams: BTreeMap<String, TapStream> = BTreeMap::new();
    // Buffered: a tap must drain its subscriber faster than the rig publishes.
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let started = Instant::now();
    let mut window = Instant::now();
    let mut total = 0u64;
    let deadline = args
        .duration_s
        .map(|s| started + Duration::from_secs_f64(s));
    // Ctrl-C (or SIGTERM) ends the tap like --count does: totals still print.
    let shutdown = pwf_agent::runtime::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let timeout = tokio::time::sleep(Duration::from_millis(200));
        tokio::select! {
            _ = &mut shutdown => break,
            sample = subscriber.recv_async() => {
                let sample = sample.map_err(|e| anyhow!("subscriber closed: {e}"))?;
                let key = sample.key_expr().as_str().to_owned();
                let encoding = sample.encoding().to_string();
                let schema = codec::schema_of_encoding(&encoding).unwrap_or_default().to_owned();
                let stream = streams.entry(key.clone()).or_default();
                let payload = sample.payload().to_bytes();
                match codec::decode_any(&schema, &payload) {
                    Ok(decoded) => {
                        stream.count += 1;
                        stream.window_count += 1;
                        if let Some(expected) = stream.next_seq {
                            stream.gaps += decoded.seq().saturating_sub(expected);
                        }
                        stream.next_seq = Some(decoded.seq() + 1);
                        if !args.stats_only {
                            let summary = match &decoded {
                                Decoded::Known(sample) => sample.summary(),
                                Decoded::Opaque(_) => format!("{schema}, {} bytes", payload.len()),
                            };
                            writeln!(out, "{key} #{} t={} {summary}", decoded.seq(), decoded.t_ns())?;
                        }
                    }
                    Err(e) => {
                        stream.malformed += 1;
                        writeln!(out, "{key} malformed: {e}")?;
                    }
                }
                total += 1;
            }
            _ = timeout => {}
        }
        if window.elapsed() >= Duration::from_secs(1) {
            let secs = window.elapsed().as_secs_f64();
            for (key, s) in streams.iter_mut() {
                writeln!(
                    out,
                    "[stats] {key}: {:.1} Hz, {} samples, {} gaps, {} malformed",
                    s.window_count as f64 / secs,
                    s.count,
                    s.gaps,
                    s.malformed
                )?;
                s.window_count = 0;
            }
            out.flush()?;
            window = Instant::now();
        }
        if args.count.is_some_and(|n| total >= n) || deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
    }
    for (key, s) in &streams {
        writeln!(
            out,
            "[total] {key}: {} samples, {} gaps, {} malformed",
            s.count, s.gaps, s.malformed
        )?;
    }
    out.flush()?;
    session
        .close()
        .await
        .map_err(|e| anyhow!("closing session: {e}"))
}
