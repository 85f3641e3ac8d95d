//! The rig across separate network hosts: network namespaces made by the
//! test (router; arm + microphones; cameras; recorder + analyzer +
//! conductor; laptop) on a /24 that exists only inside them, zenohd on the
//! router host with deploy/'s LAN config, and each agent host started from
//! one rig file by `pwf rig up --rig-file FILE --host NAME`.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::process::{Child, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::common::netns::Lab;
use crate::common::*;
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

/// Starts the control host (recorder, analyzer, conductor), which runs
/// the protocol; join the handle for its output.
fn start_control_host(
    lab: &Lab,
    rig_file: &std::path::Path,
    dir: &std::path::Path,
) -> std::thread::JoinHandle<Output> {
    let control = pwf_on(lab, "control")
        .args(["rig", "up", "--rig-file"])
        .arg(rig_file)
        .args(["--host", "control", "--out"])
        .arg(dir.join("control"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::spawn(move || control.wait_with_output().unwrap())
}

/// `pwf tap 'pwf/lab1/**' --stats-only` on the laptop, through `endpoint`.
struct LaptopTap {
    pid: u32,
    output: std::thread::JoinHandle<Output>,
}

impl LaptopTap {
    fn start(lab: &Lab, endpoint: &str) -> Self {
        let tap = pwf_on(lab, "laptop")
            .args(["tap", "pwf/lab1/**", "--stats-only"])
            .args(on_router(endpoint))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let pid = tap.id();
        let output = std::thread::spawn(move || tap.wait_with_output().unwrap());
        Self { pid, output }
    }

    /// Stops the tap with SIGINT, on which it prints its totals.
    fn stop(self) -> Output {
        // SAFETY: kill(2) on the tap we spawned.
        unsafe {
            libc::kill(self.pid as libc::pid_t, libc::SIGINT);
        }
        self.output.join().unwrap()
    }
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
        let _one = one_heavy_rig_at_a_time();
        let lab = Lab::new("full", &HOSTS).unwrap();
        let zenohd = Zenohd::start_in(&lab);
        let recording = dir.join("lab1.mcap");
        let rig_file = dir.join("rig.toml");
        write_rig_file(
            &rig_file,
            &sim_rig(
                &zenohd.endpoint,
                None,
                &recording,
                protocol("apple,carrot", "1,2", 2, "max"),
                &PLACEMENT,
            ),
        );

        // The laptop taps before anything runs: pwf tap and Python.
        let tap = LaptopTap::start(&lab, &zenohd.endpoint);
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
        let control = start_control_host(&lab, &rig_file, &dir).join().unwrap();
        assert!(
            control.status.success(),
            "the control host failed: {}",
            String::from_utf8_lossy(&control.stderr)
        );
        for host in &mut hosts {
            assert_eq!(terminate(host).code(), Some(0), "an agent host failed");
        }
        let tap = tap.stop();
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
    // Every agent's clock was measured across the lab network.
    assert_one_clock(&run.recording);
}

#[test]
fn e_a_laptop_taps_arm_state_and_audio_live_with_pwf_tap_and_python() {
    let run = full_run();
    // pwf tap's totals: every arm state and audio chunk, no gaps.
    let text = String::from_utf8_lossy(&run.tap.stdout);
    assert!(run.tap.status.success(), "{text}");
    let totals = tap_totals(&text);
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
    let count = |key: &str| run.python["counts"][key].as_u64().unwrap_or(0);
    assert!(count("pwf/lab1/arm/state") >= 2000, "{}", run.python);
    assert!(count("pwf/lab1/mic-board/audio") >= 200, "{}", run.python);
}

/// `pwf tap --stats-only`'s totals: stream → (samples, gaps).
fn tap_totals(text: &str) -> BTreeMap<&str, (u64, u64)> {
    text.lines()
        .filter_map(|line| {
            let rest = line.strip_prefix("[total] ")?;
            let (key, counts) = rest.split_once(": ")?;
            let numbers: Vec<u64> = counts
                .split(|c: char| !c.is_ascii_digit())
                .filter_map(|n| n.parse().ok())
                .collect();
            Some((key, (numbers[0], numbers[1])))
        })
        .collect()
}

/// Every agent `pwf ls` lists from the laptop, with its streams' published
/// counts.
fn listed_on_laptop(lab: &Lab, endpoint: &str) -> BTreeMap<String, BTreeMap<String, u64>> {
    listed_on(lab, "laptop", endpoint)
}

/// [`listed_on_laptop`], from lab host `host`.
fn listed_on(lab: &Lab, host: &str, endpoint: &str) -> BTreeMap<String, BTreeMap<String, u64>> {
    let output = pwf_on(lab, host)
        .arg("ls")
        .args(on_router(endpoint))
        .output()
        .unwrap();
    let mut agents: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    let mut current = None;
    for line in String::from_utf8_lossy(&output.stdout).lines() {
        if let Some(stream) = line.strip_prefix("    ") {
            let words: Vec<&str> = stream.split_whitespace().collect();
            let published = words.iter().position(|w| *w == "published");
            if let (Some(agent), Some(at)) = (&current, published) {
                let count = words[at - 1].parse().unwrap();
                agents
                    .get_mut(agent)
                    .map(|s: &mut BTreeMap<String, u64>| s.insert(words[0].to_owned(), count));
            }
        } else if let Some(name) = line.split_whitespace().next() {
            current = Some(name.to_owned());
            agents.entry(name.to_owned()).or_default();
        }
    }
    agents
}

/// Every agent of a full run: those whose clocks are measured, and the
/// recorder that measures them.
fn all_agents() -> impl Iterator<Item = &'static str> {
    MEASURED_AGENTS.into_iter().chain(["recorder"])
}

/// The agents of a disturbed run: a full run's and the wrist camera.
fn disturbed_agents() -> Vec<&'static str> {
    all_agents().chain([WRIST_CAMERA]).collect()
}

