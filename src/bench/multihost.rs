//! `pwf bench multihost`: the real-time rig of `pwf bench fabric` (1 kHz
//! arm, overhead RGB-D, side camera 30 fps 1280×720, two 48 kHz
//! microphones, the analyzer) across separate network hosts — network
//! namespaces on this machine: router; arm + microphones; cameras;
//! recorder + analyzer + conductor — through zenohd with mutual TLS,
//! user/password and access control on. The baseline, in the same run, is
//! the same rig on the same hosts over plain TCP.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{anyhow, bail, Context, Result};

use super::BenchArgs;
use crate::netns::Lab;
use crate::rig::process_cpu_seconds;

/// What one run across the hosts measured.
struct Measured {
    protocol_s: f64,
    messages: u64,
    missed: u64,
    zenohd_cpu_s: f64,
    recorder_cpu_s: f64,
}

const PLACEMENT: &str = r#"
[hosts]
arm-mics = ["arm", "mic-board", "mic-hand"]
cameras = ["cam-overhead", "cam-side"]
control = ["recorder", "analyzer", "conductor"]

[agents]
arm = { kind = "arm" }
mic-board = { kind = "mic", mount = "board" }
mic-hand = { kind = "mic", mount = "hand" }
cam-overhead = { kind = "camera", role = "overhead" }
cam-side = { kind = "camera", role = "side", fps = 30, width = 1280, height = 720 }
analyzer = { kind = "analyzer" }
conductor = { kind = "conductor" }
"#;

