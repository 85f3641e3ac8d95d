//! The recorder under stress: malformed and hostile payloads, kill -9 and
//! recovery of cut and damaged files, replay into a second recorder, a
//! re-run over an old recording, a restarted agent, a full disk and a slow
//! writer.

use std::collections::BTreeMap;
use std::process::Stdio;
use std::time::Duration;

use crate::common::*;
use pwf_agent::runtime::encoding_of;
use pwf_protocol::codec;
use pwf_protocol::messages::{ArmState, Message};
use pwf_protocol::Sample;
use zenoh::bytes::Encoding;

fn arm_sample(seq: u64) -> Vec<u8> {
    let body = ArmState {
        joint_position_rad: [0.1; 7],
        joint_velocity_rad_s: [0.0; 7],
        joint_torque_nm: [0.0; 7],
        ee_position_m: [0.5, 0.0, 0.2],
        ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        wrench: [0.0; 6],
        gripper_width_m: 0.08,
        gripper_force_n: 0.0,
    };
    codec::encode(&Sample {
        seq,
        t_ns: 1_000 + seq as i64,
        body,
    })
}

/// Puts `payload` on `key` with `encoding`, lossless, as an agent would.
fn put_lossless(session: &zenoh::Session, key: &str, payload: Vec<u8>, encoding: Encoding) {
    zenoh::Wait::wait(
        session
            .put(key, payload)
            .encoding(encoding)
            .congestion_control(zenoh::qos::CongestionControl::Block),
    )
    .unwrap();
}

/// A recorder alone behind its own zenohd, writing `OUT`, and a client
/// session to feed it, once it answers.
struct LoneRecorder {
    out: std::path::PathBuf,
    recorder: std::process::Child,
    session: zenoh::Session,
    _zenohd: Zenohd,
    _dir: Scratch,
}

fn lone_recorder(test: &str) -> LoneRecorder {
    let dir = scratch(test);
    let zenohd = Zenohd::start();
    let out = dir.join(format!("{test}.mcap"));
    let recorder = start_recorder(&out, &zenohd.endpoint, "recorder");
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("the recorder", || status(&session, "recorder").is_some());
    LoneRecorder {
        out,
        recorder,
        session,
        _zenohd: zenohd,
        _dir: dir,
    }
}

#[test]
fn recorder_counts_injected_malformed_payloads_exactly_and_keeps_recording() {
    // Bound whole: a field left to `..` would be dropped here, zenohd too.
    let LoneRecorder {
        out,
        mut recorder,
        session,
        _zenohd,
        _dir,
    } = lone_recorder("malformed");
    let key = "pwf/lab1/fake-arm/state";
    let good = encoding_of::<ArmState>();
    let put = |payload: Vec<u8>, encoding: Encoding| put_lossless(&session, key, payload, encoding);
    for seq in 0..5 {
        put(arm_sample(seq), good.clone());
    }
    let mut injected = 0;
    let mut state = 0x1234_5678_u64;
    for _ in 0..100 {
        // Random bytes under the right encoding.
        let len = (pwf_agents::world::noise::mix(state) % 300) as usize;
        let bytes: Vec<u8> = (0..len)
            .map(|i| pwf_agents::world::noise::mix(state ^ i as u64) as u8)
            .collect();
        state = pwf_agents::world::noise::mix(state);
        put(bytes, good.clone());
        injected += 1;
    }
    for seq in 0..10 {
        // A major version this build cannot read.
        put(
            arm_sample(100 + seq),
            Encoding::APPLICATION_CBOR.with_schema("pwf.ArmState/2"),
        );
        // Truncated CBOR.
        let whole = arm_sample(200 + seq);
        put(whole[..whole.len() / 2].to_vec(), good.clone());
        // Not CBOR at all, and a type nobody knows.
        put(b"hello".to_vec(), Encoding::TEXT_PLAIN);
        put(
            arm_sample(300 + seq),
            Encoding::APPLICATION_CBOR.with_schema("pwf.Banana/1"),
        );
        injected += 4;
    }
    for seq in 5..10 {
        put(arm_sample(seq), good.clone());
    }
    wait_until("the valid samples", || {
        status(&session, "recorder").and_then(|c| c.get(key).copied()) == Some(10)
    });
    assert_eq!(
        terminate(&mut recorder).code(),
        Some(0),
        "the recorder must survive malformed input"
    );

    let recording = read(&out);
    let stats = &recording.stats()[key];
    assert_eq!(stats.malformed, injected, "{stats:?}");
    assert_eq!((stats.received, stats.missed), (10, 0), "{stats:?}");
    let streams = decoded(&recording);
    let seqs: Vec<u64> = streams[key].iter().map(|s| s.seq()).collect();
    assert_eq!(
        seqs,
        (0..10).collect::<Vec<_>>(),
        "only valid samples enter the data channel"
    );
    assert!(recording
        .messages
        .iter()
        .all(|m| m.schema == ArmState::wire_schema()));
}

