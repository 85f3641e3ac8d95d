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
//! agents (a local recorder finishes the MCAP) and prints a summary. A host
//! without one runs its agents until SIGINT or SIGTERM, as a service would.

mod file;
mod losses;
mod output;

use file::Planned;
pub use file::{AgentDef, Kind, Plan, Rig};
use losses::{Losses, Published};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use pwf_agent::connect::{ConnectArgs, Mode};
use pwf_agent::{ask_until_answered, send_command_until_answered};
use pwf_agents::conductor::ProtocolArgs;
use pwf_agents::sim::SimArgs;

use pwf_protocol::codec;
use pwf_protocol::keys::{AgentName, ControlKey, RigName};
use pwf_protocol::messages::{AgentInfo, Command};
use tokio::process::{Child, Command as Process};

/// How long the recorder (or the analyzer) may make no progress at all
/// after the protocol before `rig up` gives up on it. A slow one that is
/// still catching up is waited for however long it takes: stopping it
/// early would lose what it has not written yet.
const STALL_TIMEOUT: Duration = Duration::from_secs(60);

/// Tells a slow process from a stuck one: the count it watches (samples
/// recorded, trials analysed) must grow at least once every
/// `STALL_TIMEOUT`.
struct StallWatch {
    count: u64,
    since: Instant,
}

impl StallWatch {
    fn new() -> Self {
        Self {
            count: 0,
            since: Instant::now(),
        }
    }

    /// Whether `count` has not grown for `STALL_TIMEOUT`.
    fn stalled(&mut self, count: u64) -> bool {
        if count > self.count {
            self.count = count;
            self.since = Instant::now();
        }
        self.since.elapsed() > STALL_TIMEOUT
    }
}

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

/// One spawned agent process.
struct Running {
    name: String,
    child: Child,
    /// Its stdout and stderr, in its log and in memory.
    output: output::Output,
    /// How long it may take to stop after SIGTERM.
    grace: Duration,
}

fn free_local_port() -> Result<u16> {
    let listener =
        std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port on 127.0.0.1")?;
    Ok(listener.local_addr()?.port())
}

fn spawn(planned: &Planned, logs: &Path) -> Result<Running> {
    let name = planned.name.as_str();
    let program = match &planned.program {
        Some(program) => program.clone(),
        None => std::env::current_exe().context("locating the pwf binary")?,
    };
    let mut child = Process::new(&program)
        .args(&planned.args)
        .envs(planned.env.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {name} ({})", program.display()))?;
    let output = output::Output::capture(&mut child, &logs.join(format!("{name}.log")))?;
    Ok(Running {
        name: name.to_owned(),
        child,
        output,
        grace: match planned.kind {
            Kind::Recorder => RECORDER_GRACE,
            _ => AGENT_GRACE,
        },
    })
}

/// CPU time (user + system) a live child has used so far, s.
fn cpu_seconds(process: &Running) -> Option<f64> {
    process_cpu_seconds(process.child.id()?)
}

/// CPU time (user + system) process `pid` has used so far, s.
pub fn process_cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some(ticks / per_s)
}

/// The most memory (peak resident set, `VmHWM`) process `pid` has held so
/// far, MiB.
pub fn process_peak_rss_mib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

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

fn terminate(process: &Running) {
    if let Some(pid) = process.child.id() {
        // SAFETY: kill(2) on a child we own; at worst it is already gone.
        unsafe {
            libc::kill(pid as libc::pid_t, libc::SIGTERM);
        }
    }
}

/// How long an agent may take to stop after SIGTERM before it is killed.
const AGENT_GRACE: Duration = Duration::from_secs(15);

/// How long the recorder may take: it writes everything it has queued
/// before it closes the file, which after an interrupt can be minutes of
/// samples, and killing it would leave the file without its index.
const RECORDER_GRACE: Duration = Duration::from_secs(600);