/// Runs `pwf bench multihost`.
pub async fn run(args: &BenchArgs) -> Result<()> {
    let seconds = args.rig_seconds.max(10);
    // A trial takes about 10 s of rig time.
    let trials = seconds.div_ceil(10);
    let dir = std::env::temp_dir().join(format!("pwf-bench-multihost-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!(
        "pwf bench multihost — the simulated rig at real time ({trials} trials, about {seconds} s) \
         on 4 network hosts (namespaces) of this machine, {} cores",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    let outcome = (|| -> Result<(Measured, Measured)> {
        Ok((
            across_hosts(&dir.join("tcp"), trials, false)?,
            across_hosts(&dir.join("secured"), trials, true)?,
        ))
    })();
    let _ = std::fs::remove_dir_all(&dir);
    let (tcp, secured) = outcome?;
    let share = |cpu: f64, m: &Measured| 100.0 * cpu / m.protocol_s;
    println!();
    println!(
        "| across hosts, real time | plain TCP | QUIC (mTLS) + ACL | secured / TCP | target |"
    );
    println!("|---|---|---|---|---|");
    println!(
        "| protocol wall time | {:.1} s | {:.1} s | {:.2}× | |",
        tcp.protocol_s,
        secured.protocol_s,
        secured.protocol_s / tcp.protocol_s
    );
    println!(
        "| messages recorded | {} | {} | | |",
        tcp.messages, secured.messages
    );
    println!(
        "| missed + malformed samples | {} | {} | | 0 |",
        tcp.missed, secured.missed
    );
    println!(
        "| zenohd CPU | {:.0}% of a core | {:.0}% of a core | {:.2}× | |",
        share(tcp.zenohd_cpu_s, &tcp),
        share(secured.zenohd_cpu_s, &secured),
        secured.zenohd_cpu_s / tcp.zenohd_cpu_s
    );
    println!(
        "| recorder CPU | {:.0}% of a core | {:.0}% of a core | {:.2}× | < 50% |",
        share(tcp.recorder_cpu_s, &tcp),
        share(secured.recorder_cpu_s, &secured),
        secured.recorder_cpu_s / tcp.recorder_cpu_s
    );
    Ok(())
}

/// `pwf ARGS` on a lab host.
fn pwf_on(lab: &Lab, host: &str) -> Result<Command> {
    Ok(lab.command(host, std::env::current_exe().context("locating pwf")?))
}

/// Stops the agent hosts' `rig up` (SIGTERM: they stop their agents).
struct Hosts(Vec<Child>);

impl Drop for Hosts {
    fn drop(&mut self) {
        for child in &mut self.0 {
            // SAFETY: kill(2) on a child we spawned.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
            let _ = child.wait();
        }
    }
}

/// One run of the rig across a fresh lab, plain or secured.
fn across_hosts(dir: &Path, trials: u32, secured: bool) -> Result<Measured> {
    std::fs::create_dir_all(dir)?;
    let lab = Lab::new(
        if secured { "quic" } else { "tcp" },
        &["router", "arm-mics", "cameras", "control"],
    )?;
    let router = lab.router_ip().to_owned();
    let recording = dir.join("lab1.mcap");
    let certs = dir.join("certs");
    let rig_file = dir.join("rig.toml");
    let (scheme, config) = if secured {
        (
            "quic",
            format!("config = \"{}/{{agent}}.json5\"\n", certs.display()),
        )
    } else {
        ("tcp", String::new())
    };
    std::fs::write(
        &rig_file,
        format!(
            "rig = \"lab1\"\nconnect = [\"{scheme}/{router}:7447\"]\n{config}\
             [protocol]\nfoods = \"apple\"\nslices = \"1\"\ntrials = {trials}\nspeed = \"1\"\n\
             {PLACEMENT}recorder = {{ kind = \"recorder\", out = \"{}\" }}\n",
            recording.display()
        ),
    )?;
    let zenohd_config: PathBuf = if secured {
        crate::secure::run(&crate::secure::CertsArgs {
            rig_file: rig_file.clone(),
            router_addresses: vec![router.clone()],
            port: 7447,
            viewers: vec!["viewer".into()],
            viewer_interfaces: Vec::new(),
            out: certs.clone(),
            install_dir: None,
        })?;
        certs.join("zenohd.json5")
    } else {
        // Built in, so an installed pwf needs no source tree.
        let path = dir.join("zenohd-lan.json5");
        std::fs::write(&path, include_str!("../../deploy/zenohd-lan.json5"))?;
        path
    };
    let mut zenohd = lab.command(lab.router_name(), "zenohd");
    zenohd.arg("-c").arg(&zenohd_config);
    if !secured {
        zenohd.args(["-l", &format!("tcp/{router}:7447")]);
    }
    let mut zenohd = ZenohdChild(
        zenohd
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting zenohd (is it on PATH?)")?,
    );
    lab.wait_for_router_port(&mut zenohd.0, 7447)?;
    let zenohd_start = process_cpu_seconds(zenohd.0.id()).unwrap_or(0.0);

    let _hosts = Hosts(
        ["arm-mics", "cameras"]
            .into_iter()
            .map(|host| {
                pwf_on(&lab, host)?
                    .args(["rig", "up", "--rig-file"])
                    .arg(&rig_file)
                    .args(["--host", host, "--out"])
                    .arg(dir.join(host))
                    .stdout(Stdio::null())
                    .spawn()
                    .with_context(|| format!("starting host {host}"))
            })
            .collect::<Result<Vec<_>>>()?,
    );
    let control = pwf_on(&lab, "control")?
        .args(["rig", "up", "--rig-file"])
        .arg(&rig_file)
        .args(["--host", "control", "--out"])
        .arg(dir.join("control"))
        .output()
        .context("running the control host")?;
    let zenohd_cpu_s = process_cpu_seconds(zenohd.0.id()).unwrap_or(f64::NAN) - zenohd_start;
    let report = String::from_utf8_lossy(&control.stdout);
    if !control.status.success() {
        let stderr = String::from_utf8_lossy(&control.stderr);
        bail!(
            "the run across hosts ({}) failed: {}",
            if secured { "TLS" } else { "TCP" },
            stderr.trim().lines().last().unwrap_or("no message")
        );
    }
    let summary = pwf_recorder::read::summarize(&recording)?;
    Ok(Measured {
        protocol_s: number_after(&report, "protocol done in ")?,
        messages: summary.messages,
        missed: summary
            .stats()
            .values()
            .map(|s| s.missed + s.malformed)
            .sum(),
        zenohd_cpu_s,
        recorder_cpu_s: number_after(after(&report, "CPU (share of one core")?, "recorder ")?,
    })
}

/// Kills zenohd when a run ends, however it ends.
struct ZenohdChild(Child);

impl Drop for ZenohdChild {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `report` from the first `label` on.
fn after<'a>(report: &'a str, label: &str) -> Result<&'a str> {
    let at = report
        .find(label)
        .ok_or_else(|| anyhow!("rig up's report has no {label:?}: {report}"))?;
    Ok(&report[at + label.len()..])
}

/// The number that follows `label` in `rig up`'s report.
fn number_after(report: &str, label: &str) -> Result<f64> {
    let rest = after(report, label)?;
    let number: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.')
        .collect();
    number
        .parse()
        .with_context(|| format!("reading {label:?} in rig up's report"))
}
