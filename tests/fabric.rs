//! The fabric end to end: every agent, the recorder and the conductor as
//! separate processes through a real zenohd, then the recording checked.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use crate::common::*;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{Action, EventKind};
use pwf_recorder::read::Recording;

/// One 2 foods × 2 slices × 2 trials run at `--speed max` through zenohd,
/// shared by the tests of this file: its directory, kept in the static, is
/// never removed.
fn recorded_run() -> &'static (Scratch, Recording) {
    static RUN: OnceLock<(Scratch, Recording)> = OnceLock::new();
    RUN.get_or_init(|| {
        let protocol = [
            "--foods",
            "apple,carrot",
            "--slices",
            "1,2",
            "--trials",
            "2",
            "--speed",
            "max",
        ];
        recorded_sim_run("fabric", &protocol)
    })
}

#[test]
fn every_stream_is_recorded_with_contiguous_seq_from_zero_and_nothing_missed() {
    let (_, recording) = recorded_run();
    let streams = decoded(recording);
    let topics: Vec<&str> = streams.keys().map(String::as_str).collect();
    assert_eq!(topics, SIM_TOPICS);
    assert_complete(recording, &streams);
}

fn run_span_ns(streams: &BTreeMap<String, Vec<AnySample>>) -> (i64, i64) {
    let events = &streams["pwf/lab1/events"];
    let at = |kind| {
        events
            .iter()
            .find_map(|e| match e {
                AnySample::Event(s) if s.body.kind == kind => Some(s.t_ns),
                _ => None,
            })
            .unwrap()
    };
    (at(EventKind::RunStart), at(EventKind::RunEnd))
}

#[test]
fn arm_state_is_1_khz_and_audio_48_khz_over_the_whole_run() {
    let (_, recording) = recorded_run();
    let streams = decoded(recording);
    let (start, end) = run_span_ns(&streams);
    let run_ms = (end - start) / 1_000_000;
    let arm = &streams["pwf/lab1/arm/state"];
    assert_eq!(
        arm.len() as i64,
        run_ms + 1,
        "one arm sample per ms, both ends included"
    );
    for pair in arm.windows(2) {
        assert_eq!(pair[1].t_ns() - pair[0].t_ns(), 1_000_000);
    }
    for mic in ["pwf/lab1/mic-board/audio", "pwf/lab1/mic-hand/audio"] {
        let mut next_frame = 0;
        let mut frames = 0i64;
        for chunk in &streams[mic] {
            let AnySample::AudioChunk(s) = chunk else {
                panic!("{mic} holds {chunk:?}")
            };
            assert_eq!(s.body.sample_rate_hz, 48_000);
            assert_eq!(
                s.body.first_frame, next_frame,
                "{mic}: frames not contiguous"
            );
            next_frame += s.body.frames() as u64;
            frames += s.body.frames() as i64;
        }
        let expected = 48_000 * (end - start) / 1_000_000_000;
        assert!(
            (frames - expected).abs() <= 480,
            "{mic}: {frames} frames, expected {expected} ± 480"
        );
    }
}

#[test]
fn every_action_is_bracketed_by_start_and_end_inside_its_trial() {
    let (_, recording) = recorded_run();
    let streams = decoded(recording);
    let mut trials: BTreeMap<String, Vec<(EventKind, Option<Action>, i64)>> = BTreeMap::new();
    for e in &streams["pwf/lab1/events"] {
        let AnySample::Event(s) = e else { panic!() };
        if let Some(trial) = &s.body.trial {
            trials
                .entry(trial.id.clone())
                .or_default()
                .push((s.body.kind, s.body.action, s.t_ns));
        }
    }
    assert_eq!(trials.len(), 8, "2 foods × 2 slices × 2 trials");
    for (id, events) in &trials {
        assert_eq!(events.first().unwrap().0, EventKind::TrialStart, "{id}");
        assert_eq!(events.last().unwrap().0, EventKind::TrialEnd, "{id}");
        let (trial_start, trial_end) = (events.first().unwrap().2, events.last().unwrap().2);
        let inner = &events[1..events.len() - 1];
        assert_eq!(inner.len(), 2 * Action::PROTOCOL.len(), "{id}");
        for (pair, action) in inner.chunks(2).zip(Action::PROTOCOL) {
            assert_eq!(
                (pair[0].0, pair[0].1),
                (EventKind::ActionStart, Some(action)),
                "{id}"
            );
            assert_eq!(
                (pair[1].0, pair[1].1),
                (EventKind::ActionEnd, Some(action)),
                "{id}"
            );
            assert!(
                trial_start <= pair[0].2 && pair[0].2 < pair[1].2 && pair[1].2 <= trial_end,
                "{id} {action:?}"
            );
        }
    }
}

