//! Rig files: one rig split over hosts, each started by its own
//! `pwf rig up --rig-file FILE --host NAME`, through a real zenohd.

use std::process::Stdio;

use std::collections::BTreeMap;

use pwf::rig::AgentDef;
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::messages::{Action, EventKind};
use pwf_recorder::read::Recording;

use crate::common::*;

#[test]
fn a_rig_split_over_two_hosts_records_completely() {
    let dir = scratch("rig-file");
    let zenohd = Zenohd::start();
    let recording = dir.join("lab1.mcap");
    let rig_file = dir.join("rig.toml");
    // The sensors on one host; the recorder, analyzer and conductor on the other.
    let hosts: [(&str, &[&str]); 2] = [
        (
            "sensors",
            &["arm", "cam-overhead", "cam-side", "mic-board", "mic-hand"],
        ),
        ("control", &["conductor", "analyzer", "recorder"]),
    ];
    write_rig_file(
        &rig_file,
        &sim_rig(
            &zenohd.endpoint,
            None,
            &recording,
            protocol("apple,carrot", "1,2", 1, "max"),
            &hosts,
        ),
    );
    let mut sensors = pwf()
        .args(["rig", "up", "--rig-file"])
        .arg(&rig_file)
        .args(["--host", "sensors", "--out"])
        .arg(dir.join("sensors"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let control = run_ok(
        pwf()
            .args(["rig", "up", "--rig-file"])
            .arg(&rig_file)
            .args(["--host", "control", "--out"])
            .arg(dir.join("control")),
    );
    let report = String::from_utf8_lossy(&control.stdout);
    assert!(
        report.contains("complete: every published sample is in the recording"),
        "{report}"
    );
    // The sensors' host runs until stopped, then stops its agents cleanly.
    assert_eq!(terminate(&mut sensors).code(), Some(0));
    for agent in ["arm", "cam-overhead", "cam-side", "mic-board", "mic-hand"] {
        assert!(
            dir.join(format!("sensors/logs/{agent}.log")).exists(),
            "{agent}"
        );
    }

    let recorded = read(&recording);
    let streams = decoded(&recorded);
    let topics: Vec<&str> = streams.keys().map(String::as_str).collect();
    assert_eq!(topics, SIM_TOPICS);
    for (topic, stats) in recorded.stats() {
        assert_eq!((stats.missed, stats.malformed), (0, 0), "{topic}");
    }
    assert_eq!(streams["pwf/lab1/analyzer/features"].len(), 4);
}

#[test]
fn the_shipped_rig_files_start_every_host() {
    let deploy = source_tree().join("deploy/rigs");
    let mut checked = 0;
    for entry in std::fs::read_dir(&deploy).unwrap() {
        let path = entry.unwrap().path();
        // `rig check` reads the file and checks every agent's command line
        // of the host, as `rig up` would, but starts nothing.
        let text = std::fs::read_to_string(&path).unwrap();
        let rig: toml::Table = toml::from_str(&text).unwrap();
        for host in rig["hosts"].as_table().unwrap().keys() {
            let output = pwf()
                .args(["rig", "check", "--rig-file"])
                .arg(&path)
                .args(["--host", host])
                .output()
                .unwrap();
            assert!(
                output.status.success(),
                "{} --host {host}: {}",
                path.display(),
                String::from_utf8_lossy(&output.stderr)
            );
            checked += 1;
        }
    }
    assert!(checked >= 4, "only {checked} hosts in {}", deploy.display());
}

#[test]
fn programs_of_the_users_own_in_rust_and_python_join_from_the_rig_file_and_are_recorded_whole() {
    // A force-torque agent twice, each with a message type pwf does not
    // know, started as `kind = "exec"`: examples/force_torque.rs of the
    // Rust SDK, built outside pwf's binary, and python/examples/
    // force_torque.py of the Python package.
    let force_torque = example_binary("force_torque");
    // And examples/gel_sensor.rs, on the rig's lock-step clock.
    let gel_sensor = example_binary("gel_sensor");
    let python = python();
    let python_agent = source_tree().join("python/examples/force_torque.py");
    let dir = scratch("exec-agent");
    let zenohd = Zenohd::start();
    let recording = dir.join("lab1.mcap");
    let rig_file = dir.join("rig.toml");
    let hosts: [(&str, &[&str]); 1] = [(
        "lab",
        &[
            "arm",
            "cam-overhead",
            "cam-side",
            "mic-board",
            "mic-hand",
            "conductor",
            "analyzer",
            "recorder",
            "ft",
            "ft-py",
            "gel",
        ],
    )];
    let mut rig = sim_rig(
        &zenohd.endpoint,
        None,
        &recording,
        protocol("apple", "1", 1, "max"),
        &hosts,
    );
    let path = |p: &std::path::Path| p.to_str().expect("a UTF-8 path").to_owned();
    let commands = [
        ("ft", vec![path(&force_torque)]),
        ("ft-py", vec![path(&python), path(&python_agent)]),
    ];
    for (name, command) in commands {
        let command: Vec<&str> = command.iter().map(String::as_str).collect();
        rig.agents
            .insert(name.to_owned(), AgentDef::exec(&command, false));
    }
    let gel = AgentDef::exec(&[&path(&gel_sensor)], true);
    rig.agents.insert("gel".to_owned(), gel);
    write_rig_file(&rig_file, &rig);

    let checked = run_ok(
        pwf()
            .args(["rig", "check", "--rig-file"])
            .arg(&rig_file)
            .args(["--host", "lab"]),
    );
    let checked = String::from_utf8_lossy(&checked.stdout);
    assert!(
        checked.contains(&format!(
            "PWF_RIG=lab1 PWF_MODE=client PWF_CONNECT={} PWF_AGENT=ft {}",
            zenohd.endpoint,
            force_torque.display()
        )),
        "{checked}"
    );
    let up = run_ok(
        pwf()
            .args(["rig", "up", "--rig-file"])
            .arg(&rig_file)
            .args(["--host", "lab", "--out"])
            .arg(&*dir),
    );
    let report = String::from_utf8_lossy(&up.stdout);
    assert!(
        report.contains("complete: every published sample is in the recording"),
        "{report}"
    );

    let recorded = read(&recording);
    let mut seqs = BTreeMap::new();
    let mut schemas = BTreeMap::new();
    for agent in ["ft", "ft-py"] {
        let key = format!("pwf/lab1/{agent}/wrench");
        let stats = &recorded.stats()[&key];
        assert_eq!(stats.schema.as_deref(), Some("pwf.Wrench/1"));
        assert_eq!((stats.missed, stats.malformed), (0, 0), "{key}: {stats:?}");
        let of_key: Vec<u64> = recorded
            .messages
            .iter()
            .filter(|m| m.topic == key)
            .map(|m| codec::peek_seq(&m.data).expect("an envelope"))
            .collect();
        assert!(of_key.len() > 100, "{} wrenches on {key}", of_key.len());
        assert_eq!(of_key, (0..of_key.len() as u64).collect::<Vec<_>>());
        let manifest: serde_json::Value =
            serde_json::from_str(&recorded.metadata[&format!("pwf.agent.{agent}")]["manifest"])
                .unwrap();
        assert_eq!(manifest["kind"], "force-torque");
        let schema = manifest["streams"][0]["json_schema"].as_str().unwrap();
        assert!(
            schema.contains("force_n") && schema.contains("torque_nm"),
            "{schema}"
        );
        assert!(dir.join(format!("logs/{agent}.log")).exists());
        seqs.insert(agent, of_key);
        schemas.insert(agent, schema.to_owned());
    }
    let key = "pwf/lab1/ft/wrench";
    // Both agents' wrenches are `pwf.Wrench/1`, each described in the file
    // by the schema its own manifest gave.
    assert!(
        schemas
            .values()
            .any(|s| *s == recorded.schemas["pwf.Wrench/1"]),
        "{}",
        recorded.schemas["pwf.Wrench/1"]
    );

    // Python reads the type it was never told of, by its envelope.
    let counts = run_ok(
        std::process::Command::new(&python)
            .arg(python_script("read_mcap.py"))
            .arg(&recording),
    );
    let counts: BTreeMap<String, usize> = serde_json::from_slice(&counts.stdout).unwrap();
    assert_eq!(counts[key], seqs["ft"].len());

    // pwf's Python reader finds each trial with what pwf's own reader holds.
    let read_trials = run_ok(
        std::process::Command::new(&python)
            .arg(python_script("read_trials.py"))
            .args([recording.as_os_str(), "pwf/lab1/ft-py/wrench".as_ref()]),
    );
    let by_python: serde_json::Value = serde_json::from_slice(&read_trials.stdout).unwrap();
    let trials = by_python["trials"].as_array().unwrap();
    let windows = trial_windows(&recorded);
    let arm_times: Vec<i64> = recorded
        .messages
        .iter()
        .filter(|m| m.topic == "pwf/lab1/arm/state")
        .map(|m| codec::peek_header(&m.data).unwrap().t_ns)
        .collect();
    assert_eq!(trials.len(), windows.len(), "{by_python}");
    for (trial, (id, (start, end))) in trials.iter().zip(&windows) {
        assert_eq!(trial["id"], *id);
        let arm = arm_times
            .iter()
            .filter(|t| (*start..=*end).contains(*t))
            .count();
        assert_eq!(trial["arm"], arm, "{trial}");
        assert_eq!(trial["food"], "apple");
        assert!(trial["arm_z_min_m"].as_f64().unwrap() < 0.05, "{trial}");
        assert!(
            trial["audio_frames"]["pwf/lab1/mic-board/audio"]
                .as_u64()
                .unwrap()
                > 48_000
        );
        assert_eq!(
            trial["frames"]["pwf/lab1/cam-overhead/color"]
                .as_array()
                .unwrap()
                .len(),
            2
        );
    }
    assert_eq!(by_python["wrench_rows"], seqs["ft-py"].len());
    assert_eq!(by_python["wrench_seq_gaps"], 0);
    assert_eq!(
        by_python["wrench_columns"],
        serde_json::json!([
            "force_n_0",
            "force_n_1",
            "force_n_2",
            "torque_nm_0",
            "torque_nm_1",
            "torque_nm_2"
        ])
    );
    assert_eq!(by_python["dataset"], windows.len());
    assert_eq!(by_python["manifest_kind"], "force-torque");

    // The ticked agent published on the rig clock's 100 Hz grid from its
    // epoch, through the whole run, pressed exactly while the arm pushed.
    let pressures: Vec<(i64, f64)> = recorded
        .messages
        .iter()
        .filter(|m| m.topic == "pwf/lab1/gel/pressure")
        .map(|m| {
            let sample: pwf_protocol::Sample<Pressure> =
                ciborium::from_reader(&m.data[..]).unwrap();
            (sample.t_ns, sample.body.kpa)
        })
        .collect();
    assert_eq!(recorded.stats()["pwf/lab1/gel/pressure"].missed, 0);
    let times: Vec<i64> = pressures.iter().map(|p| p.0).collect();
    let grid: Vec<i64> = (0..times.len() as i64)
        .map(|k| RIG_EPOCH_NS + k * 10_000_000)
        .collect();
    assert_eq!(times, grid, "on the 100 Hz grid from the epoch");
    let (_, (_, trial_end)) = windows.last().unwrap();
    assert!(*times.last().unwrap() >= trial_end - 10_000_000);
    for (start, end) in action_windows(&recorded, Action::Push) {
        let pushed = pressures
            .iter()
            .filter(|(t, _)| (start + TICK_NS..end - TICK_NS).contains(t));
        assert!(pushed.clone().count() > 10);
        assert!(
            pushed.clone().all(|(_, kpa)| *kpa == 12.5),
            "pressed while pushing"
        );
    }
    assert_eq!(pressures[0].1, 0.0, "not pressed before the first action");

    // Played back into another recorder, it keeps its schema.
    let copy = dir.join("copy.mcap");
    let mut copier = KillOnDrop(start_recorder(&copy, &zenohd.endpoint, "copier"));
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("the copier", || status(&session, "copier").is_some());
    let recording_path = recording.to_str().unwrap();
    let mut play = vec![
        "play",
        recording_path,
        "--max",
        "--topics",
        "pwf/lab1/ft/**",
    ];
    play.extend(on_router(&zenohd.endpoint));
    run_ok(pwf().args(&play));
    wait_until("the copied wrenches", || {
        status(&session, "copier").and_then(|c| c.get(key).copied())
            == Some(seqs["ft"].len() as u64)
    });
    assert_eq!(terminate(&mut copier.0).code(), Some(0));
    let copied = read(&copy);
    assert_eq!(copied.stats()[key].received, seqs["ft"].len() as u64);
    assert_eq!(
        copied.schemas["pwf.Wrench/1"], schemas["ft"],
        "the file's schema of the Rust agent's wrenches, replayed"
    );
}

/// Longest step of the conductor's ticks at `--speed max`, ns: a sample
/// within one of an action's start or end may be in a tick of the action
/// before or after.
const TICK_NS: i64 = pwf_agents::conductor::MAX_SPEED_TICK_NS;

/// The default epoch of the simulated rig clock (`--epoch-ns`).
const RIG_EPOCH_NS: i64 = 1_767_225_600_000_000_000;

/// A sample of `agent/examples/gel_sensor.rs`.
#[derive(serde::Deserialize)]
struct Pressure {
    kpa: f64,
}

/// Each run of `action`, from the conductor's events: (start, end) ns.
fn action_windows(recording: &Recording, action: Action) -> Vec<(i64, i64)> {
    let mut windows = Vec::new();
    for message in recording
        .messages
        .iter()
        .filter(|m| m.topic == "pwf/lab1/events")
    {
        let Ok(AnySample::Event(event)) = AnySample::decode(&message.schema, &message.data) else {
            panic!("an event that does not decode");
        };
        match (event.body.kind, event.body.action) {
            (EventKind::ActionStart, Some(a)) if a == action => {
                windows.push((event.t_ns, i64::MAX))
            }
            (EventKind::ActionEnd, Some(a)) if a == action => {
                windows.last_mut().expect("an action that started").1 = event.t_ns;
            }
            _ => {}
        }
    }
    windows
}

/// Each trial's id and capture-time span, from the conductor's events.
fn trial_windows(recording: &Recording) -> Vec<(String, (i64, i64))> {
    let mut windows: Vec<(String, (i64, i64))> = Vec::new();
    let events = recording
        .messages
        .iter()
        .filter(|m| m.topic == "pwf/lab1/events");
    for message in events {
        let Ok(AnySample::Event(event)) = AnySample::decode(&message.schema, &message.data) else {
            panic!("an event that does not decode");
        };
        let Some(trial) = &event.body.trial else {
            continue;
        };
        match event.body.kind {
            EventKind::TrialStart => windows.push((trial.id.clone(), (event.t_ns, i64::MAX))),
            EventKind::TrialEnd => {
                let window = windows.iter_mut().find(|w| w.0 == trial.id).unwrap();
                window.1 .1 = event.t_ns;
            }
            _ => {}
        }
    }
    windows
}
