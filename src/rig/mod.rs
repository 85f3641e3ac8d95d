//! `pwf rig up`: a rig's agents, one process each, on this machine.
//!
//! With `--sim` (and no rig file) it is the whole simulated rig on one
//! host: it opens its own Zenoh router on `127.0.0.1` — no zenohd needed —
//! or joins one given by `--connect`, and spawns the recorder, the arm, the
//! overhead and side cameras, the two contact microphones, the analyzer and
//! the conductor. With `--rig-file FILE --host NAME` it starts the agents the
//! [rig file](file) places on that host, as clients of the rig's router.
//!
//! A host with the conductor runs the protocol: when the conductor is done,
//! it waits until the recorder (here or on another host) has received every
//! sample each of the rig's agents reports having published, stops its own
//! agents (a local recorder finishes the MCAP) and prints a summary. While
//! the protocol runs, [watch] shows its progress and the recorder's losses.
//! A host without one runs its agents until SIGINT or SIGTERM, as a service
//! would.

mod drain;
mod file;
mod latency;
mod losses;
mod output;
mod report;
mod simulated;
mod supervisor;
mod watch;

pub use file::{AgentDef, Kind, Plan, Rig};
pub use latency::latency_line;
pub use report::RigReport;
pub use supervisor::{process_cpu_seconds, process_peak_rss_mib};

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use pwf_agent::connect::{ConnectArgs, Mode};
use pwf_agents::conductor::ProtocolArgs;
use pwf_agents::sim::SimArgs;
use pwf_protocol::keys::RigName;

use drain::settle;
use latency::AnalyzerLatency;
use losses::Losses;
use report::{judge, Usage};
use simulated::{simulated_rig, LOCAL_HOST};
use supervisor::{
    await_alive, cpu_seconds, exited, failure, free_local_port, spawn, stop, stop_all,
};
use watch::RunWatch;

/// Options of `pwf rig up`.
#[derive(Debug, clap::Args)]
pub struct UpArgs {
    /// Run the simulated rig (the only rig this build can start by itself).
    #[arg(long)]
    pub sim: bool,
    #[command(flatten)]
    pub protocol: ProtocolArgs,
    #[command(flatten)]
    pub world: SimArgs,
    /// Directory for the recording and the agents' logs.
    #[arg(long, default_value = "recordings")]
    pub out: PathBuf,
    /// Rig name.
    #[arg(long, default_value = "lab1", value_parser = |s: &str| RigName::new(s).map_err(|e| e.to_string()))]
    pub rig: RigName,
    /// Join this router (e.g. a zenohd) instead of opening one on 127.0.0.1.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Side camera rate, frames per second.
    #[arg(long, default_value_t = 15)]
    pub side_fps: u32,
    /// Side camera resolution, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    pub side_size: String,
    /// A PCA model (from `pwf features`) for the analyzer to project
    /// `A_play` with.
    #[arg(long, value_name = "FILE")]
    pub pca: Option<PathBuf>,
    /// A PCA model (from `pwf features` on a cutting run) for the analyzer
    /// to project `A_cut` with.
    #[arg(long, value_name = "FILE")]
    pub cut_pca: Option<PathBuf>,
    /// Trained models (from `pwf eval`) for the analyzer to embed every
    /// overhead image with and predict each trial's food, hardness and
    /// juiciness.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// A rig file (see `deploy/`): start the agents it puts on `--host`.
    #[arg(long, value_name = "FILE", conflicts_with_all = [
        "sim", "connect", "foods", "slices", "trials", "cooked", "cutting", "speed", "seed", "epoch_ns",
        "side_fps", "side_size", "pca", "cut_pca", "models",
    ])]
    pub rig_file: Option<PathBuf>,
    /// The rig file's host to start (default: this machine's host name).
    #[arg(long, value_name = "NAME", requires = "rig_file")]
    pub host: Option<String>,
}

/// Options of `pwf rig check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The rig file.
    #[arg(long, value_name = "FILE")]
    pub rig_file: PathBuf,
    /// The host whose agents to show (default: this machine's host name).
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
}

/// Checks a rig file and prints the command line of every agent `host`
/// would start, without starting any.
pub fn check(args: &CheckArgs) -> Result<()> {
    let rig = Rig::load(&args.rig_file)?;
    let host = args
        .host
        .clone()
        .unwrap_or_else(pwf_agent::runtime::host_name);
    let plan = rig.plan(&host)?;
    rig.protocol()?;
    println!("host {host} of rig {} starts:", plan.rig);
    for agent in &plan.local {
        println!("  {}", agent.shown());
    }
    Ok(())
}

