//! Rig files: one rig split over hosts, each started by its own
//! `pwf rig up --rig-file FILE --host NAME`, through a real zenohd.

use std::process::Stdio;

use pwf_protocol::codec;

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
    std::fs::write(
        &rig_file,
        sim_rig_file(
            &zenohd.endpoint,
            None,
            &recording,
            &protocol_toml("apple,carrot", "1,2", 1, "max"),
            &hosts,
        ),
    )
    .unwrap();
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
fn a_program_of_the_users_own_joins_from_the_rig_file_and_is_recorded_whole() {
    // examples/force_torque.rs of the agent SDK: built outside pwf's binary,
    // with a message type pwf does not know, started as `kind = "exec"`.
    let force_torque = example_binary("force_torque");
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
        ],
    )];
    let rig = sim_rig_file(
        &zenohd.endpoint,
        None,
        &recording,
        &protocol_toml("apple", "1", 1, "max"),
        &hosts,
    ) + &format!("ft = {{ kind = \"exec\", command = [{force_torque:?}] }}\n");
    std::fs::write(&rig_file, rig).unwrap();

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
    let key = "pwf/lab1/ft/wrench";
    let stats = &recorded.stats()[key];
    assert_eq!(stats.schema.as_deref(), Some("pwf.Wrench/1"));
    assert_eq!((stats.missed, stats.malformed), (0, 0), "{stats:?}");
    let seqs: Vec<u64> = recorded
        .messages
        .iter()
        .filter(|m| m.topic == key)
        .map(|m| codec::peek_seq(&m.data).expect("an envelope"))
        .collect();
    assert!(seqs.len() > 100, "{} wrenches", seqs.len());
    assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>());
    // The file describes the type with the schema the agent's manifest gave.
    let schema = &recorded.schemas["pwf.Wrench/1"];
    assert!(
        schema.contains("force_n") && schema.contains("torque_nm"),
        "{schema}"
    );
    let manifest = &recorded.metadata["pwf.agent.ft"]["manifest"];
    assert!(manifest.contains("\"kind\":\"force-torque\""), "{manifest}");
    assert!(dir.join("logs/ft.log").exists());

    // Python reads the type it was never told of, by its envelope.
    let python = run_ok(
        std::process::Command::new(python())
            .arg(python_script("read_mcap.py"))
            .arg(&recording),
    );
    let counts: std::collections::BTreeMap<String, usize> =
        serde_json::from_slice(&python.stdout).unwrap();
    assert_eq!(counts[key], seqs.len());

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
        status(&session, "copier").and_then(|c| c.get(key).copied()) == Some(seqs.len() as u64)
    });
    assert_eq!(terminate(&mut copier.0).code(), Some(0));
    let copied = read(&copy);
    assert_eq!(copied.stats()[key].received, seqs.len() as u64);
    assert_eq!(
        copied.schemas["pwf.Wrench/1"], *schema,
        "the file's schema, replayed"
    );
}