/// The disturbed runs' extra camera: it streams an image folder at 10 fps
/// on its own (wall) clock, not in lock-step with the conductor, so it
/// goes on publishing while its host is cut off or the router is down.
const WRIST_CAMERA: &str = "cam-wrist";

/// Where the disturbed runs put their agents: the wrist camera is on the
/// camera host.
const DISTURBED_PLACEMENT: [(&str, &[&str]); 3] = [
    ("arm-mics", &["arm", "mic-board", "mic-hand"]),
    ("cameras", &CAMERAS),
    ("control", &["recorder", "analyzer", "conductor"]),
];

/// The camera host's agents in a disturbed run.
const CAMERAS: [&str; 3] = ["cam-overhead", "cam-side", WRIST_CAMERA];

/// A folder of a few small PNGs, and the wrist camera streaming it.
fn wrist_camera(dir: &std::path::Path) -> pwf::rig::AgentDef {
    let images = dir.join("wrist-images");
    std::fs::create_dir_all(&images).unwrap();
    for i in 0..5u8 {
        image::RgbImage::from_pixel(64, 48, image::Rgb([i * 50, 100, 200]))
            .save(images.join(format!("frame-{i}.png")))
            .unwrap();
    }
    let folder = images.to_str().expect("a UTF-8 path");
    pwf::rig::AgentDef::new(
        pwf::rig::Kind::Camera,
        &[
            "--role", "side", "--fps", "10", "--folder", folder, "--repeat",
        ],
    )
}