#[test]
fn a_message_type_pwf_does_not_know_is_recorded_whole_and_listed() {
    // A lab's force-torque sensor, with a type of its own.
    #[derive(serde::Serialize)]
    struct Wrench {
        force_n: [f64; 3],
        torque_nm: [f64; 3],
    }
    // Bound whole: a field left to `..` would be dropped here, zenohd too.
    let LoneRecorder {
        out,
        mut recorder,
        session,
        _zenohd,
        _dir,
    } = lone_recorder("any-type");
    let key = "pwf/lab1/ft-sensor/wrench";
    let payloads: Vec<Vec<u8>> = (0..20u64)
        .map(|seq| {
            codec::encode(&Sample {
                seq,
                t_ns: 1_000 + seq as i64,
                body: Wrench {
                    force_n: [0.1, -0.2, 9.8 + seq as f64],
                    torque_nm: [0.0; 3],
                },
            })
        })
        .collect();
    let wrench = Encoding::APPLICATION_CBOR.with_schema("pwf.Wrench/1");
    for payload in &payloads {
        put_lossless(&session, key, payload.clone(), wrench.clone());
    }
    // The same key with another type is refused: one key, one type.
    put_lossless(&session, key, arm_sample(20), encoding_of::<ArmState>());
    wait_until("the wrenches", || {
        status(&session, "recorder").and_then(|c| c.get(key).copied()) == Some(20)
    });
    assert_eq!(terminate(&mut recorder).code(), Some(0));

    let recording = read(&out);
    let stats = &recording.stats()[key];
    assert_eq!(
        (stats.received, stats.missed, stats.malformed),
        (20, 0, 1),
        "{stats:?}"
    );
    assert_eq!(stats.schema.as_deref(), Some("pwf.Wrench/1"));
    let recorded: Vec<&Vec<u8>> = recording
        .messages
        .iter()
        .filter(|m| m.topic == key)
        .map(|m| &m.data)
        .collect();
    assert_eq!(
        recorded,
        payloads.iter().collect::<Vec<_>>(),
        "written as sent"
    );
    assert_eq!(recording.channels()[key].schema, "pwf.Wrench/1");
    let info = run_ok(pwf().arg("info").arg(&out));
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.lines()
            .any(|l| l.contains(key) && l.contains("pwf.Wrench/1")),
        "{info}"
    );
}