#[test]
fn channels_carry_json_schemas_and_the_file_carries_rig_and_run_metadata() {
    let (_, recording) = recorded_run();
    for name in [
        "pwf.ArmState/1",
        "pwf.Image/1",
        "pwf.AudioChunk/1",
        "pwf.Event/1",
        "pwf.SimTick/1",
    ] {
        let schema = recording
            .schemas
            .get(name)
            .unwrap_or_else(|| panic!("no schema {name}"));
        let json: serde_json::Value = serde_json::from_str(schema).unwrap();
        assert!(json["properties"]["body"].is_object(), "{name}");
    }
    for name in [
        "pwf.run",
        "pwf.stats",
        "pwf.agent.arm",
        "pwf.agent.mic-board",
        "pwf.agent.conductor",
    ] {
        assert!(
            recording.metadata.contains_key(name),
            "no metadata {name}: {:?}",
            recording.metadata.keys()
        );
    }
    let manifest = &recording.metadata["pwf.agent.arm"]["manifest"];
    assert!(manifest.contains("pwf/lab1/arm/state"), "{manifest}");
}

#[test]
fn every_agent_s_clock_is_measured_and_on_one_machine_agrees_within_half_a_round_trip() {
    assert_one_clock(&recorded_run().1);
}

#[test]
fn python_mcap_reader_decodes_every_message_with_cbor2() {
    let (dir, recording) = recorded_run();
    let counts: BTreeMap<String, u64> =
        serde_json::from_value(python_json("read_mcap.py", &dir.join("lab1.mcap"))).unwrap();
    let expected: BTreeMap<String, u64> = recording
        .channels()
        .into_iter()
        .map(|(k, c)| (k, c.count))
        .collect();
    assert_eq!(counts, expected);
}

#[test]
fn foxglove_views_decode_in_python_as_the_samples_they_show() {
    let (dir, recording) = recorded_run();
    let report = python_json("read_foxglove.py", &dir.join("lab1.mcap"));
    assert_eq!(report["problems"], serde_json::json!([]), "{report}");
    // Every stream Foxglove can show has its view, a message per sample.
    let channels = recording.channels();
    let views = [
        (
            "pwf/lab1/cam-overhead/color",
            "",
            "foxglove.CompressedImage",
        ),
        ("pwf/lab1/cam-overhead/depth", "", "foxglove.RawImage"),
        ("pwf/lab1/cam-side/color", "", "foxglove.CompressedImage"),
        ("pwf/lab1/mic-board/audio", "", "foxglove.RawAudio"),
        ("pwf/lab1/mic-hand/audio", "", "foxglove.RawAudio"),
        ("pwf/lab1/arm/state", "/tf", "foxglove.FrameTransform"),
        ("pwf/lab1/arm/state", "/joints", "foxglove.JointStates"),
        ("pwf/lab1/events", "", "foxglove.Log"),
    ];
    for (key, suffix, schema) in views {
        assert_eq!(
            report["views"][format!("/foxglove/{key}{suffix}")],
            serde_json::json!({"schema": schema, "count": channels[key].count}),
            "{key}{suffix}"
        );
    }
    assert_eq!(report["views"].as_object().unwrap().len(), views.len());
    let examples = &report["examples"];
    assert_eq!(examples["CompressedImage"]["format"], "jpeg");
    assert!(examples["CompressedImage"]["magic"]
        .as_str()
        .unwrap()
        .starts_with("ffd8ff"));
    assert_eq!(examples["RawImage"]["encoding"], "16UC1");
    assert_eq!(examples["RawImage"]["step"], 2 * 640);
    assert_eq!(examples["RawAudio"]["format"], "pcm-s16");
    assert_eq!(examples["RawAudio"]["sample_rate"], 48_000);
    assert_eq!(examples["RawAudio"]["frames"], 480);
    eprintln!("Foxglove views decoded in Python: {examples}");
}

#[test]
fn rerun_opens_a_recording_with_its_images_and_the_arm_transform() {
    let (dir, recording) = recorded_run();
    let entities = python_json("rerun_view.py", &dir.join("lab1.mcap"));
    eprintln!("what Rerun loads: {entities}");
    let channels = recording.channels();
    // Rerun's Foxglove lenses: each view becomes an entity of Rerun's own
    // archetype, a row per sample, on the capture-time timeline.
    for (key, suffix, archetype) in [
        ("pwf/lab1/cam-overhead/color", "", "EncodedImage"),
        ("pwf/lab1/cam-side/color", "", "EncodedImage"),
        ("pwf/lab1/arm/state", "/tf", "Transform3D"),
    ] {
        let entity = format!("/foxglove/{key}{suffix}");
        let rows = channels[key].count;
        rerun_entity(&entities, &entity, rows, archetype, "timestamp");
    }
    // The images decode at the cameras' sizes.
    assert_eq!(
        entities["/foxglove/pwf/lab1/cam-overhead/color"]["first_image"],
        serde_json::json!([640, 480])
    );
    assert!(entities["/foxglove/pwf/lab1/cam-side/color"]["first_image"].is_array());
}

