//! The agents' processes: started with their logs, watched while the
//! protocol runs, stopped with SIGTERM and a grace period each.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use pwf_protocol::keys::RigName;
use tokio::process::{Child, Command as Process};

use super::file::Planned;
use super::output::Output;
use super::Kind;

/// One spawned agent process.
pub struct Running {
    /// Its name in the rig.
    pub name: String,
    /// The process.
    pub child: Child,
    /// Its stdout and stderr, in its log and in memory.
    pub output: Output,
    /// How long it may take to stop after SIGTERM.
    grace: Duration,
}

/// A port on 127.0.0.1 that nothing listens on now.
pub fn free_local_port() -> Result<u16> {
    let listener =
        std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port on 127.0.0.1")?;
    Ok(listener.local_addr()?.port())
}

pub fn spawn(planned: &Planned, logs: &Path) -> Result<Running> {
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
    let output = Output::capture(&mut child, &logs.join(format!("{name}.log")))?;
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
pub fn cpu_seconds(process: &Running) -> Option<f64> {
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

pub async fn stop(mut process: Running) -> Result<()> {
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

/// How long an agent may take to start and announce itself.
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// Waits until `process` has announced itself (its liveliness token is
/// up), failing if it exits first. The recorder is waited for before any
/// other agent starts: it subscribes before it announces, so every sample
/// of an agent started after is routed to it from the first. (A publisher
/// that appears while a subscription is still on its way loses its first
/// samples: zenoh-ext's history, asked once the publisher is detected,
/// does not reach back before the first sample delivered live.)
pub async fn await_alive(
    session: &zenoh::Session,
    rig: &RigName,
    process: &mut Running,
) -> Result<()> {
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
pub fn exited<'a>(agents: impl IntoIterator<Item = &'a mut Running>) -> Result<Option<String>> {
    for process in agents {
        if let Some(status) = process.child.try_wait()? {
            return Ok(Some(failure(process, "exited early", status)));
        }
    }
    Ok(None)
}

/// One line saying that an agent stopped, how, and the last line it
/// wrote (its error, usually), with where its whole log is.
pub fn failure(process: &Running, what: &str, status: std::process::ExitStatus) -> String {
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
pub async fn stop_all(agents: impl IntoIterator<Item = Running>) {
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