#[test]
fn record_takes_the_chosen_topics_only_and_says_which_in_its_metadata() {
    let dir = scratch("chosen-topics");
    let zenohd = Zenohd::start();
    let out = dir.join("chosen.mcap");
    // zenoh's short connection flags, and a --cfg entry, as its tools take them.
    let mut recorder = pwf()
        .args([
            "record",
            "--name",
            "recorder",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--topics", "pwf/*/arm*/**", "--topics", "*/events"])
        .args(["--exclude", "pwf/lab1/arm-spare/**"])
        .args(["-m", "client", "-e", &zenohd.endpoint])
        .args(["--cfg", "scouting/multicast/enabled:false"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("the recorder", || status(&session, "recorder").is_some());
    // The left-out keys first: by the time the last chosen sample is
    // counted, the others (same session, same route) have arrived too.
    for seq in 0..10 {
        for key in ["pwf/lab1/arm-spare/state", "pwf/lab1/side/state"] {
            put_lossless(&session, key, arm_sample(seq), encoding_of::<ArmState>());
        }
    }
    for seq in 0..10 {
        put_lossless(
            &session,
            "pwf/lab1/arm/state",
            arm_sample(seq),
            encoding_of::<ArmState>(),
        );
    }
    wait_until("the chosen samples", || {
        status(&session, "recorder").and_then(|c| c.get("pwf/lab1/arm/state").copied()) == Some(10)
    });
    assert_eq!(terminate(&mut recorder).code(), Some(0));

    let recording = read(&out);
    let topics = recording.channels();
    assert!(topics.contains_key("pwf/lab1/arm/state"), "{topics:?}");
    for left_out in ["pwf/lab1/arm-spare/state", "pwf/lab1/side/state"] {
        assert!(!topics.contains_key(left_out), "{left_out} in {topics:?}");
        assert!(
            !recording.stats().contains_key(left_out),
            "{left_out} counted"
        );
    }
    let run = &recording.metadata["pwf.run"];
    assert_eq!(run["topics"], r#"["pwf/*/arm*/**","*/events"]"#);
    assert_eq!(run["exclude"], r#"["pwf/lab1/arm-spare/**"]"#);

    // A glob that is not one: one clear line, and no file.
    let bad = dir.join("bad.mcap");
    let output = pwf()
        .args([
            "record",
            "--out",
            bad.to_str().unwrap(),
            "--exclude",
            "pwf/[lab",
        ])
        .args(on_router(&zenohd.endpoint))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("--exclude \"pwf/[lab\" is not a glob"),
        "{stderr}"
    );
    assert!(!bad.exists());
}

#[test]
fn recover_rebuilds_a_file_cut_by_kill_9_with_everything_up_to_a_second_before() {
    let dir = scratch("recover");
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let victim_path = dir.join("victim.mcap");
    let mut victim = start_recorder(&victim_path, &zenohd.endpoint, "victim");
    wait_until("the victim recorder", || {
        status(&session, "victim").is_some()
    });

    let reference_dir = dir.join("reference");
    let rig = {
        let mut command = pwf();
        command
            .args([
                "rig", "up", "--sim", "--foods", "apple", "--slices", "1", "--trials", "2",
                "--speed", "2",
            ])
            .arg("--out")
            .arg(&reference_dir)
            .args(["--connect", &zenohd.endpoint])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        command.spawn().unwrap()
    };
    // Let the victim record a few seconds of the run, then kill it hard.
    wait_until("the run to be under way", || {
        status(&session, "victim")
            .is_some_and(|c| c.get("pwf/lab1/arm/state").copied().unwrap_or(0) > 4000)
    });
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: SIGKILL to our own child.
    unsafe {
        libc::kill(victim.id() as libc::pid_t, libc::SIGKILL);
    }
    let killed_ns = pwf_protocol::time::now_ns();
    victim.wait().unwrap();
    let output = rig.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );

    assert!(
        pwf_recorder::read::read(&victim_path).is_err(),
        "a killed recording should lack its summary"
    );
    let recovered_path = dir.join("recovered.mcap");
    run_ok(pwf().arg("recover").arg(&victim_path).arg(&recovered_path));
    let recovered = read(&recovered_path);
    let reference = read(&reference_dir.join("lab1.mcap"));

    // Everything the reference recorder received up to 1 s before the kill
    // is in the recovered file (receive clocks are the same machine's).
    let have: std::collections::HashSet<(String, Vec<u8>)> = recovered
        .messages
        .iter()
        .map(|m| (m.topic.clone(), m.data.clone()))
        .collect();
    let cutoff = (killed_ns - 1_000_000_000) as u64;
    let due: Vec<_> = reference
        .messages
        .iter()
        .filter(|m| m.log_time_ns <= cutoff)
        .collect();
    assert!(
        due.len() > 4000,
        "the kill came too early to prove anything ({} due)",
        due.len()
    );
    let lost: Vec<_> = due
        .iter()
        .filter(|m| !have.contains(&(m.topic.clone(), m.data.clone())))
        .collect();
    assert!(
        lost.is_empty(),
        "{} of {} samples due were lost, e.g. {} seq {}",
        lost.len(),
        due.len(),
        lost[0].topic,
        lost[0].sequence
    );
    assert!(
        recovered.messages.len() < reference.messages.len(),
        "the victim died mid-run"
    );
    assert_eq!(recovered.metadata["pwf.recovered"]["truncated"], "true");
}

#[test]
fn replaying_a_recording_into_a_second_recorder_gives_the_same_bodies_counts_and_order() {
    let dir = scratch("replay");
    let zenohd = Zenohd::start();
    let original_dir = dir.join("a");
    rig_up(
        &original_dir,
        &[
            "--foods", "tomato", "--slices", "3", "--trials", "1", "--speed", "max",
        ],
        Some(&zenohd.endpoint),
    );
    let original_path = original_dir.join("lab1.mcap");

    let copy_path = dir.join("b.mcap");
    let session = zenoh_client(&zenohd.endpoint);
    let mut recorder = start_recorder(&copy_path, &zenohd.endpoint, "recorder");
    wait_until("the second recorder", || {
        status(&session, "recorder").is_some()
    });
    run_ok(
        pwf()
            .arg("play")
            .arg(&original_path)
            .args(["--max"])
            .args(on_router(&zenohd.endpoint)),
    );
    let original = read(&original_path);
    let expected: BTreeMap<String, u64> = payloads(&original)
        .into_iter()
        .map(|(topic, bodies)| (topic, bodies.len() as u64))
        .collect();
    wait_until("the replayed samples", || {
        status(&session, "recorder").is_some_and(|counts| {
            expected
                .iter()
                .all(|(topic, n)| counts.get(topic).is_some_and(|got| got >= n))
        })
    });
    assert_eq!(terminate(&mut recorder).code(), Some(0));

    let copy = read(&copy_path);
    let order = |r: &pwf_recorder::read::Recording| -> Vec<(String, Vec<u8>)> {
        r.messages
            .iter()
            .filter(|m| m.topic != CLOCK_OFFSETS_TOPIC)
            .map(|m| (m.topic.clone(), m.data.clone()))
            .collect()
    };
    assert_eq!(
        payloads(&copy).keys().collect::<Vec<_>>(),
        payloads(&original).keys().collect::<Vec<_>>()
    );
    for (topic, bodies) in payloads(&original) {
        assert_eq!(payloads(&copy)[&topic].len(), bodies.len(), "{topic} count");
        assert!(payloads(&copy)[&topic] == bodies, "{topic} bodies differ");
    }
    assert!(
        order(&copy) == order(&original),
        "replay changed the order of messages"
    );
    assert!(copy
        .stats()
        .values()
        .all(|s| s.missed == 0 && s.malformed == 0));
}

#[test]
fn a_late_recorder_gets_what_was_published_before_it_joined_from_the_publishers_history() {
    let dir = scratch("late-joiner");
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let mut mic = spawn_pwf(
        &["agent", "mic", "--name", "mic-board"],
        &zenohd.endpoint,
        Stdio::inherit(),
    );
    wait_until("the microphone", || status(&session, "mic-board").is_some());
    // Drive the mic's rig clock by hand: 50 ticks of 10 ms, one chunk each,
    // while nobody records.
    let epoch = 1_767_225_600_000_000_000i64;
    for k in 1..=50 {
        tick(&session, "mic-board", epoch + k * 10_000_000);
    }
    let out = dir.join("late.mcap");
    let mut recorder = start_recorder(&out, &zenohd.endpoint, "recorder");
    let key = "pwf/lab1/mic-board/audio";
    wait_until("the history", || {
        status(&session, "recorder").and_then(|c| c.get(key).copied()) == Some(50)
    });
    assert_eq!(terminate(&mut recorder).code(), Some(0));
    assert_eq!(terminate(&mut mic).code(), Some(0));
    let recording = read(&out);
    let seqs: Vec<u64> = decoded(&recording)[key].iter().map(|s| s.seq()).collect();
    assert_eq!(seqs, (0..50).collect::<Vec<_>>());
    assert_eq!(recording.stats()[key].missed, 0);
}

/// `pwf ARGS` as run by hand: its exit code and its stderr.
fn run_status(command: &mut std::process::Command) -> (Option<i32>, String) {
    let output = command.stdin(Stdio::null()).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (output.status.code(), stderr)
}

#[test]
fn no_command_overwrites_a_recording_and_rerunning_rig_up_leaves_the_first_byte_for_byte() {
    let dir = scratch("no-overwrite");
    let protocol = [
        "--foods", "apple", "--slices", "1", "--trials", "1", "--speed", "max",
    ];
    rig_up(&dir, &protocol, None);
    let recording = dir.join("lab1.mcap");
    let log = dir.join("logs/recorder.log");
    let (first, first_log) = (
        std::fs::read(&recording).unwrap(),
        std::fs::read(&log).unwrap(),
    );

    let (code, stderr) = run_status(
        pwf()
            .args(["rig", "up", "--sim", "--out"])
            .arg(&*dir)
            .args(protocol),
    );
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("lab1.mcap exists already"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(
        std::fs::read(&recording).unwrap() == first,
        "the first recording changed"
    );
    assert!(
        std::fs::read(&log).unwrap() == first_log,
        "its logs changed"
    );

    // Nor does record, recover or import, nor a split beside the output.
    let zenohd = Zenohd::start();
    let record_into = |out: &std::path::Path| {
        run_status(
            pwf()
                .args(["record", "--out"])
                .arg(out)
                .args(on_router(&zenohd.endpoint)),
        )
    };
    let (code, stderr) = record_into(&recording);
    assert_eq!(code, Some(3), "{stderr}");
    let split = dir.join("split.mcap");
    std::fs::write(dir.join("split-001.mcap"), b"an older split").unwrap();
    let (code, stderr) = record_into(&split);
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("split-001.mcap exists already"), "{stderr}");
    assert!(!split.exists());
    let (code, stderr) = run_status(pwf().arg("recover").arg(&recording).arg(&recording));
    assert_eq!(code, Some(3), "{stderr}");
    let dataset = dir.join("dataset");
    pwf_export(&recording, &dataset, 1);
    let (code, stderr) = run_status(
        pwf()
            .arg("import")
            .arg(&dataset)
            .arg("--out")
            .arg(&recording),
    );
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        std::fs::read(&recording).unwrap() == first,
        "the first recording changed"
    );
}

/// A recording of `n` arm states of one publisher, several chunks long:
/// the joint values are noise, so that chunks do not compress to nothing.
fn arm_recording(path: &std::path::Path, n: u64) {
    use pwf_agents::world::noise::mix;
    use pwf_recorder::sink::{ChunkCompression, McapSink, SinkOptions};
    let mut sink = McapSink::create(path, SinkOptions::new(ChunkCompression::Zstd)).unwrap();
    let schema = pwf_protocol::schema::json_schema_by_name(&ArmState::wire_schema()).unwrap();
    let noise = |seq: u64, j: u64| (mix(seq * 32 + j) % 1_000_000) as f64 * 1e-6;
    for seq in 0..n {
        let mut sample = codec::decode::<ArmState>(&arm_sample(seq)).unwrap();
        for j in 0..7 {
            sample.body.joint_position_rad[j] = noise(seq, j as u64);
            sample.body.joint_torque_nm[j] = noise(seq, 7 + j as u64);
        }
        sink.write(
            "pwf/lab1/arm/state",
            "arm-instance",
            &ArmState::wire_schema(),
            &schema,
            seq,
            seq as i64,
            seq as i64,
            &codec::encode(&sample),
        )
        .unwrap();
    }
    sink.finish(&Default::default()).unwrap();
}

#[test]
fn recover_skips_damage_in_the_middle_and_says_what_it_lost_and_refuses_non_recordings() {
    let dir = scratch("recover-damage");
    let whole = dir.join("whole.mcap");
    let n = 60_000;
    arm_recording(&whole, n);
    let mut bytes = std::fs::read(&whole).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle..middle + 64].fill(0xAA);
    let damaged = dir.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();

    let fixed = dir.join("fixed.mcap");
    let output = run_ok(pwf().arg("recover").arg(&damaged).arg(&fixed));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("skipped 1 damaged stretches"), "{stdout}");
    let recovered = read(&fixed);
    let seqs: Vec<u64> = decoded(&recovered)["pwf/lab1/arm/state"]
        .iter()
        .map(|s| s.seq())
        .collect();
    let kept = seqs.len() as u64;
    assert!(kept < n && kept > n / 2, "{kept} of {n} kept");
    assert_eq!(seqs.first(), Some(&0));
    assert_eq!(
        seqs.last(),
        Some(&(n - 1)),
        "reading resumed after the damage"
    );
    let lost = n - kept;
    assert!(
        stdout.contains(&format!(
            "samples missing by seq in the recovered streams: {lost}"
        )),
        "{stdout}"
    );
    assert_eq!(recovered.stats()["pwf/lab1/arm/state"].missed, lost);

    // Not recordings at all: one clear line each, never a panic.
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let random = dir.join("random.mcap");
    let noise: Vec<u8> = (0..100_000u64)
        .map(|i| pwf_agents::world::noise::mix(i) as u8)
        .collect();
    std::fs::write(&random, &noise).unwrap();
    for (input, why) in [
        (&empty, "the file is empty"),
        (&random, "it does not start with MCAP's magic bytes"),
    ] {
        let (code, stderr) = run_status(pwf().arg("recover").arg(input).arg(dir.join("out.mcap")));
        assert_eq!(code, Some(1), "{stderr}");
        assert!(stderr.contains(why), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    }
    // The magic, then noise: nothing to salvage, and it says so.
    let mut garbage = mcap::MAGIC.to_vec();
    garbage.extend(&noise);
    let garbled = dir.join("garbled.mcap");
    std::fs::write(&garbled, &garbage).unwrap();
    let output = run_ok(
        pwf()
            .arg("recover")
            .arg(&garbled)
            .arg(dir.join("nothing.mcap")),
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("recovered 0 messages"), "{stdout}");
}

#[test]
fn an_agent_restarted_mid_run_is_recorded_and_counted_as_a_second_instance() {
    let dir = scratch("restart");
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let out = dir.join("restart.mcap");
    let mut recorder = start_recorder(&out, &zenohd.endpoint, "recorder");
    wait_until("the recorder", || status(&session, "recorder").is_some());
    let key = "pwf/lab1/mic-board/audio";
    let epoch = 1_767_225_600_000_000_000i64;
    let mic = || {
        spawn_pwf(
            &["agent", "mic", "--name", "mic-board"],
            &zenohd.endpoint,
            Stdio::null(),
        )
    };
    let recorded = || status(&session, "recorder").and_then(|c| c.get(key).copied());

    let mut first = mic();
    wait_until("the first microphone", || {
        status(&session, "mic-board").is_some()
    });
    for k in 1..=20 {
        tick(&session, "mic-board", epoch + k * 10_000_000);
    }
    wait_until("the first instance's chunks", || recorded() == Some(20));
    assert_eq!(terminate(&mut first).code(), Some(0));

    let mut second = mic();
    wait_until("the second microphone", || {
        status(&session, "mic-board").is_some()
    });
    for k in 21..=50 {
        tick(&session, "mic-board", epoch + k * 10_000_000);
    }
    let published = status(&session, "mic-board").unwrap()[key];
    assert!(published > 0);
    wait_until("the second instance's chunks", || {
        recorded() == Some(20 + published)
    });
    assert_eq!(terminate(&mut second).code(), Some(0));
    assert_eq!(terminate(&mut recorder).code(), Some(0));

    let recording = read(&out);
    let stats = &recording.stats()[key];
    assert_eq!(
        (
            stats.received,
            stats.duplicates,
            stats.missed,
            stats.publishers,
            stats.conflicts
        ),
        (20 + published, 0, 0, 2, 0),
        "{stats:?}"
    );
    let seqs: Vec<u64> = decoded(&recording)[key].iter().map(|s| s.seq()).collect();
    let expected: Vec<u64> = (0..20).chain(0..published).collect();
    assert_eq!(seqs, expected, "both instances' chunks, each from seq 0");
}

/// A small tmpfs mounted for one test: a disk that fills up. Unmounted
/// when dropped.
struct SmallDisk(std::path::PathBuf);

impl SmallDisk {
    fn mount(at: &std::path::Path, size: &str) -> Self {
        std::fs::create_dir_all(at).unwrap();
        run_ok(
            std::process::Command::new("mount")
                .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
                .arg(at),
        );
        Self(at.to_owned())
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.0)
            .status();
    }
}

#[test]
fn a_full_disk_fails_the_run_at_once_with_the_cause_and_leaves_a_recoverable_file() {
    let dir = scratch("full-disk");
    let disk = SmallDisk::mount(&dir.join("disk"), "6m");
    let out = disk.0.join("run");
    let (code, stderr) = run_status(pwf().args(["rig", "up", "--sim", "--out"]).arg(&out).args([
        "--foods",
        "apple,carrot",
        "--slices",
        "1,2",
        "--trials",
        "2",
        "--speed",
        "max",
    ]));
    assert_eq!(code, Some(1), "{stderr}");
    let line = stderr.trim().lines().last().unwrap_or_default().to_owned();
    // The recorder stopped mid-run, saying why: not an incomplete run
    // found at the end.
    assert!(line.contains("recorder exited early"), "{stderr}");
    assert!(line.contains("No space left on device"), "{stderr}");

    let recovered = dir.join("recovered.mcap");
    let output = run_ok(
        pwf()
            .arg("recover")
            .arg(out.join("lab1.mcap"))
            .arg(&recovered),
    );
    let recording = read(&recovered);
    assert!(
        recording.messages.len() > 1000,
        "{} messages recovered: {}",
        recording.messages.len(),
        String::from_utf8_lossy(&output.stdout)
    );
    drop(disk);
}

/// `pwf rig up` of a rig file with the whole simulated playing rig on one
/// host behind its own zenohd, two apple trials at `--speed max`, the
/// recorder taking `recorder_options` (its command-line options) and the processes
/// `env`; returns the recording's path and rig up's output.
fn one_host_rig(
    dir: &std::path::Path,
    recorder_options: &[&str],
    env: &[(&str, &str)],
) -> (std::path::PathBuf, std::process::Output) {
    let zenohd = Zenohd::start();
    let recording = dir.join("lab1.mcap");
    let rig_file = dir.join("rig.toml");
    let all: &[&str] = &[
        "recorder",
        "arm",
        "cam-overhead",
        "cam-side",
        "mic-board",
        "mic-hand",
        "analyzer",
        "conductor",
    ];
    let mut rig = sim_rig(
        &zenohd.endpoint,
        None,
        &recording,
        protocol("apple", "1", 2, "max"),
        &[("control", all)],
    );
    let recorder = rig.agents.get_mut("recorder").unwrap();
    recorder
        .args
        .extend(recorder_options.iter().map(|o| o.to_string()));
    write_rig_file(&rig_file, &rig);
    let mut command = pwf();
    command
        .args(["rig", "up", "--rig-file"])
        .arg(&rig_file)
        .args(["--host", "control", "--out"])
        .arg(dir.join("control"))
        .envs(env.iter().copied());
    (recording, run_ok(&mut command))
}

#[test]
fn a_slow_writer_slows_the_lossless_publishers_within_the_memory_bound_and_loses_nothing() {
    let dir = scratch("slow-writer");
    let queue_mb = 1;
    // A writer that takes 1 ms a sample: a fraction of the rate the rig
    // publishes at.
    let (recording, output) = one_host_rig(
        &dir,
        &[
            "--queue-mb",
            &queue_mb.to_string(),
            "--queue-delay-ms",
            "1000",
        ],
        &[(pwf_recorder::record::SLOW_WRITER_ENV, "1000")],
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let protocol_s: f64 = stdout
        .split("protocol done in ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no protocol time in {stdout}"));

    let summary = pwf_recorder::read::summarize(&recording).unwrap();
    let intake = &summary.metadata[pwf_recorder::record::INTAKE_METADATA];
    let number = |k: &str| intake[k].parse::<u64>().unwrap();
    let largest = summary
        .channels
        .values()
        .map(|c| c.bytes / c.count.max(1))
        .max()
        .unwrap();
    assert!(
        number("peak_bytes") <= (queue_mb << 20) + largest,
        "the queue held {} bytes, over its bound: {intake:?}",
        number("peak_bytes")
    );
    assert!(
        number("waits") > 0,
        "the writer never pushed back: {intake:?}"
    );
    // The rig ran at the writer's pace, not its own (at speed max it runs
    // the two trials in a few seconds): only what the queue and the
    // network's buffers hold was published ahead of the writer.
    let writing_s = summary.messages as f64 * 1e-3;
    assert!(
        protocol_s >= 0.5 * writing_s,
        "the protocol took {protocol_s} s for {writing_s} s of writing"
    );
    let recording = read(&recording);
    let streams = decoded(&recording);
    for (topic, stats) in recording.stats() {
        let lossy = topic.ends_with("cam-side/color");
        if !lossy {
            assert_eq!(
                (stats.missed, stats.malformed, stats.dropped),
                (0, 0, 0),
                "{topic}: {stats:?}"
            );
            assert_eq!(stats.received, streams[&topic].len() as u64, "{topic}");
        }
    }
}

/// Asks `key` with `payload` and returns the decoded reply.
fn ask_raw(
    session: &zenoh::Session,
    key: &str,
    payload: Vec<u8>,
    encoding: Encoding,
) -> pwf_protocol::messages::CommandReply {
    let replies = zenoh::Wait::wait(
        session
            .get(key)
            .payload(payload)
            .encoding(encoding)
            .timeout(Duration::from_secs(10)),
    )
    .unwrap();
    let reply = replies
        .recv()
        .unwrap_or_else(|_| panic!("no answer on {key}"));
    codec::decode_message(&reply.result().unwrap().payload().to_bytes()).unwrap()
}

#[test]
fn hostile_samples_and_commands_injected_into_a_running_rig_are_refused_counted_and_survived() {
    use pwf_protocol::messages::{Action, Command, Image, ImageEncoding, SimTick};
    let dir = scratch("hostile");
    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let out = dir.join("run");
    let rig = pwf()
        .args(["rig", "up", "--sim", "--foods", "apple", "--slices", "1"])
        .args(["--trials", "2", "--speed", "2", "--out"])
        .arg(&out)
        .args(["--connect", &zenohd.endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_until("the run to be under way", || {
        status(&session, "recorder")
            .is_some_and(|c| c.get("pwf/lab1/arm/state").copied().unwrap_or(0) > 1000)
    });
    let put = |key: &str, payload: Vec<u8>, encoding: Encoding| {
        put_lossless(&session, key, payload, encoding)
    };
    // Samples on the arm's key: a seq that collides with the arm's own, and
    // absurd jumps.
    for seq in [5, 1 << 40, u64::MAX] {
        put(
            "pwf/lab1/arm/state",
            arm_sample(seq),
            encoding_of::<ArmState>(),
        );
    }
    // Images whose sizes their data belies.
    let image = |seq, width, height, encoding, data| {
        codec::encode(&Sample {
            seq,
            t_ns: 0,
            body: Image {
                width,
                height,
                encoding,
                frame_id: "forged".into(),
                data,
            },
        })
    };
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR".to_vec();
    png.extend(60_000u32.to_be_bytes());
    png.extend(60_000u32.to_be_bytes());
    png.extend([16, 0, 0, 0, 0]);
    for forged in [
        image(0, u32::MAX, 2, ImageEncoding::Rgb8, vec![0; 12]),
        image(1, 1 << 16, 1 << 16, ImageEncoding::Mono16, Vec::new()),
        image(2, 60_000, 60_000, ImageEncoding::Png, png),
    ] {
        put("pwf/lab1/forger/color", forged, encoding_of::<Image>());
    }
    // A payload over the recorder's --max-sample-mb.
    put(
        "pwf/lab1/forger/blob",
        vec![0; 65 << 20],
        encoding_of::<Image>(),
    );

    // Commands no agent may act on.
    let apple = pwf_agents::world::catalog::food("apple", false).unwrap();
    let genuine = pwf_agents::world::catalog::trial(&apple, 1, 0);
    let skill = Command::Skill {
        action: Action::Push,
        trial: pwf_protocol::messages::Trial {
            food: "banana split".into(),
            ..genuine.clone()
        },
        start_ns: 0,
        goal: "forged/1".into(),
    };
    let capture = Command::Capture {
        trial: pwf_protocol::messages::Trial {
            slice_type: 99,
            ..genuine
        },
        action: Action::CaptureBefore,
        t_ns: 0,
        goal: "forged/2".into(),
    };
    let cbor = |c: &Command| (codec::encode(c), encoding_of::<Command>());
    let endless = SimTick {
        until_ns: i64::MAX,
        scene: None,
    };
    for (key, (payload, encoding), why) in [
        ("pwf/lab1/arm/@cmd", cbor(&skill), "no raw food"),
        (
            "pwf/lab1/cam-overhead/@cmd",
            cbor(&capture),
            "slice type 99",
        ),
        (
            "pwf/lab1/mic-hand/@tick",
            (codec::encode(&endless), encoding_of::<SimTick>()),
            "longer than",
        ),
        (
            "pwf/lab1/mic-board/@tick",
            (b"not cbor".to_vec(), encoding_of::<SimTick>()),
            "",
        ),
    ] {
        let reply = ask_raw(&session, key, payload, encoding);
        assert!(!reply.ok, "{key} took it: {reply:?}");
        assert!(
            reply.detail.as_deref().unwrap_or_default().contains(why),
            "{key}: {reply:?}"
        );
    }

    let output = rig.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let verdict = stdout
        .trim()
        .lines()
        .rev()
        .find(|l| l.starts_with("complete"));
    assert!(
        verdict.is_some_and(|l| l.contains("refused")
            && l.contains("pwf/lab1/forger/blob")
            && l.contains("conflicts")
            && l.contains("pwf/lab1/arm/state")),
        "{stdout}"
    );
    let stats = read(&out.join("lab1.mcap")).stats();
    let arm = &stats["pwf/lab1/arm/state"];
    assert_eq!(
        (arm.publishers, arm.by_publisher[""].received),
        (2, 3),
        "{arm:?}"
    );
    let genuine_arm = arm
        .by_publisher
        .iter()
        .find(|(id, _)| !id.is_empty())
        .unwrap()
        .1;
    assert_eq!(genuine_arm.missed, 0, "{arm:?}");
    assert_eq!(stats["pwf/lab1/forger/color"].received, 3);
    assert_eq!(stats["pwf/lab1/forger/blob"].malformed, 1);
}

#[test]
fn a_split_recording_is_judged_read_and_analysed_whole() {
    let dir = scratch("split");
    let (recording, output) = one_host_rig(&dir, &["--split-size-mb", "4"], &[]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("complete: every published sample is in the recording"),
        "{stdout}"
    );

    let files = pwf_recorder::read::split_files(&recording);
    assert!(files.len() >= 3, "{files:?}");
    let in_files: usize = files.iter().map(|f| read(f).messages.len()).sum();
    let info = run_ok(pwf().arg("info").arg(&recording));
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains(&format!("messages:  {in_files}\n")), "{info}");
    let summary = pwf_recorder::read::summarize(&recording).unwrap();
    let arm = &summary.stats()["pwf/lab1/arm/state"];
    assert_eq!(arm.received, summary.channels["pwf/lab1/arm/state"].count);
    // Features of both trials, though each file holds only part of them.
    let features = dir.join("features");
    pwf_features(&recording, &features);
    assert_eq!(trials_csv(&features).len(), 2);
}