async fn stop(mut process: Running) -> Result<()> {
    terminate(&process);
    let grace = process.grace;
    match tokio::time::timeout(grace, process.child.wait()).await {
        Ok(status) => {
            let status = status?;
            if !status.success() {
                bail!("{} exited with {status}", process.name);
            }
            Ok(())
        }
        Err(_) => {
            process.child.kill().await?;
            bail!("{} did not stop within {grace:?} of SIGTERM", process.name)
        }
    }
}

async fn status(
    session: &zenoh::Session,
    rig: &RigName,
    agent: &str,
) -> Result<BTreeMap<String, u64>> {
    Ok(status_reply(session, rig, agent).await?.counts)
}

async fn status_reply(
    session: &zenoh::Session,
    rig: &RigName,
    agent: &str,
) -> Result<pwf_protocol::messages::CommandReply> {
    let agent = AgentName::lookup(agent)?;
    let body = send_command_until_answered(session, rig, &agent, &Command::Status).await?;
    if !body.ok {
        bail!(
            "{agent}: {}",
            body.detail.unwrap_or_else(|| "refused Status".into())
        );
    }
    Ok(body)
}

/// The recorder's counters as its `Status` reports them: received per
/// stream, and per publisher instance.
fn received_stats(reply: &pwf_protocol::messages::CommandReply) -> pwf_recorder::stats::Stats {
    reply
        .counts
        .iter()
        .map(|(key, &received)| {
            let by_instance = reply.instances.get(key).cloned().unwrap_or_default();
            let stats = pwf_recorder::stats::StreamStats::reported(received, by_instance);
            (key.clone(), stats)
        })
        .collect()
}

/// What `agent` has published so far, per stream, from its manifest.
async fn published_by(
    session: &zenoh::Session,
    rig: &RigName,
    agent: &str,
) -> Result<BTreeMap<String, Published>> {
    let agent = AgentName::lookup(agent)?;
    let key = ControlKey::Info.key(rig, &agent);
    let sample = ask_until_answered(session, &agent, &key, None).await?;
    let info = codec::decode::<AgentInfo>(&sample.payload().to_bytes())?.body;
    Ok(info
        .streams
        .into_iter()
        .map(|s| {
            let published = Published {
                count: s.published,
                lossless: s.lossless,
                instance: info.session.clone(),
            };
            (s.key, published)
        })
        .collect())
}

/// The streams the recorder has not accounted for yet, each as
/// `key received/published`, and how many of the published samples it has
/// accounted for: that grows only while it catches up, whatever else it
/// records. A lossless stream is accounted for when every sample is in; a
/// lossy one when every sample is in or known missed (dropped under load,
/// which no waiting brings back).
fn shortfall(
    published: &BTreeMap<String, Published>,
    received: &pwf_recorder::stats::Stats,
) -> (Vec<String>, u64) {
    let mut behind = Vec::new();
    let mut held = 0;
    for (key, published) in published {
        let counts = received
            .get(key)
            .map(|s| published.held(s))
            .unwrap_or_default();
        let accounted = if published.lossless {
            counts.received
        } else {
            counts.received + counts.missed
        };
        let n = published.count;
        if accounted < n {
            behind.push(format!("{key} {}/{n}", counts.received));
        }
        held += accounted.min(n);
    }
    (behind, held)
}