/// Waits until the laptop sees all of `agents`; returns how long it took.
fn agents_listed(lab: &Lab, endpoint: &str, agents: &[&str], within: Duration) -> Duration {
    let started = Instant::now();
    loop {
        let listed = listed_on_laptop(lab, endpoint);
        if agents.iter().all(|a| listed.contains_key(*a)) {
            return started.elapsed();
        }
        assert!(
            started.elapsed() < within,
            "after {within:?} the laptop lists only {:?}",
            listed.keys()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A real-time run (1 food × 1 slice × 2 trials, about 20 s, and the
/// free-running wrist camera) across the lab, with `disturb` done to it
/// once every agent is up and the protocol under way. Returns the recording, the control host's report, and what
/// each agent says it published, listed from the laptop after the run.
fn disturbed_run(
    test: &str,
    topology: Topology,
    lease_ms: Option<u32>,
    disturb: impl FnOnce(&Lab, &mut Routers),
) -> (Recording, String, BTreeMap<String, BTreeMap<String, u64>>) {
    let dir = scratch(test);
    let _one = one_heavy_rig_at_a_time();
    let lab = Lab::new(test, &HOSTS).unwrap();
    let mut routers = Routers::start(&lab, topology, lease_ms);
    let recording = dir.join("lab1.mcap");
    let rig_file = dir.join("rig.toml");
    // With a lease, every agent's session declares the same short lease.
    let config = lease_ms.map(|ms| {
        let config = dir.join("lease.json5");
        std::fs::write(
            &config,
            format!(
                "{{ scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},\n  \
                 transport: {{ link: {{ tx: {{ lease: {ms} }} }} }} }}\n"
            ),
        )
        .unwrap();
        config.display().to_string()
    });
    let mut rig = sim_rig(
        &routers.agents_endpoint(),
        config.as_deref(),
        &recording,
        protocol("apple", "1", 2, "1"),
        &DISTURBED_PLACEMENT,
    );
    rig.agents
        .insert(WRIST_CAMERA.to_owned(), wrist_camera(&dir));
    write_rig_file(&rig_file, &rig);
    let mut hosts = start_agent_hosts(&lab, &rig_file, &dir);
    let control = start_control_host(&lab, &rig_file, &dir);
    agents_listed(
        &lab,
        &routers.laptop_endpoint(&lab),
        &disturbed_agents(),
        Duration::from_secs(30),
    );
    std::thread::sleep(Duration::from_secs(4));
    disturb(&lab, &mut routers);
    let control = control.join().unwrap();
    let report = String::from_utf8_lossy(&control.stdout).into_owned();
    // The rig fails a run that missed samples. Only the free-running wrist
    // camera may, and only counted: what it published into a closing
    // session can fall outside what zenoh-ext recovers (seen: 1 frame).
    let missed_elsewhere: Vec<&str> = report
        .lines()
        .filter(|line| line.starts_with("pwf/") && !line.contains(WRIST_CAMERA))
        .filter(|line| line.split_whitespace().nth(2).is_some_and(|m| m != "0"))
        .collect();
    assert!(
        missed_elsewhere.is_empty()
            && (control.status.success()
                || String::from_utf8_lossy(&control.stderr)
                    .contains("the recording is incomplete")),
        "the control host failed:\n{report}\n{}",
        String::from_utf8_lossy(&control.stderr)
    );
    let published = listed_on_laptop(&lab, &routers.laptop_endpoint(&lab));
    for host in &mut hosts {
        assert_eq!(terminate(host).code(), Some(0), "an agent host failed");
    }
    (read(&recording), report, published)
}

/// Nothing is lost without being counted: for every stream an agent
/// published, the recording holds exactly what the recorder counted as
/// received, and received + missed is what the agent published. (The
/// wrist camera goes on publishing after the recording has ended: what it
/// published once the recorder stopped is no loss, but no more than the
/// second between the recorder's stop and the listing.)
/// Returns the samples missed and recovered over the sensors' streams.
fn assert_accounted(
    recording: &Recording,
    published: &BTreeMap<String, BTreeMap<String, u64>>,
) -> (u64, u64) {
    let stats = recording.stats();
    let channels = recording.channels();
    let (mut missed, mut recovered) = (0, 0);
    // The sensors' hosts still run after the protocol; the control host's
    // analyzer has stopped (its features were checked by the drain).
    for agent in [
        "arm",
        "cam-overhead",
        "cam-side",
        WRIST_CAMERA,
        "mic-board",
        "mic-hand",
    ] {
        let streams = published
            .get(agent)
            .unwrap_or_else(|| panic!("{agent} is not listed after the run: {published:?}"));
        for (key, &sent) in streams {
            let s = &stats[key];
            let in_file = channels.get(key).map_or(0, |c| c.count);
            assert_eq!(s.received, in_file, "{key}: {s:?}");
            let after_the_end = if agent == WRIST_CAMERA { 0..=20 } else { 0..=0 };
            assert!(
                s.received + s.missed <= sent
                    && after_the_end.contains(&(sent - s.received - s.missed)),
                "{key}: {s:?}, published {sent}"
            );
            missed += s.missed;
            recovered += s.recovered;
        }
    }
    (missed, recovered)
}

#[test]
fn b_a_3_s_partition_of_the_camera_host_is_recovered_or_counted() {
    // A 1 s lease: the cut (3 s, or up to 10 s if the router is slow to
    // see the lease run out) closes the cameras' sessions, which must
    // come back by themselves. (With zenoh's default 10 s lease, TCP holds
    // a 3 s cut and nothing needs recovering.)
    let mut during_cut = BTreeMap::new();
    let mut back_after = Duration::ZERO;
    let (mut cut_ns, mut restored_ns) = (0, 0);
    let (recording, report, published) =
        disturbed_run("partition", Topology::Star, Some(1000), |lab, routers| {
            let endpoint = routers.laptop_endpoint(lab);
            lab.set_link("cameras", false).unwrap();
            let cut = Instant::now();
            cut_ns = pwf_protocol::time::now_ns() as u64;
            // The router drops the cameras once their lease has run out, which
            // under load may take past the first look (a loaded CI has seen
            // over 6 s): look again until it has, keeping the link down for at
            // least 3 s and at most 10 s.
            std::thread::sleep(Duration::from_millis(1500));
            loop {
                during_cut = listed_on_laptop(lab, &endpoint);
                if !during_cut.contains_key("cam-side") || cut.elapsed() > Duration::from_secs(10) {
                    break;
                }
            }
            std::thread::sleep(Duration::from_secs(3).saturating_sub(cut.elapsed()));
            restored_ns = pwf_protocol::time::now_ns() as u64;
            lab.set_link("cameras", true).unwrap();
            // The cut cameras, not the whole rig: the protocol may end meanwhile.
            back_after = agents_listed(lab, &endpoint, &CAMERAS, Duration::from_secs(15));
        });
    // The cut closed the cut host's sessions: the router dropped a
    // camera's liveliness while the rest of the rig stayed. Not always
    // both cameras within the 10 s: a loaded CI once kept the side
    // camera's session (mid-way through receiving its 1280×720 frames)
    // listed after 10 s of a 1 s lease, while the overhead camera's was
    // dropped. The silence and the recovery below check the side camera.
    assert!(
        CAMERAS.iter().any(|c| !during_cut.contains_key(*c)) && during_cut.contains_key("arm"),
        "listed during the cut: {:?}",
        during_cut.keys()
    );
    // The cut was real: the side camera's frames stopped arriving for
    // about 3 s (receive times), though their capture times are regular.
    let longest_silence = longest_silence_ns(&recording, "pwf/lab1/cam-side/color");
    assert!(longest_silence > 2_500_000_000, "{longest_silence} ns");
    // The cameras came back by themselves: the run completed and they
    // are listed again.
    assert!(published.contains_key("cam-side") && published.contains_key("cam-overhead"));
    let (missed, recovered) = assert_accounted(&recording, &published);
    // What the cameras published while cut off fits in their 10 s
    // history: at most a frame or two of the wrist camera, sent into the
    // closing session, may be missed, and then it is counted.
    assert!(missed <= 2, "{missed} missed:\n{report}");
    // The lock-step cameras published nothing while cut off (the
    // conductor's ticks wait for them). The wrist camera went on: each
    // frame it captured while the link was down reached the recorder
    // only after the link was back, recovered from the camera's history.
    let wrist_in_cut: Vec<(u64, u64)> = recording
        .messages
        .iter()
        .filter(|m| m.topic == format!("pwf/lab1/{WRIST_CAMERA}/color"))
        .filter(|m| m.publish_time_ns > cut_ns + 100_000_000 && m.publish_time_ns < restored_ns)
        .map(|m| (m.publish_time_ns, m.log_time_ns))
        .collect();
    assert!(
        wrist_in_cut.len() >= 25,
        "{} wrist frames captured during the cut",
        wrist_in_cut.len()
    );
    assert!(
        wrist_in_cut
            .iter()
            .all(|&(_, received)| received > restored_ns),
        "a frame captured during the cut arrived before the link was back"
    );
    eprintln!(
        "partition: link down {:.2} s, cameras back {back_after:?} after it, side frames silent for {:.2} s; \
         {} wrist frames captured during the cut recovered from history, {missed} samples missed \
         (recorder's gap-fill count {recovered})",
        (restored_ns - cut_ns) as f64 * 1e-9,
        longest_silence as f64 * 1e-9,
        wrist_in_cut.len()
    );
}

#[test]
fn c_a_zenohd_restart_mid_run_is_survived_and_every_agent_back_within_5_s() {
    let mut back_after = Duration::ZERO;
    let (recording, report, published) =
        disturbed_run("restart", Topology::Star, None, |lab, routers| {
            // A crash: SIGKILL, then the same router started again.
            let Routers::Star(zenohd) = routers else {
                unreachable!("a star's run")
            };
            zenohd.restart_in(lab);
            back_after = agents_listed(
                lab,
                &routers.laptop_endpoint(lab),
                &disturbed_agents(),
                Duration::from_secs(5),
            );
        });
    assert!(back_after < Duration::from_secs(5), "{back_after:?}");
    let (missed, recovered) = assert_accounted(&recording, &published);
    assert_eq!(missed, 0, "{report}");
    eprintln!(
        "router restart: all agents back {back_after:?} after zenohd, \
         {recovered} samples recovered, {missed} missed"
    );
}

/// The longest time between two samples of `topic` reaching the recorder
/// (their receive times).
fn longest_silence_ns(recording: &Recording, topic: &str) -> u64 {
    let received: Vec<u64> = recording
        .messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| m.log_time_ns)
        .collect();
    received.windows(2).map(|w| w[1] - w[0]).max().unwrap()
}

/// The router interface laptops reach it by, as named in
/// deploy/zenohd-lan.json5's rule for viewers.
const VIEWER_INTERFACE: &str = "viewers0";

/// What a real-time run did with a laptop behind a 1 Mbit/s link tapping
/// everything.
struct SlowLaptop {
    recording: Recording,
    report: String,
    /// The laptop's `pwf tap --stats-only` output.
    tap: String,
}

/// A real-time run (1 food × 1 slice × 2 trials) across the lab, with the
/// laptop on a link of its own, limited to 1 Mbit/s, tapping `pwf/lab1/**`
/// from before the rig starts to after it ends, through deploy/'s
/// zenohd-lan.json5.
fn slow_laptop_run(test: &str) -> SlowLaptop {
    let dir = scratch(test);
    let _one = one_heavy_rig_at_a_time();
    let mut lab = Lab::new(test, &HOSTS).unwrap();
    let router_for_laptop = lab.give_own_link("laptop", VIEWER_INTERFACE).unwrap();
    lab.limit_rate_to("laptop", "1mbit").unwrap();
    let laptop_endpoint = format!("tcp/{router_for_laptop}:7447");
    let zenohd = Zenohd::start_in_with(&lab, &["-l".to_owned(), laptop_endpoint.clone()]);
    let recording = dir.join("lab1.mcap");
    let rig_file = dir.join("rig.toml");
    let rig = sim_rig(
        &zenohd.endpoint,
        None,
        &recording,
        protocol("apple", "1", 2, "1"),
        &PLACEMENT,
    );
    write_rig_file(&rig_file, &rig);
    let tap = LaptopTap::start(&lab, &laptop_endpoint);
    let mut hosts = start_agent_hosts(&lab, &rig_file, &dir);
    let control = start_control_host(&lab, &rig_file, &dir).join().unwrap();
    let report = String::from_utf8_lossy(&control.stdout).into_owned();
    assert!(
        control.status.success(),
        "the control host failed:\n{report}\n{}",
        String::from_utf8_lossy(&control.stderr)
    );
    for host in &mut hosts {
        assert_eq!(terminate(host).code(), Some(0), "an agent host failed");
    }
    let tap = tap.stop();
    SlowLaptop {
        recording: read(&recording),
        report,
        tap: String::from_utf8_lossy(&tap.stdout).into_owned(),
    }
}

/// The lossless streams of the arm and microphones.
const ARM_AND_MICS: [&str; 3] = [
    "pwf/lab1/arm/state",
    "pwf/lab1/mic-board/audio",
    "pwf/lab1/mic-hand/audio",
];

/// The number after `label` in `text` (`protocol done in 21.3 s`).
fn number_after(text: &str, label: &str) -> f64 {
    let at = text
        .find(label)
        .unwrap_or_else(|| panic!("no {label:?} in:\n{text}"));
    text[at + label.len()..]
        .split_whitespace()
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no number after {label:?} in:\n{text}"))
}

#[test]
fn f_a_laptop_behind_a_slow_link_neither_stalls_the_rig_nor_costs_it_a_sample() {
    // Measured without the viewer rule (zenohd given --cfg=qos/network:[]):
    // the router waits on the laptop's full queue for every lossless
    // sample, the arm's and microphones' samples stop reaching the
    // recorder for up to 3 s at a time, and 21 s of rig time take 219 s;
    // the laptop gets all of it, at its link's pace. See docs/recorder.md.
    let run = slow_laptop_run("slowlink");
    let report = &run.report;
    assert!(
        report.contains("complete: every published sample is in the recording"),
        "{report}"
    );
    // The rig kept to real time: the protocol took no longer than its
    // rig time plus the start and the drain.
    let protocol_s = number_after(report, "protocol done in ");
    let rig_s = number_after(report, "rig time ");
    assert!(protocol_s < rig_s + 10.0, "{report}");
    let totals = tap_totals(&run.tap);
    let recorded = run.recording.channels();
    for key in ARM_AND_MICS {
        // The recorder heard the arm and microphones without a stall.
        let silence_s = longest_silence_ns(&run.recording, key) as f64 * 1e-9;
        assert!(silence_s < 1.0, "{key}: silent for {silence_s:.3} s");
        // The link was too slow for the laptop: the router dropped what
        // did not fit (the laptop counts the gaps), and no more than it
        // was sent.
        let (samples, gaps) = totals[key];
        assert!(
            samples > 0 && gaps > 0 && samples + gaps <= recorded[key].count,
            "{key}: the laptop got {samples} samples with {gaps} gaps of {}:\n{}",
            recorded[key].count,
            run.tap
        );
        eprintln!(
            "slow laptop: {key}: longest silence at the recorder {silence_s:.3} s; \
             the laptop got {samples} of {} with {gaps} missing",
            recorded[key].count
        );
    }
    eprintln!("slow laptop: protocol {protocol_s:.1} s for {rig_s:.1} s of rig time");
}

/// `pwf ls` on the laptop with Zenoh config `config`.
fn ls_with(lab: &Lab, config: &std::path::Path) -> Output {
    pwf_on(lab, "laptop")
        .args(["ls", "--config"])
        .arg(config)
        .output()
        .unwrap()
}

/// The last lines of each log, for a failure's message: what the router
/// and the agents said before it.
fn log_tails(logs: &[std::path::PathBuf]) -> String {
    const LINES: usize = 40;
    logs.iter()
        .map(|log| {
            let text = std::fs::read_to_string(log).unwrap_or_else(|e| format!("({e})"));
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(LINES)..].join("\n");
            format!("--- the last {LINES} lines of {}:\n{tail}", log.display())
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// `python/tests/put_as.py` started on the laptop: `count` samples on
/// `key` as the identity of `config`. The puts run side by side, so that
/// all of them land while the run is still recording.
fn start_put_as(
    lab: &Lab,
    config: &std::path::Path,
    key: &str,
    count: u32,
    first_seq: u64,
) -> std::process::Child {
    lab.command("laptop", python())
        .arg(python_script("put_as.py"))
        .arg(config)
        .args([key, &count.to_string(), &first_seq.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn d_the_secured_rig_records_completely_and_refuses_whom_it_must() {
    let dir = scratch("secured");
    let _one = one_heavy_rig_at_a_time();
    let lab = Lab::new("secure", &HOSTS).unwrap();
    let recording = dir.join("lab1.mcap");
    let rig_file = dir.join("rig.toml");
    let tls = dir.join("tls");
    let endpoint = format!("quic/{}:7447", lab.router_ip());
    // Every agent with its own config from `pwf certs`.
    let configs = format!("{}/{{agent}}.json5", tls.display());
    let rig = sim_rig(
        &endpoint,
        Some(&configs),
        &recording,
        // At half speed: a 21 s run, long enough for the puts below to
        // land while it records, on a loaded machine too.
        protocol("apple", "1", 1, "0.5"),
        &PLACEMENT,
    );
    write_rig_file(&rig_file, &rig);
    run_ok(
        pwf()
            .args(["certs", "--rig-file"])
            .arg(&rig_file)
            .args([
                "--router-address",
                lab.router_ip(),
                "--viewer",
                "laptop",
                // No host of this lab has it: zenohd only has to accept
                // the rule beside the access control (test f runs it).
                "--viewer-interface",
                VIEWER_INTERFACE,
                "--out",
            ])
            .arg(&tls),
    );
    let _zenohd = Zenohd::start_secured_in(&lab, &tls.join("zenohd.json5"));
    let mut hosts = start_agent_hosts(&lab, &rig_file, &dir);
    let control = start_control_host(&lab, &rig_file, &dir);

    // The viewer lists every agent and taps the arm.
    let laptop = tls.join("laptop.json5");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let listing = String::from_utf8_lossy(&ls_with(&lab, &laptop).stdout).into_owned();
        if all_agents().all(|a| listing.contains(&format!("{a} ("))) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the viewer lists only:\n{listing}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // Denied at the router: the viewer's put on the arm's key, and the
    // arm's certificate publishing as the side camera. Allowed, as a
    // control that the puts do arrive: the arm publishing under its name.
    // They start as soon as every agent is up, well before the run ends.
    let puts = [
        start_put_as(&lab, &laptop, "pwf/lab1/arm/state", 20, 1_000_000),
        start_put_as(
            &lab,
            &tls.join("arm.json5"),
            "pwf/lab1/cam-side/color",
            20,
            1_000_000,
        ),
        start_put_as(&lab, &tls.join("arm.json5"), "pwf/lab1/arm/probe", 20, 0),
    ];
    run_ok(
        pwf_on(&lab, "laptop")
            .args([
                "tap",
                "pwf/lab1/arm/state",
                "--count",
                "100",
                "--stats-only",
                "--config",
            ])
            .arg(&laptop),
    );

    // Refused: no client certificate; a wrong password.
    let laptop_config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&laptop).unwrap()).unwrap();
    let variant = |name: &str, change: &dyn Fn(&mut serde_json::Value)| {
        let mut config = laptop_config.clone();
        change(&mut config);
        let path = dir.join(name);
        std::fs::write(&path, config.to_string()).unwrap();
        path
    };
    let no_certificate = variant("no-certificate.json5", &|c| {
        let tls = &mut c["transport"]["link"]["tls"];
        tls["enable_mtls"] = false.into();
        tls.as_object_mut().unwrap().remove("connect_certificate");
        tls.as_object_mut().unwrap().remove("connect_private_key");
    });
    let wrong_password = variant("wrong-password.json5", &|c| {
        c["transport"]["auth"]["usrpwd"]["password"] = "not-the-password".into();
    });
    for refused in [&no_certificate, &wrong_password] {
        let output = ls_with(&lab, refused);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{} connected", refused.display());
        assert!(stderr.contains("Unable to connect"), "{stderr}");
    }

    for put in puts {
        let output = put.wait_with_output().unwrap();
        assert!(
            output.status.success(),
            "put_as.py failed:\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    assert!(
        !control.is_finished(),
        "the run ended before the puts were all made: they would prove nothing"
    );

    let control = control.join().unwrap();
    let report = String::from_utf8_lossy(&control.stdout);
    assert!(
        control.status.success(),
        "the secured run failed:\n{report}\n{}\n{}",
        String::from_utf8_lossy(&control.stderr),
        log_tails(&[
            tls.join("zenohd.log"),
            dir.join("control/logs/recorder.log"),
            dir.join("control/logs/conductor.log"),
        ])
    );
    assert!(
        report.contains("complete: every published sample is in the recording"),
        "{report}"
    );
    for host in &mut hosts {
        assert_eq!(terminate(host).code(), Some(0), "an agent host failed");
    }
    let recording = read(&recording);
    let stats = recording.stats();
    for key in ["pwf/lab1/arm/state", "pwf/lab1/cam-side/color"] {
        let s = &stats[key];
        assert_eq!(
            (s.missed, s.malformed, s.duplicates),
            (0, 0, 0),
            "{key}: {s:?}"
        );
        let intruders = decoded(&recording)[key]
            .iter()
            .filter(|s| s.seq() >= 1_000_000)
            .count();
        assert_eq!(intruders, 0, "{key}");
    }
    assert_eq!(stats["pwf/lab1/arm/probe"].received, 20, "the control puts");
}

/// How a lab run's routers are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topology {
    /// One zenohd on the router host, which every agent joins.
    Star,
    /// A zenohd on each rig host, linked through the control room's (the
    /// hub), which that host's agents join on loopback
    /// (deploy/zenohd-mesh.json5).
    Mesh,
}

/// The rig hosts that run a router of their own in a mesh, in the order
/// they start: the first is the hub (the control room's), and each other
/// links to it alone (deploy/README.md says why not to every other).
const MESH_HOSTS: [&str; 3] = ["control", "arm-mics", "cameras"];

/// The mesh router the laptop joins: not the arm's, so that what it taps
/// of the arm crosses the mesh.
const LAPTOP_ROUTER: &str = "cameras";

/// The lab's routers, laid out as a [`Topology`] says.
enum Routers {
    Star(Zenohd),
    /// A router per mesh host, which runs until the run's end drops it.
    Mesh {
        routers: Vec<(&'static str, KillOnDrop)>,
        lease_ms: Option<u32>,
    },
}

impl Routers {
    /// Starts the routers; `lease_ms` as [`Zenohd::start_in_with_lease`].
    fn start(lab: &Lab, topology: Topology, lease_ms: Option<u32>) -> Self {
        match topology {
            Topology::Star => Routers::Star(Zenohd::start_in_with_lease(lab, lease_ms)),
            Topology::Mesh => Routers::Mesh {
                routers: MESH_HOSTS
                    .iter()
                    .map(|host| (*host, KillOnDrop(mesh_router(lab, host, lease_ms))))
                    .collect(),
                lease_ms,
            },
        }
    }

    /// A crash of the mesh router on `host` (SIGKILL), `while_down` done,
    /// and the same router started again: the routers it linked to must
    /// take it back, and those linked to it must reconnect.
    fn restart_mesh_router(&mut self, lab: &Lab, host: &str, while_down: impl FnOnce()) {
        let Routers::Mesh { routers, lease_ms } = self else {
            panic!("only a mesh has a router per host")
        };
        let (_, router) = routers
            .iter_mut()
            .find(|(h, _)| *h == host)
            .unwrap_or_else(|| panic!("{host} runs no mesh router"));
        router.kill();
        while_down();
        *router = KillOnDrop(mesh_router(lab, host, *lease_ms));
    }

    /// Where the rig's agents connect: the router host, or their own.
    fn agents_endpoint(&self) -> String {
        match self {
            Routers::Star(zenohd) => zenohd.endpoint.clone(),
            Routers::Mesh { .. } => "tcp/127.0.0.1:7447".into(),
        }
    }

    /// Where the laptop connects.
    fn laptop_endpoint(&self, lab: &Lab) -> String {
        match self {
            Routers::Star(zenohd) => zenohd.endpoint.clone(),
            Routers::Mesh { .. } => format!("tcp/{}:7447", lab.host(LAPTOP_ROUTER).ip),
        }
    }
}

/// zenohd on `host` with deploy/'s mesh config: listening on loopback for
/// the host's agents and on the lab network for the other routers, linked
/// to the hub unless it is the hub.
fn mesh_router(lab: &Lab, host: &str, lease_ms: Option<u32>) -> std::process::Child {
    let config = source_tree().join("deploy/zenohd-mesh.json5");
    let ip = &lab.host(host).ip;
    let mut command = lab.command(host, "zenohd");
    command.arg("-c").arg(config).args([
        "-l",
        "tcp/127.0.0.1:7447",
        "-l",
        &format!("tcp/{ip}:7447"),
    ]);
    if host != MESH_HOSTS[0] {
        command.args(["-e", &format!("tcp/{}:7447", lab.host(MESH_HOSTS[0]).ip)]);
    }
    if let Some(ms) = lease_ms {
        command.arg(format!("--cfg=transport/link/tx/lease:{ms}"));
    }
    let mut child = command
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("zenohd is not on PATH: .ci/run installs it");
    lab.wait_for_port(host, &mut child, 7447)
        .unwrap_or_else(|e| panic!("zenohd on {host}: {e:#}"));
    child
}

#[test]
fn g_a_mesh_of_three_routers_records_the_run_whole_and_a_laptop_at_one_taps_another_s_arm() {
    let mut tap = None;
    let (recording, report, published) =
        disturbed_run("mesh", Topology::Mesh, None, |lab, routers| {
            // The laptop joins the cameras' router; the arm and the
            // microphones publish behind the arm host's.
            let laptop = LaptopTap::start(lab, &routers.laptop_endpoint(lab));
            std::thread::sleep(Duration::from_secs(5));
            tap = Some(laptop.stop());
        });
    assert!(
        report.contains("complete: every published sample is in the recording"),
        "{report}"
    );
    let (missed, _) = assert_accounted(&recording, &published);
    assert_eq!(missed, 0, "{report}");
    let streams = decoded(&recording);
    assert_eq!(streams["pwf/lab1/analyzer/features"].len(), 2);
    // The recorder measured every agent's clock across the mesh.
    let offsets = recording.clock_offsets();
    let measured: Vec<&str> = offsets.agents().map(|(agent, _)| agent).collect();
    assert!(
        MEASURED_AGENTS.iter().all(|a| measured.contains(a)),
        "{measured:?}"
    );
    let tap = tap.unwrap();
    let text = String::from_utf8_lossy(&tap.stdout);
    let totals = tap_totals(&text);
    for key in [
        "pwf/lab1/arm/state",
        "pwf/lab1/mic-board/audio",
        "pwf/lab1/cam-side/color",
    ] {
        let (samples, gaps) = totals.get(key).copied().unwrap_or_default();
        assert!(samples > 0 && gaps == 0, "{key} on the laptop:\n{text}");
    }
    // 5 s of the arm's 1 kHz state, through two routers.
    assert!(totals["pwf/lab1/arm/state"].0 >= 3000, "{text}");
}

#[test]
fn h_a_3_s_cut_between_routers_leaves_each_side_working_and_nothing_uncounted() {
    let mut own_side = BTreeMap::new();
    let mut far_side = BTreeMap::new();
    let (recording, report, published) =
        disturbed_run("mesh-cut", Topology::Mesh, Some(1000), |lab, routers| {
            // The arm host and its router lose the lab network.
            lab.set_link("arm-mics", false).unwrap();
            let cut = Instant::now();
            std::thread::sleep(Duration::from_millis(2000));
            // Each side keeps working: the arm host's own router still
            // lists its agents, the laptop's side the others'.
            own_side = listed_on(lab, "arm-mics", "tcp/127.0.0.1:7447");
            far_side = listed_on_laptop(lab, &routers.laptop_endpoint(lab));
            std::thread::sleep(Duration::from_secs(3).saturating_sub(cut.elapsed()));
            lab.set_link("arm-mics", true).unwrap();
            agents_listed(
                lab,
                &routers.laptop_endpoint(lab),
                &["arm", "mic-board", "mic-hand"],
                Duration::from_secs(15),
            );
        });
    for agent in ["arm", "mic-board", "mic-hand"] {
        assert!(own_side.contains_key(agent), "{agent}: {own_side:?}");
        assert!(!far_side.contains_key(agent), "{agent}: {far_side:?}");
    }
    for agent in ["cam-side", "recorder", "conductor"] {
        assert!(far_side.contains_key(agent), "{agent}: {far_side:?}");
    }
    let (missed, recovered) = assert_accounted(&recording, &published);
    eprintln!("mesh cut: {missed} samples missed (counted), {recovered} recovered\n{report}");
}

#[test]
fn i_a_mesh_router_restarted_mid_run_is_taken_back_while_the_others_carry_on() {
    // The arm machine's router: the 1 kHz arm's and the microphones', which
    // the hub must take back, and through it the cameras' router.
    const RESTARTED: &str = "arm-mics";
    let mut while_down = BTreeMap::new();
    let mut back_after = Duration::ZERO;
    let mut restarted_back_after = Duration::ZERO;
    let (recording, report, published) =
        disturbed_run("mesh-restart", Topology::Mesh, None, |lab, routers| {
            let down = Instant::now();
            // The cameras' router still carries the cameras and the control
            // room, once it has seen the arm machine's agents go (at once:
            // the crash closed the links).
            routers.restart_mesh_router(lab, RESTARTED, || loop {
                while_down = listed_on(lab, "cameras", "tcp/127.0.0.1:7447");
                if !while_down.contains_key("arm") || down.elapsed() > Duration::from_secs(5) {
                    break;
                }
            });
            agents_listed(
                lab,
                &routers.laptop_endpoint(lab),
                &disturbed_agents(),
                Duration::from_secs(15),
            );
            back_after = down.elapsed();
            // And a laptop at the restarted router sees the whole rig.
            let at_restarted = format!("tcp/{}:7447", lab.host(RESTARTED).ip);
            agents_listed(
                lab,
                &at_restarted,
                &disturbed_agents(),
                Duration::from_secs(15),
            );
            restarted_back_after = down.elapsed();
        });
    for agent in [
        "cam-side",
        "cam-overhead",
        "recorder",
        "conductor",
        "analyzer",
    ] {
        assert!(while_down.contains_key(agent), "{agent}: {while_down:?}");
    }
    for agent in ["arm", "mic-board", "mic-hand"] {
        assert!(!while_down.contains_key(agent), "{agent}: {while_down:?}");
    }
    assert!(
        report.contains("complete: every published sample is in the recording"),
        "{report}"
    );
    let (missed, recovered) = assert_accounted(&recording, &published);
    assert_eq!(missed, 0, "{report}");
    eprintln!(
        "mesh router restart: every agent back {back_after:?} after {RESTARTED}'s router went down \
         (at that router: {restarted_back_after:?}), \
         {recovered} samples recovered, {missed} missed"
    );
}