/// Runs `pwf rig up` and prints its summary.
pub async fn up(args: UpArgs) -> Result<()> {
    let Some(path) = &args.rig_file else {
        return up_with_report(args).await.map(|_| ());
    };
    let rig = Rig::load(path)?;
    let host = args
        .host
        .clone()
        .unwrap_or_else(pwf_agent::runtime::host_name);
    let plan = rig.plan(&host)?;
    let logs = logs_dir(&args.out)?;
    if plan.local(Kind::Conductor).is_none() {
        return serve(&plan, &host, &logs).await;
    }
    let hub = ConnectArgs {
        config: plan.conductor_config.clone(),
        ..ConnectArgs::client_of(rig.name.clone(), "tcp/127.0.0.1:0")
    };
    let hub = ConnectArgs {
        connect: rig.connect.clone(),
        ..hub
    };
    let session = zenoh::open(hub.zenoh_config()?).await.map_err(|e| {
        anyhow!(
            "joining rig {} at {}: {e}",
            rig.name,
            rig.connect.join(", ")
        )
    })?;
    let trials = rig.protocol()?.trials()?.len();
    println!(
        "host {host} of rig {}: {} trials through {}",
        rig.name,
        trials,
        rig.connect.join(", ")
    );
    run_protocol(&session, &plan, rig.protocol()?.trials()?.len(), &logs)
        .await
        .map(|_| ())
}

fn logs_dir(out: &Path) -> Result<PathBuf> {
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    Ok(logs)
}

/// Runs `pwf rig up --sim`, prints its summary and returns what it measured.
pub async fn up_with_report(args: UpArgs) -> Result<RigReport> {
    if !args.sim {
        bail!("only the simulated rig can be started here: add --sim (or give --rig-file)");
    }
    let trials = args.protocol.trials()?.len();
    let logs = logs_dir(&args.out)?;
    let recording = args.out.join(format!("{}.mcap", args.rig));

    // The hub every process connects to: ours, or the router given.
    let endpoint = match &args.connect {
        Some(endpoint) => endpoint.clone(),
        None => format!("tcp/127.0.0.1:{}", free_local_port()?),
    };
    let hub = ConnectArgs {
        mode: Some(if args.connect.is_some() {
            Mode::Client
        } else {
            Mode::Router
        }),
        connect: args.connect.iter().cloned().collect(),
        listen: if args.connect.is_some() {
            Vec::new()
        } else {
            vec![endpoint.clone()]
        },
        ..ConnectArgs::client_of(args.rig.clone(), &endpoint)
    };
    let session = zenoh::open(hub.zenoh_config()?)
        .await
        .map_err(|e| anyhow!("opening the rig's Zenoh endpoint {endpoint}: {e}"))?;
    let plan = simulated_rig(&args, &endpoint, &recording)?.plan(LOCAL_HOST)?;
    println!(
        "rig {} up on {endpoint}: {trials} trials at speed {}",
        args.rig, args.protocol.speed
    );
    run_protocol(&session, &plan, args.protocol.trials()?.len(), &logs).await
}

/// Runs a host's agents that have no conductor until SIGINT or SIGTERM, or
/// until one of them exits, which is an error.
async fn serve(plan: &Plan, host: &str, logs: &Path) -> Result<()> {
    refuse_existing_recording(plan)?;
    let mut agents = plan
        .local
        .iter()
        .map(|p| spawn(p, logs))
        .collect::<Result<Vec<_>>>()?;
    let names: Vec<&str> = plan.local.iter().map(|p| p.name.as_str()).collect();
    println!(
        "host {host} of rig {}: running {} (logs in {}); stop with SIGINT or SIGTERM",
        plan.rig,
        names.join(", "),
        logs.display()
    );
    let shutdown = pwf_agent::runtime::shutdown_signal();
    tokio::pin!(shutdown);
    let outcome = loop {
        tokio::select! {
            _ = &mut shutdown => break Ok(()),
            _ = tokio::time::sleep(Duration::from_millis(250)) => {
                if let Some(message) = exited(agents.iter_mut())? {
                    break Err(anyhow!(message));
                }
            }
        }
    };
    stop_all(agents).await;
    outcome
}

