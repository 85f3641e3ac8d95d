//! The recorder under stress: malformed payloads, kill -9 and recovery,
//! and replay into a second recorder.

mod common;

use std::collections::BTreeMap;
use std::process::Stdio;
use std::time::Duration;

use common::*;
use pwf_agents::runtime::encoding_of;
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

#[test]
fn recorder_counts_injected_malformed_payloads_exactly_and_keeps_recording() {
    let dir = scratch("malformed");
    let zenohd = Zenohd::start();
    let out = dir.join("injected.mcap");
    let mut recorder = start_recorder(&out, &zenohd.endpoint, "recorder");
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("the recorder", || status(&session, "recorder").is_some());

    let key = "pwf/lab1/fake-arm/state";
    let good = encoding_of::<ArmState>();
    let put = |payload: Vec<u8>, encoding: Encoding| {
        zenoh::Wait::wait(
            session
                .put(key, payload)
                .encoding(encoding)
                .congestion_control(zenoh::qos::CongestionControl::Block),
        )
        .unwrap();
    };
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