/// Waits until the recorder has every sample the agents published, and
/// returns what they published and what it received. Progress is watched
/// on the published samples only (the recorder's own streams grow for
/// ever): once none has come for `STALL_TIMEOUT`, what is still short was
/// lost in flight, and the report that follows says so.
async fn drain(
    session: &zenoh::Session,
    rig: &RigName,
    recorder: &str,
    agents: &[String],
) -> Result<(BTreeMap<String, Published>, pwf_recorder::stats::Stats)> {
    let mut published = BTreeMap::new();
    for agent in agents {
        published.extend(published_by(session, rig, agent).await?);
    }
    let mut watch = StallWatch::new();
    loop {
        let received = received_stats(&status_reply(session, rig, recorder).await?);
        let (behind, held) = shortfall(&published, &received);
        if behind.is_empty() {
            return Ok((published, received));
        }
        if watch.stalled(held) {
            tracing::warn!(
                "the recorder has received nothing more of these for {STALL_TIMEOUT:?}: {}",
                behind.join(", ")
            );
            return Ok((published, received));
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Prints that the run is complete, naming what lossy streams dropped, or
/// fails if it lost what must not be lost; `held` says where the samples
/// are ("in the recording").
fn judge(losses: &Losses, held: &str) -> Result<()> {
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

/// Waits until the analyzer has published the features of `trials` trials.
async fn await_features(session: &zenoh::Session, rig: &RigName, trials: usize) -> Result<()> {
    let key = format!("pwf/{rig}/analyzer/features");
    let mut watch = StallWatch::new();
    loop {
        let published = status(session, rig, "analyzer")
            .await?
            .get(&key)
            .copied()
            .unwrap_or(0);
        if published as usize >= trials {
            return Ok(());
        }
        if watch.stalled(published) {
            bail!(
                "the analyzer published features for {published} of {trials} trials, \
                 and none for {STALL_TIMEOUT:?}"
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Times each trial from its `TrialEnd` event to the analyzer's features,
/// as this process receives both.
struct AnalyzerLatency {
    seen: std::sync::Arc<std::sync::Mutex<TrialTimes>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

#[derive(Default)]
struct TrialTimes {
    ended: BTreeMap<String, Instant>,
    latency_ms: Vec<f64>,
}

impl AnalyzerLatency {
    async fn watch(session: &zenoh::Session, rig: &RigName) -> Result<Self> {
        use pwf_protocol::codec::decode;
        use pwf_protocol::messages::{Event, EventKind, TrialFeatures};
        let seen = std::sync::Arc::new(std::sync::Mutex::new(TrialTimes::default()));
        let ends = seen.clone();
        let events = session
            .declare_subscriber(rig.events_key())
            .callback(move |sample| {
                if let Ok(event) = decode::<Event>(&sample.payload().to_bytes()) {
                    if let (EventKind::TrialEnd, Some(trial)) = (event.body.kind, event.body.trial)
                    {
                        let mut times = ends.lock().expect("latency lock");
                        times.ended.insert(trial.id, Instant::now());
                    }
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to events: {e}"))?;
        let done = seen.clone();
        let features = session
            .declare_subscriber(format!("pwf/{rig}/analyzer/features"))
            .callback(move |sample| {
                let now = Instant::now();
                if let Ok(features) = decode::<TrialFeatures>(&sample.payload().to_bytes()) {
                    let mut times = done.lock().expect("latency lock");
                    if let Some(ended) = times.ended.remove(&features.body.trial.id) {
                        times
                            .latency_ms
                            .push(now.duration_since(ended).as_secs_f64() * 1e3);
                    }
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to features: {e}"))?;
        Ok(Self {
            seen,
            _subscribers: vec![events, features],
        })
    }

    fn finish(self) -> Vec<f64> {
        std::mem::take(&mut self.seen.lock().expect("latency lock").latency_ms)
    }
}

/// `p50 … p99 … max … ms over N trials`, or nothing without trials.
pub fn latency_line(latency_ms: &[f64]) -> Option<String> {
    if latency_ms.is_empty() {
        return None;
    }
    let mut sorted = latency_ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let at = |q: f64| crate::bench::percentile(&sorted, q);
    Some(format!(
        "TrialEnd → features p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms over {} trials",
        at(0.5),
        at(0.99),
        sorted[sorted.len() - 1],
        sorted.len()
    ))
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

/// The simulated rig of `pwf rig up --sim` on one host, `local`, whose
/// agents join `endpoint`.
/// A wrist camera of the cutting rig (`role` knife-wrist or tongs-wrist):
/// low-rate and small.
fn wrist_camera(role: &str) -> AgentDef {
    AgentDef::new(
        Kind::Camera,
        &[
            "--role", role, "--fps", "5", "--width", "320", "--height", "240",
        ],
    )
}

fn simulated_rig(args: &UpArgs, endpoint: &str, recording: &Path) -> Result<Rig> {
    let (width, height) = args
        .side_size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .ok_or_else(|| anyhow!("--side-size {:?} is not WIDTHxHEIGHT", args.side_size))?;
    let out = recording.to_str().context("--out is not UTF-8")?;
    let (fps, width, height) = (
        args.side_fps.to_string(),
        width.to_string(),
        height.to_string(),
    );
    let mut analyzer = AgentDef::new(Kind::Analyzer, &[]);
    for (flag, path) in [
        ("--pca", &args.pca),
        ("--cut-pca", &args.cut_pca),
        ("--models", &args.models),
    ] {
        if let Some(path) = path {
            let path = path
                .to_str()
                .with_context(|| format!("{flag} is not UTF-8"))?;
            analyzer.args.extend([flag.into(), path.into()]);
        }
    }
    let agents: BTreeMap<String, AgentDef> = [
        ("recorder", AgentDef::new(Kind::Recorder, &["--out", out])),
        ("arm", AgentDef::new(Kind::Arm, &[])),
        (
            "cam-overhead",
            AgentDef::new(Kind::Camera, &["--role", "overhead"]),
        ),
        (
            "cam-side",
            AgentDef::new(
                Kind::Camera,
                &[
                    "--role", "side", "--fps", &fps, "--width", &width, "--height", &height,
                ],
            ),
        ),
        ("mic-board", AgentDef::new(Kind::Mic, &["--mount", "board"])),
        ("mic-hand", AgentDef::new(Kind::Mic, &["--mount", "hand"])),
        ("analyzer", analyzer),
        ("conductor", AgentDef::new(Kind::Conductor, &[])),
    ]
    .into_iter()
    .chain(
        // The cutting rig: knife and tongs, each with its microphone and
        // a low-rate wrist camera.
        [
            ("knife", AgentDef::new(Kind::Arm, &["--tool", "knife"])),
            ("tongs", AgentDef::new(Kind::Arm, &["--tool", "tongs"])),
            ("mic-knife", AgentDef::new(Kind::Mic, &["--mount", "knife"])),
            ("mic-tongs", AgentDef::new(Kind::Mic, &["--mount", "tongs"])),
            ("cam-knife", wrist_camera("knife-wrist")),
            ("cam-tongs", wrist_camera("tongs-wrist")),
        ]
        .into_iter()
        .filter(|_| args.protocol.cutting),
    )
    .map(|(name, agent)| (name.to_owned(), agent))
    .collect();
    Ok(Rig {
        name: args.rig.clone(),
        connect: vec![endpoint.to_owned()],
        config: None,
        sim_args: args.world.to_args(),
        protocol_args: args.protocol.to_args(),
        hosts: [(LOCAL_HOST.to_owned(), agents.keys().cloned().collect())].into(),
        agents,
    })
}

/// The one host of `pwf rig up --sim`.
const LOCAL_HOST: &str = "local";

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

/// How long an agent may take to start and announce itself.
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// Waits until `process` has announced itself (its liveliness token is
/// up), failing if it exits first. The recorder is waited for before any
/// other agent starts: it subscribes before it announces, so every sample
/// of an agent started after is routed to it from the first. (A publisher
/// that appears while a subscription is still on its way loses its first
/// samples: zenoh-ext's history, asked once the publisher is detected,
/// does not reach back before the first sample delivered live.)
async fn await_alive(session: &zenoh::Session, rig: &RigName, process: &mut Running) -> Result<()> {
    let deadline = Instant::now() + START_TIMEOUT;
    loop {
        if pwf_agent::live_agents(session, rig)
            .await?
            .contains(&process.name)
        {
            return Ok(());
        }
        if let Some(message) = exited([&mut *process])? {
            bail!(message);
        }
        if Instant::now() > deadline {
            bail!(
                "{} did not announce itself within {START_TIMEOUT:?}; see {}",
                process.name,
                process.output.log_path().display()
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Why the first agent that exited did, if one has.
fn exited<'a>(agents: impl IntoIterator<Item = &'a mut Running>) -> Result<Option<String>> {
    for process in agents {
        if let Some(status) = process.child.try_wait()? {
            return Ok(Some(failure(process, "exited early", status)));
        }
    }
    Ok(None)
}

/// One line saying that an agent stopped, how, and the last line it
/// wrote (its error, usually), with where its whole log is.
fn failure(process: &Running, what: &str, status: std::process::ExitStatus) -> String {
    let last_line = process.output.last_line();
    format!(
        "{} {what} ({status}){}; see {}",
        process.name,
        last_line.map(|l| format!(": {l}")).unwrap_or_default(),
        process.output.log_path().display()
    )
}

/// Stops agents, all at once (each lingers a moment after its last
/// sample), logging those that do not stop cleanly.
async fn stop_all(agents: impl IntoIterator<Item = Running>) {
    let agents: Vec<Running> = agents.into_iter().collect();
    for agent in &agents {
        terminate(agent);
    }
    for agent in agents {
        if let Err(e) = stop(agent).await {
            tracing::warn!("{e:#}");
        }
    }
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
        }
    };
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
    let cpu_s: BTreeMap<String, f64> = agents
        .iter()
        .chain(recorder.as_ref())
        .filter_map(|p| Some((p.name.clone(), cpu_seconds(p)?)))
        .collect();
    let peak_rss_mib: BTreeMap<String, f64> = agents
        .iter()
        .chain(recorder.as_ref())
        .filter_map(|p| Some((p.name.clone(), process_peak_rss_mib(p.child.id()?)?)))
        .collect();
    let memory_line: Vec<String> = peak_rss_mib
        .iter()
        .map(|(name, mib)| format!("{name} {mib:.0}"))
        .collect();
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

    let cpu_line: Vec<String> = cpu_s
        .iter()
        .map(|(name, s)| format!("{name} {s:.1} s ({:.0}%)", 100.0 * s / protocol_s.max(1e-9)))
        .collect();
    let Some(recording) = recording else {
        // The recorder is another host's: what the drain saw it receive
        // of what the agents published is the report.
        println!(
            "protocol done in {protocol_s:.1} s; the recorder is on another host, and held every sample {catch_up_s:.1} s later"
        );
        let width = published.keys().map(String::len).max().unwrap_or(0).max(6);
        println!(
            "{:<width$} {:>10} {:>10}",
            "stream", "published", "recorded"
        );
        for (key, p) in &published {
            let got = received.get(key).map_or(0, |s| p.held(s).received);
            println!("{key:<width$} {:>10} {got:>10}", p.count);
        }
        println!(
            "CPU here (share of one core over the run): {}",
            cpu_line.join(", ")
        );
        println!("peak memory here (MiB): {}", memory_line.join(", "));
        judge(
            &Losses::of(&published, &received),
            "held by the recorder on another host",
        )?;
        return Ok(RigReport {
            protocol_s,
            catch_up_s,
            rig_time_s: 0.0,
            cpu_s,
            peak_rss_mib,
            stats: Default::default(),
            analyzer_latency_ms,
        });
    };
    let file = pwf_recorder::read::summarize(&recording)?;
    let stats = file.stats();
    println!(
        "protocol done in {protocol_s:.1} s; the recorder held every sample {catch_up_s:.1} s later; wrote {} ({} messages, {:.1} MB)",
        recording.display(),
        file.messages,
        std::fs::metadata(&recording)?.len() as f64 / 1e6
    );
    print!("{}", pwf_recorder::stats::table(&stats));
    // The conductor's events are on the rig clock, whatever clock the
    // free-running agents (a device, a program of the user's) stamp with.
    let (first_ns, last_ns) = file.channels.get(&plan.rig.events_key()).map_or_else(
        || file.capture_span_ns(),
        |events| (events.first_capture_ns, events.last_capture_ns),
    );
    let rig_time_s = (last_ns - first_ns) as f64 * 1e-9;
    println!(
        "rig time {rig_time_s:.1} s; CPU (share of one core over the run): {}",
        cpu_line.join(", ")
    );
    println!("peak memory (MiB): {}", memory_line.join(", "));
    judge(&Losses::of(&published, &stats), "in the recording")?;
    if let Some(line) = latency_line(&analyzer_latency_ms) {
        println!("analyzer: {line}");
    }
    Ok(RigReport {
        protocol_s,
        catch_up_s,
        rig_time_s,
        cpu_s,
        peak_rss_mib,
        stats,
        analyzer_latency_ms,
    })
}

/// After the protocol: waits for the analyzer's features of every trial
/// (when the rig has an analyzer), then until the recorder holds every
/// sample the sources published; returns what they published and what it
/// received, per stream.
async fn settle(
    session: &zenoh::Session,
    plan: &Plan,
    trials: usize,
) -> Result<(BTreeMap<String, Published>, pwf_recorder::stats::Stats)> {
    if plan.has_analyzer {
        await_features(session, &plan.rig, trials).await?;
    }
    let recorder = plan
        .recorder
        .as_deref()
        .context("the rig has no recorder")?;
    drain(session, &plan.rig, recorder, &plan.sources).await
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
fn option_value<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    let flag = format!("--{name}");
    let at = args.iter().position(|a| *a == flag)?;
    args.get(at + 1).map(String::as_str)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(pairs: &[(&str, u64)]) -> pwf_recorder::stats::Stats {
        pairs
            .iter()
            .map(|&(k, received)| {
                let stats =
                    pwf_recorder::stats::StreamStats::reported(received, Default::default());
                (k.to_owned(), stats)
            })
            .collect()
    }

    #[test]
    fn only_published_samples_count_as_catching_up() {
        let published = counts(&[("pwf/lab1/arm/state", 10), ("pwf/lab1/cam-side/color", 5)])
            .into_iter()
            .map(|(key, stats)| {
                let lossless = key.ends_with("state");
                let published = Published {
                    count: stats.received,
                    lossless,
                    instance: String::new(),
                };
                (key, published)
            })
            .collect();
        let first = counts(&[
            ("pwf/lab1/arm/state", 10),
            ("pwf/lab1/cam-side/color", 4),
            ("pwf/lab1/recorder/clock_offsets", 3),
        ]);
        let (behind, held) = shortfall(&published, &first);
        assert_eq!(behind, ["pwf/lab1/cam-side/color 4/5"]);
        assert_eq!(held, 14);
        // The recorder's own stream and samples past the published count
        // grow, but the frame lost in flight never comes: no progress.
        let later = counts(&[
            ("pwf/lab1/arm/state", 12),
            ("pwf/lab1/cam-side/color", 4),
            ("pwf/lab1/recorder/clock_offsets", 30),
        ]);
        assert_eq!(shortfall(&published, &later), (behind, held));
        let done = counts(&[("pwf/lab1/arm/state", 10), ("pwf/lab1/cam-side/color", 5)]);
        assert_eq!(shortfall(&published, &done), (vec![], 15));
        // A lossy frame known missed (dropped under load) is waited for no
        // longer; a lossless sample known missed is (it may be recovered).
        let known_missed = |received| {
            let counts = pwf_recorder::stats::PublisherCounts {
                received,
                missed: 1,
            };
            pwf_recorder::stats::StreamStats::reported(received, [(String::new(), counts)].into())
        };
        let dropped: pwf_recorder::stats::Stats = [
            ("pwf/lab1/arm/state".to_owned(), known_missed(9)),
            ("pwf/lab1/cam-side/color".to_owned(), known_missed(4)),
        ]
        .into();
        assert_eq!(
            shortfall(&published, &dropped),
            (vec!["pwf/lab1/arm/state 9/10".to_owned()], 14)
        );
    }
}