#[test]
fn pwf_rrd_writes_what_rerun_cannot_read_from_the_mcap_audio_and_arm_plots() {
    let (dir, recording) = recorded_run();
    let rrd = dir.join("lab1.rrd");
    let wrote = run_ok(
        std::process::Command::new(python())
            .args(["-m", "pwf.rrd"])
            .arg(dir.join("lab1.mcap"))
            .arg(&rrd),
    );
    eprintln!("{}", String::from_utf8_lossy(&wrote.stdout));
    let entities = python_json("rerun_view.py", &rrd);
    let channels = recording.channels();
    // The run's trials: 2 foods × 2 slices × 2 trials.
    let trials = 8;
    let expected = [
        ("cam-overhead/color", "cam-overhead/color", "EncodedImage"),
        ("cam-overhead/depth", "cam-overhead/depth", "DepthImage"),
        ("cam-side/color", "cam-side/color", "EncodedImage"),
        ("arm/ee", "arm/state", "Transform3D"),
        ("arm/joint_position_rad", "arm/state", "Scalars"),
        ("arm/wrench", "arm/state", "Scalars"),
        ("arm/gripper_width_m", "arm/state", "Scalars"),
        ("mic-board/loudness", "mic-board/audio", "Scalars"),
        ("mic-hand/loudness", "mic-hand/audio", "Scalars"),
        ("events", "events", "TextLog"),
    ];
    for (entity, key, archetype) in expected {
        let rows = channels[&format!("pwf/lab1/{key}")].count;
        let loaded = rerun_entity(
            &entities,
            &format!("/{entity}"),
            rows,
            archetype,
            "capture_time",
        );
        assert_eq!(
            loaded["archetypes"].as_array().unwrap().len(),
            1,
            "{entity}: {loaded}"
        );
    }
    // Each trial's sound, to play, per microphone.
    for mic in ["mic-board", "mic-hand"] {
        let clips = &entities[format!("/{mic}/audio")];
        assert_eq!(
            clips["archetypes"],
            serde_json::json!(["AssetAudio"]),
            "{mic}"
        );
        assert_eq!(clips["rows"], trials, "{mic}: {clips}");
    }
}

/// Rerun's view of `entity` (as `rerun_view.py` reports it), which must
/// hold `rows` rows of `archetype` on `timeline`.
fn rerun_entity<'a>(
    entities: &'a serde_json::Value,
    entity: &str,
    rows: u64,
    archetype: &str,
    timeline: &str,
) -> &'a serde_json::Value {
    let loaded = &entities[entity];
    assert_eq!(loaded["rows"], rows, "{entity}: {loaded}");
    let archetypes = loaded["archetypes"].as_array().unwrap();
    assert!(archetypes.contains(&archetype.into()), "{entity}: {loaded}");
    let timelines = loaded["timelines"].as_array().unwrap();
    assert!(timelines.contains(&timeline.into()), "{entity}: {loaded}");
    loaded
}

/// The processes whose parent is `pid`, read from `/proc`.
fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|entry| entry.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|child| {
            std::fs::read_to_string(format!("/proc/{child}/stat")).is_ok_and(|stat| {
                stat.rsplit_once(')')
                    .and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok())
                    == Some(pid)
            })
        })
        .collect()
}

#[test]
fn a_rig_sent_sigterm_stops_every_agent_and_closes_its_recording() {
    let dir = scratch("interrupted");
    let mut rig = pwf()
        .args([
            "rig", "up", "--sim", "--foods", "apple", "--trials", "50", "--speed", "1",
        ])
        .arg("--out")
        .arg(&*dir)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let conductor_log = dir.join("logs/conductor.log");
    wait_until("the second trial", || {
        std::fs::read_to_string(&conductor_log).is_ok_and(|log| log.contains("apple/s01/t1"))
    });
    let agents = children_of(rig.id());
    assert!(agents.len() >= 6, "the rig runs {} processes", agents.len());

    let status = terminate(&mut rig);
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut rig.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(!status.success(), "an interrupted rig exits non-zero");
    assert!(
        stderr.contains("interrupted by a signal: every agent stopped"),
        "{stderr}"
    );
    let left: Vec<u32> = agents
        .into_iter()
        .filter(|pid| std::path::Path::new(&format!("/proc/{pid}")).exists())
        .collect();
    assert!(left.is_empty(), "agents left running: {left:?}");

    // The recorder closed the file after every source stopped: it reads
    // back whole, and what it holds has no gap.
    let recording = read(&dir.join("lab1.mcap"));
    let streams = decoded(&recording);
    assert!(streams["pwf/lab1/arm/state"].len() > 1000);
    assert_complete(&recording, &streams);
}