/// Starts a host's agents, runs the protocol (its conductor is local),
/// waits until the recorder holds every sample the rig's agents published,
/// stops the local agents and reports. With a local recorder the report
/// reads the finished file.
async fn run_protocol(
    session: &zenoh::Session,
    plan: &Plan,
    trials: usize,
    logs: &Path,
) -> Result<RigReport> {
    refuse_existing_recording(plan)?;
    let started = Instant::now();
    // Watching before the conductor starts: its first trial is shown.
    let mut watch = RunWatch::start(session, &plan.rig, trials, plan.recorder.as_deref()).await?;
    let mut look = tokio::time::interval(Duration::from_secs(1));
    let mut recorder = None;
    let mut agents = Vec::new();
    let mut conductor = None;
    let mut latency = None;
    for planned in &plan.local {
        if planned.kind == Kind::Conductor {
            // Watch before the first trial can end.
            latency = Some(AnalyzerLatency::watch(session, &plan.rig).await?);
        }
        let mut process = spawn(planned, logs)?;
        if planned.kind == Kind::Recorder {
            await_alive(session, &plan.rig, &mut process).await?;
        }
        match planned.kind {
            Kind::Recorder => recorder = Some(process),
            Kind::Conductor => conductor = Some(process),
            _ => agents.push(process),
        }
    }
    let mut conductor = conductor.context("run_protocol needs a local conductor")?;
    let latency = latency.expect("watched with the conductor");
    let recording = plan
        .local(Kind::Recorder)
        .and_then(|r| option_value(&r.args, "out"))
        .map(PathBuf::from);

    // Run the protocol, failing fast if any agent dies meanwhile, and
    // stopping every process in order if we are asked to stop.
    let shutdown = pwf_agent::runtime::shutdown_signal();
    tokio::pin!(shutdown);
    let mut interrupted = false;
    let outcome: Result<()> = loop {
        tokio::select! {
            _ = &mut shutdown => {
                interrupted = true;
                break Err(anyhow!("interrupted by a signal before the protocol ended"));
            }
            status = conductor.child.wait() => {
                let status = status?;
                break if status.success() { Ok(()) } else {
                    Err(anyhow!(failure(&conductor, "failed", status)))
                };
            }
            _ = tokio::time::sleep(Duration::from_millis(250)) => {
                if let Some(message) = exited(agents.iter_mut().chain(recorder.as_mut()))? {
                    break Err(anyhow!(message));
                }
            }
            _ = look.tick() => watch.look(session, &plan.rig).await,
        }
    };
    watch.finish();
    let protocol_s = started.elapsed().as_secs_f64();
    let drained = match outcome {
        Ok(()) => tokio::select! {
            drained = settle(session, plan, trials) => drained,
            _ = &mut shutdown => {
                interrupted = true;
                Err(anyhow!("interrupted by a signal while waiting for the recorder"))
            }
        },
        Err(e) => Err(e),
    };
    // How far the recorder was behind the rig when the protocol ended.
    let catch_up_s = started.elapsed().as_secs_f64() - protocol_s;
    let analyzer_latency_ms = latency.finish();
    let usage = Usage {
        protocol_s,
        cpu_s: agents
            .iter()
            .chain(recorder.as_ref())
            .filter_map(|p| Some((p.name.clone(), cpu_seconds(p)?)))
            .collect(),
        peak_rss_mib: agents
            .iter()
            .chain(recorder.as_ref())
            .filter_map(|p| Some((p.name.clone(), process_peak_rss_mib(p.child.id()?)?)))
            .collect(),
    };
    if interrupted {
        // The conductor first, so that no new trial starts; the recorder
        // last, so that it closes its file after every sample it was sent.
        stop_all([conductor]).await;
    }
    stop_all(agents).await;
    let recorder_stopped = match recorder {
        Some(recorder) => stop(recorder).await,
        None => Ok(()),
    };
    if interrupted {
        let kept = recording.as_ref().map_or(String::new(), |path| {
            format!(
                "; {} is closed, with what was recorded until then",
                path.display()
            )
        });
        recorder_stopped.context("stopping the recorder")?;
        bail!("interrupted by a signal: every agent stopped{kept}");
    }
    let (published, received) = drained?;
    recorder_stopped.context("stopping the recorder")?;

    let (rig_time_s, stats) = match recording {
        // The recorder is another host's: what the drain saw it receive
        // of what the agents published is the report.
        None => {
            report::remote(&usage, catch_up_s, &published, &received)?;
            (0.0, Default::default())
        }
        Some(recording) => {
            let file = pwf_recorder::read::summarize(&recording)?;
            let stats = file.stats();
            let rig_time_s =
                report::local(&usage, catch_up_s, &plan.rig, &recording, &file, &stats)?;
            judge(&Losses::of(&published, &stats), "in the recording")?;
            if let Some(line) = latency_line(&analyzer_latency_ms) {
                println!("analyzer: {line}");
            }
            (rig_time_s, stats)
        }
    };
    Ok(RigReport {
        protocol_s,
        catch_up_s,
        rig_time_s,
        cpu_s: usage.cpu_s,
        peak_rss_mib: usage.peak_rss_mib,
        stats,
        analyzer_latency_ms,
    })
}

/// Fails before anything starts (or a log is touched) if the local
/// recorder's output exists already: a re-run never overwrites a recording.
fn refuse_existing_recording(plan: &Plan) -> Result<()> {
    let out = plan
        .local(Kind::Recorder)
        .and_then(|r| option_value(&r.args, "out"));
    match out {
        Some(out) => Ok(pwf_recorder::sink::refuse_existing(Path::new(out))?),
        None => Ok(()),
    }
}

/// The value after `--name` in a command line, if there is one.
pub(crate) fn option_value<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    let flag = format!("--{name}");
    let at = args.iter().position(|a| *a == flag)?;
    args.get(at + 1).map(String::as_str)
}
