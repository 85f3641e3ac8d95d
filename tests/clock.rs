//! Clock offsets: every agent answers `@time`, the recorder measures each
//! agent's offset every few seconds and records it, and `pwf clock` and
//! `pwf info` show them. Agents are given a known skew with the test-only
//! `--clock-skew-ms`, which the measurements must find.

use std::process::Stdio;

use crate::common::*;
use pwf_protocol::codec::AnySample;

/// A simulated agent's rig clock at the start (the default `--epoch-ns`).
const EPOCH_NS: i64 = 1_767_225_600_000_000_000;
const TOLERANCE_NS: i64 = 2_000_000;

#[test]
fn a_skewed_agent_s_offset_is_measured_within_2_ms_recorded_and_shown() {
    let dir = scratch("clock");
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let out = dir.join("clock.mcap");
    let mut recorder = start_recorder(&out, &zenohd.endpoint, "recorder");
    let skewed = [("mic-board", 250.0), ("arm", -40.0)];
    let mut agents: Vec<_> = skewed
        .iter()
        .map(|(name, skew_ms)| {
            let kind = if name.starts_with("mic") {
                "mic"
            } else {
                "arm"
            };
            spawn_pwf(
                &[
                    "agent",
                    kind,
                    "--name",
                    name,
                    "--clock-skew-ms",
                    &skew_ms.to_string(),
                ],
                &zenohd.endpoint,
                Stdio::inherit(),
            )
        })
        .collect();
    for (name, _) in &skewed {
        wait_until(name, || status(&session, name).is_some());
    }
    // Ten 10 ms audio chunks on the mic's (skewed) capture clock.
    tick(&session, "mic-board", EPOCH_NS + 100_000_000);

    // Three rounds of measurements of both agents: about 4 s.
    let offsets_key = "pwf/lab1/recorder/clock_offsets";
    wait_until("three rounds of clock offsets", || {
        status(&session, "recorder").and_then(|c| c.get(offsets_key).copied()) >= Some(6)
    });
    let clock = run_ok(pwf().arg("clock").args(on_router(&zenohd.endpoint)));
    let clock = String::from_utf8_lossy(&clock.stdout).into_owned();
    assert_eq!(terminate(&mut recorder).code(), Some(0));
    for agent in &mut agents {
        assert_eq!(terminate(agent).code(), Some(0));
    }

    // `pwf clock`: one line per agent, offset in ms.
    for (name, skew_ms) in skewed {
        let line = clock
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no line for {name}:\n{clock}"));
        let offset_ms: f64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(
            (offset_ms - skew_ms).abs() <= 2.0,
            "pwf clock: {line}\n{clock}"
        );
    }

    // The recording: every measurement within 2 ms of the skew.
    let recording = read(&out);
    let offsets = recording.clock_offsets();
    for (name, skew_ms) in skewed {
        let skew_ns = (skew_ms * 1e6) as i64;
        let series = offsets
            .agents()
            .find(|(agent, _)| agent == &name)
            .unwrap_or_else(|| panic!("{name} was never measured"))
            .1;
        assert!(series.len() >= 3, "{name}: {series:?}");
        for m in series {
            assert!(
                (m.offset_ns - skew_ns).abs() <= TOLERANCE_NS,
                "{name}: {m:?}"
            );
        }
    }
    assert_eq!(recording.stats()[offsets_key].missed, 0);

    // The skew moved the capture times; the offsets move them back.
    let audio = &decoded(&recording)["pwf/lab1/mic-board/audio"];
    assert_eq!(audio.len(), 10);
    for (k, chunk) in audio.iter().enumerate() {
        let AnySample::AudioChunk(chunk) = chunk else {
            panic!("not audio")
        };
        let captured = EPOCH_NS + k as i64 * 10_000_000;
        assert_eq!(chunk.t_ns, captured + 250_000_000, "chunk {k}");
        let aligned = offsets.to_recorder_clock("mic-board", chunk.t_ns).unwrap();
        assert!((aligned - captured).abs() <= TOLERANCE_NS, "chunk {k}");
    }

    // pwf's Python reader moves them by the same rule, to the nanosecond.
    let by_python = run_ok(
        std::process::Command::new(python())
            .arg(python_script("aligned_times.py"))
            .arg(&out)
            .arg("pwf/lab1/mic-board/audio"),
    );
    let times: Vec<(i64, i64)> = serde_json::from_slice(&by_python.stdout).unwrap();
    let expected: Vec<(i64, i64)> = audio
        .iter()
        .map(|chunk| {
            let t_ns = chunk.t_ns();
            (t_ns, offsets.to_recorder_clock("mic-board", t_ns).unwrap())
        })
        .collect();
    assert_eq!(times, expected);

    // `pwf info` shows the offsets per agent.
    let info = run_ok(pwf().arg("info").arg(&out));
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.contains("clock offsets (agent clock − recorder clock"),
        "{info}"
    );
    let mic = info
        .lines()
        .find(|l| l.starts_with("mic-board "))
        .unwrap_or_else(|| panic!("no mic-board offsets in:\n{info}"));
    let median_ms: f64 = mic.split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!((median_ms - 250.0).abs() <= 2.0, "{mic}");
}
