//! Rig files: one rig split over hosts, each started by its own
//! `pwf rig up --rig-file FILE --host NAME`, through a real zenohd.

use std::process::Stdio;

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
