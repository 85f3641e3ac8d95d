//! The rig across separate network hosts: network namespaces made by the
//! test (router; arm + microphones; cameras; recorder + analyzer +
//! conductor; laptop) on a /24 that exists only inside them, zenohd on the
//! router host with deploy/'s LAN config, and each agent host started from
//! one rig file by `pwf rig up --rig-file FILE --host NAME`.

mod common;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::process::{Child, Output, Stdio};
use std::sync::OnceLock;

use common::netns::Lab;
use common::*;
use pwf_recorder::read::Recording;

/// The lab's hosts; the first is the router.
const HOSTS: [&str; 5] = ["router", "arm-mics", "cameras", "control", "laptop"];

/// Where the rig file puts each agent.
const PLACEMENT: [(&str, &[&str]); 3] = [
    ("arm-mics", &["arm", "mic-board", "mic-hand"]),
    ("cameras", &["cam-overhead", "cam-side"]),
    ("control", &["recorder", "analyzer", "conductor"]),
];

/// `pwf ARGS` on a lab host.
fn pwf_on(lab: &Lab, host: &str) -> std::process::Command {
    lab.command(host, env!("CARGO_BIN_EXE_pwf"))
}

/// Starts the agent hosts without the conductor; they run until stopped.
fn start_agent_hosts(lab: &Lab, rig_file: &std::path::Path, dir: &std::path::Path) -> Vec<Child> {
    ["arm-mics", "cameras"]
        .into_iter()
        .map(|host| {
            pwf_on(lab, host)
                .args(["rig", "up", "--rig-file"])
                .arg(rig_file)
                .args(["--host", host, "--out"])
                .arg(dir.join(host))
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect()
}

/// One full protocol run across the lab, with a laptop tapping it live.
struct Run {
    _dir: Scratch,
    recording: Recording,
    /// The control host's `rig up` report.
    report: String,
    /// `pwf tap --stats-only` on the laptop, stopped after the run.
    tap: Output,
    /// The Python client's JSON report, from the laptop.
    python: serde_json::Value,
}

fn full_run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = scratch("multihost");
        let lab = Lab::new("full", &HOSTS);
        let zenohd = Zenohd::start_in(&lab);
        let recording = dir.join("lab1.mcap");
        let rig_file = dir.join("rig.toml");
        std::fs::write(
            &rig_file,
            sim_rig_file(&zenohd.endpoint, &recording, 2, &PLACEMENT),
        )
        .unwrap();

        // The laptop taps before anything runs: pwf tap and Python.
        let tap = pwf_on(&lab, "laptop")
            .args(["tap", "pwf/lab1/**", "--stats-only"])
            .args(on_router(&zenohd.endpoint))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let tap_pid = tap.id();
        let tap = std::thread::spawn(move || tap.wait_with_output().unwrap());
        let mut python = lab
            .command("laptop", python())
            .arg(python_script("tap_live.py"))
            .args([&zenohd.endpoint, "2000", "200"])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut python_lines = BufReader::new(python.stdout.take().unwrap()).lines();
        assert_eq!(python_lines.next().unwrap().unwrap(), "subscribed");

        let mut hosts = start_agent_hosts(&lab, &rig_file, &dir);
        let control = run_ok(
            pwf_on(&lab, "control")
                .args(["rig", "up", "--rig-file"])
                .arg(&rig_file)
                .args(["--host", "control", "--out"])
                .arg(dir.join("control")),
        );
        for host in &mut hosts {
            assert_eq!(terminate(host).code(), Some(0), "an agent host failed");
        }
        // SAFETY: kill(2) on the tap we spawned; it prints its totals on SIGINT.
        unsafe {
            libc::kill(tap_pid as libc::pid_t, libc::SIGINT);
        }
        let tap = tap.join().unwrap();
        let python_report = python_lines
            .next()
            .expect("the Python tap printed nothing")
            .unwrap();
        assert!(python.wait().unwrap().success());
        Run {
            recording: read(&recording),
            report: String::from_utf8_lossy(&control.stdout).into_owned(),
            tap,
            python: serde_json::from_str(&python_report).unwrap(),
            _dir: dir,
        }
    })
}

#[test]
fn a_the_full_protocol_across_the_hosts_is_recorded_completely() {
    let run = full_run();
    assert!(
        run.report
            .contains("complete: every published sample is in the recording"),
        "{}",
        run.report
    );
    let streams = decoded(&run.recording);
    let topics: Vec<&str> = streams.keys().map(String::as_str).collect();
    assert_eq!(topics, SIM_TOPICS);
    for (topic, stats) in run.recording.stats() {
        assert_eq!(
            (stats.missed, stats.malformed),
            (0, 0),
            "{topic}: {stats:?}"
        );
        let mut seqs: Vec<u64> = streams[&topic].iter().map(|s| s.seq()).collect();
        seqs.sort_unstable();
        assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>(), "{topic}");
    }
    assert_eq!(streams["pwf/lab1/analyzer/features"].len(), 8);
    // Every agent's clock was measured across the lab network; one kernel
    // clock, so the offsets are within half a round trip of 0.
    let offsets = run.recording.clock_offsets();
    let measured: Vec<&str> = offsets.agents().map(|(agent, _)| agent).collect();
    assert_eq!(
        measured,
        [
            "analyzer",
            "arm",
            "cam-overhead",
            "cam-side",
            "conductor",
            "mic-board",
            "mic-hand"
        ]
    );
    for (agent, series) in offsets.agents() {
        for m in series {
            assert!(m.offset_ns.abs() <= m.rtt_ns / 2 + 1, "{agent}: {m:?}");
        }
    }
}

#[test]
fn e_a_laptop_taps_arm_state_and_audio_live_with_pwf_tap_and_python() {
    let run = full_run();
    // pwf tap's totals: every arm state and audio chunk, no gaps.
    let text = String::from_utf8_lossy(&run.tap.stdout);
    assert!(run.tap.status.success(), "{text}");
    let totals: BTreeMap<&str, (u64, u64)> = text
        .lines()
        .filter_map(|line| {
            let rest = line.strip_prefix("[total] ")?;
            let (key, counts) = rest.split_once(": ")?;
            let numbers: Vec<u64> = counts
                .split(|c: char| !c.is_ascii_digit())
                .filter_map(|n| n.parse().ok())
                .collect();
            Some((key, (numbers[0], numbers[1])))
        })
        .collect();
    let recorded = run.recording.channels();
    for key in [
        "pwf/lab1/arm/state",
        "pwf/lab1/mic-board/audio",
        "pwf/lab1/mic-hand/audio",
    ] {
        assert_eq!(
            totals.get(key),
            Some(&(recorded[key].count, 0)),
            "{key} (samples, gaps) on the laptop:\n{text}"
        );
    }
    // The Python client decoded arm state and audio with cbor2.
    assert_eq!(
        run.python["problems"],
        serde_json::json!([]),
        "{}",
        run.python
    );
    assert!(run.python["counts"]["pwf/lab1/arm/state"].as_u64().unwrap() >= 2000);
    assert!(
        run.python["counts"]["pwf/lab1/mic-board/audio"]
            .as_u64()
            .unwrap()
            >= 200
    );
}
