//! ROS 2 interop without ROS: a stand-in for franka_ros2 (eclipse-zenoh
//! 1.6 and rosbags, in Python) publishes as rmw_zenoh or the ros2dds bridge
//! would, through a zenohd set up like rmw_zenohd; `pwf agent ros2` bridges
//! it onto the rig, and the recorder writes it. And CDR byte for byte
//! against rosbags.

use std::process::{Command, Stdio};

use crate::common::*;
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::messages::{AgentInfo, ArmState, ImageEncoding, InputInfo};
use pwf_protocol::Sample;

/// `T0` of tests/ros2/franka_ros2.py: the first state's stamp.
const T0: i64 = 1_800_000_000_000_000_000;
/// Joint states the stand-in publishes (one of them lost on purpose).
const STATES: usize = 3000;

fn agent_info(session: &zenoh::Session, agent: &str) -> Option<AgentInfo> {
    let replies = zenoh::Wait::wait(
        session
            .get(format!("pwf/lab1/{agent}/@info"))
            .timeout(std::time::Duration::from_secs(2)),
    )
    .ok()?;
    let reply = replies.recv().ok()?;
    let sample: Sample<AgentInfo> =
        codec::decode(&reply.result().ok()?.payload().to_bytes()).ok()?;
    Some(sample.body)
}

fn input<'a>(info: &'a AgentInfo, source: &str) -> &'a InputInfo {
    info.inputs
        .iter()
        .find(|i| i.source == source)
        .unwrap_or_else(|| panic!("no input {source} in {:?}", info.inputs))
}

/// Runs the stand-in robot in `key_format` against the bridge and the
/// recorder; checks the recording value for value, and the counts.
fn franka_ros2_is_recorded_complete(key_format: &str) {
    let dir = scratch(&format!("ros2-{key_format}"));
    // A 1 kHz robot in Python and its bridge take most of a core.
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start_with(&source_tree().join("tests/ros2/rmw_zenohd.json5"));
    let recording = dir.join("lab1.mcap");
    let mut recorder = KillOnDrop(start_recorder(&recording, &zenohd.endpoint, "recorder"));
    let mapping = source_tree().join("deploy/ros2/franka.toml");
    let mut bridge = KillOnDrop(spawn_pwf(
        &[
            "agent",
            "ros2",
            "--mapping",
            mapping.to_str().unwrap(),
            "--key-format",
            &key_format.replace('_', "-"),
        ],
        &zenohd.endpoint,
        Stdio::null(),
    ));
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("the bridge and the recorder", || {
        status(&session, "arm").is_some() && status(&session, "recorder").is_some()
    });

    let robot = Command::new(ros2_python())
        .arg(source_tree().join("tests/ros2/franka_ros2.py"))
        .args([&zenohd.endpoint, key_format, &STATES.to_string()])
        .output()
        .expect("running the stand-in robot");
    assert!(
        robot.status.success(),
        "the stand-in robot failed:\n{}",
        String::from_utf8_lossy(&robot.stderr)
    );
    let sent: serde_json::Value = serde_json::from_slice(&robot.stdout).unwrap();
    let states = sent["states"].as_u64().unwrap();
    assert_eq!(states, STATES as u64 - 1);

    // What the bridge counted of each topic.
    let info = agent_info(&session, "arm").expect("the bridge's manifest");
    let joints = input(
        &info,
        "/franka_robot_state_broadcaster/measured_joint_states",
    );
    assert_eq!(joints.received, states + 1, "{joints:?}");
    assert_eq!(joints.malformed, 1, "{joints:?}");
    assert!(
        joints
            .last_error
            .as_deref()
            .unwrap()
            .contains("not a sensor_msgs/msg/JointState"),
        "{joints:?}"
    );
    if key_format == "rmw_zenoh" {
        assert_eq!(joints.missed, 1, "the skipped sequence number: {joints:?}");
    } else {
        assert_eq!(joints.missed, 0, "{joints:?}");
        assert!(
            joints
                .note
                .as_deref()
                .unwrap()
                .contains("no sequence numbers"),
            "{joints:?}"
        );
    }
    for topic in [
        "/franka_robot_state_broadcaster/external_wrench_in_stiffness_frame",
        "/franka_robot_state_broadcaster/current_pose",
    ] {
        let i = input(&info, topic);
        assert_eq!(
            (i.received, i.missed, i.malformed),
            (STATES as u64, 0, 0),
            "{i:?}"
        );
    }
    // pwf ls shows the inputs' counts beside the streams.
    let ls = run_ok(pwf().arg("ls").args(on_router(&zenohd.endpoint)));
    let ls = String::from_utf8_lossy(&ls.stdout);
    let line = ls
        .lines()
        .find(|l| l.contains("from /franka_robot_state_broadcaster/measured_joint_states"))
        .unwrap_or_else(|| panic!("{ls}"));
    assert!(
        line.contains(&format!(
            "{} received  {} missed  1 malformed",
            states + 1,
            joints.missed
        )),
        "{line}"
    );
    let camera = input(&info, "/camera/color/image_raw/compressed");
    assert_eq!(
        (camera.received, camera.malformed),
        (sent["images"].as_u64().unwrap(), 0)
    );

    assert_eq!(
        terminate(&mut bridge.0).code(),
        Some(0),
        "the bridge's exit"
    );
    assert_eq!(
        terminate(&mut recorder.0).code(),
        Some(0),
        "the recorder's exit"
    );
    drop(session);
    let recording = read(&recording);
    let streams = decoded(&recording);
    assert_complete(&recording, &streams);

    let arm: Vec<_> = streams["pwf/lab1/arm/state"]
        .iter()
        .map(|s| match s {
            AnySample::ArmState(s) => s,
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(arm.len() as u64, states, "one arm state per joint state");
    let skipped = STATES / 2;
    for sample in &arm {
        let i = ((sample.t_ns - T0) / 1_000_000) as usize;
        assert_eq!(
            sample.t_ns,
            T0 + i as i64 * 1_000_000,
            "capture time from header.stamp"
        );
        assert_ne!(i, skipped, "the lost joint state has no arm state");
        let s = &sample.body;
        let k = i as f64;
        for j in 0..7 {
            let jf = j as f64;
            assert_eq!(
                s.joint_position_rad[j],
                0.1 * (jf + 1.0) + 1e-5 * k,
                "state {i}"
            );
            assert_eq!(s.joint_velocity_rad_s[j], 0.01 * jf - 1e-6 * k, "state {i}");
            assert_eq!(s.joint_torque_nm[j], jf + 0.001 * k, "state {i}");
        }
        assert_eq!(
            s.wrench,
            [0.1, -0.2, 5.0 + 0.001 * k, 0.01, 0.02, 0.03],
            "state {i}"
        );
        assert_eq!(s.ee_position_m, [0.5, 0.0, 0.6 + 1e-5 * k], "state {i}");
        assert_eq!(s.ee_orientation_xyzw, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!((s.gripper_width_m, s.gripper_force_n), (0.04, 60.0));
    }

    let images = &streams["pwf/lab1/arm/color"];
    assert_eq!(images.len() as u64, sent["images"].as_u64().unwrap());
    for image in images {
        let AnySample::Image(image) = image else {
            panic!("{image:?}")
        };
        let i = &image.body;
        assert_eq!(
            (i.width, i.height, i.encoding),
            (320, 240, ImageEncoding::Jpeg)
        );
        assert_eq!(i.frame_id, "camera_color_optical_frame");
    }
    let audio = &streams["pwf/lab1/arm/audio"];
    assert_eq!(audio.len() as u64, sent["audio"].as_u64().unwrap());
    let ramp: Vec<u8> = (0..480i16).flat_map(|n| (n * 7).to_le_bytes()).collect();
    for (n, chunk) in audio.iter().enumerate() {
        let AnySample::AudioChunk(chunk) = chunk else {
            panic!("{chunk:?}")
        };
        assert_eq!(chunk.t_ns, T0 + n as i64 * 10_000_000);
        let c = &chunk.body;
        assert_eq!(
            (c.sample_rate_hz, c.channels, c.first_frame),
            (48_000, 1, 480 * n as u64)
        );
        assert_eq!(c.data, ramp);
    }
}

#[test]
fn a_franka_ros2_over_rmw_zenoh_is_bridged_and_recorded_complete() {
    franka_ros2_is_recorded_complete("rmw_zenoh");
}

#[test]
fn b_franka_ros2_over_the_ros2dds_bridge_is_recorded_complete() {
    franka_ros2_is_recorded_complete("ros2dds");
}

/// One shipped type's fixture: pwf's CDR of it, and the checks against
/// what rosbags says of the same fixture.
struct Case {
    name: &'static str,
    le: Vec<u8>,
    be: Vec<u8>,
    check: Box<dyn Fn(&serde_json::Value)>,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

fn case<T>(fixture: T) -> Case
where
    T: pwf_ros2::RosMessage + PartialEq + std::fmt::Debug + 'static,
{
    use pwf_ros2::Endianness::{Big, Little};
    let (le, be) = (
        pwf_ros2::encode(&fixture, Little),
        pwf_ros2::encode(&fixture, Big),
    );
    let (ours_le, ours_be) = (le.clone(), be.clone());
    Case {
        name: T::TYPE,
        le,
        be,
        check: Box::new(move |rosbags| {
            let name = T::TYPE;
            assert_eq!(hex(&ours_le), rosbags["le"], "{name}: little-endian CDR");
            assert_eq!(hex(&ours_be), rosbags["be"], "{name}: big-endian CDR");
            for order in ["le", "be"] {
                let bytes = unhex(rosbags[order].as_str().unwrap());
                let back: T = pwf_ros2::decode(&bytes, name).unwrap();
                assert_eq!(back, fixture, "{name}: pwf reads rosbags' {order}");
                assert_eq!(
                    rosbags[format!("reads_pwf_{order}")],
                    true,
                    "{name}: rosbags reads pwf's {order}"
                );
            }
            assert_eq!(T::HASH, rosbags["hash"], "{name}: RIHS01");
            assert_eq!(
                T::DEFINITION,
                rosbags["definition"],
                "{name}: ros2msg definition"
            );
        }),
    }
}

#[test]
fn c_cdr_agrees_with_rosbags_byte_for_byte_both_ways_in_both_byte_orders() {
    use pwf_ros2::msg::*;
    use pwf_ros2::pwf_msgs::*;
    // The fixtures of tests/ros2/rosbags_cdr.py: odd string lengths, empty
    // sequences, a u8 before a u32 (padding), negative seconds.
    let header = |frame: &str| Header {
        stamp: Time {
            sec: -3,
            nanosec: 999_999_999,
        },
        frame_id: frame.into(),
    };
    let cases = [
        case(Time {
            sec: 1_800_000_000,
            nanosec: 5,
        }),
        case(header("a")),
        case(StringMessage {
            data: "squeeze_start {\"food\": \"kiwi\"}".into(),
        }),
        case(JointState {
            header: header("base"),
            name: vec!["fr3_joint1".into(), "j".into(), String::new()],
            position: vec![0.1, -2.5, 3e-300],
            velocity: vec![],
            effort: vec![1.0, 2.0, 3.0],
        }),
        case(WrenchStamped {
            header: header("fr3_hand_tcp"),
            wrench: Wrench {
                force: Vector3 {
                    x: 1.0,
                    y: -2.0,
                    z: 10.5,
                },
                torque: Vector3 {
                    x: 0.0,
                    y: 0.25,
                    z: -0.125,
                },
            },
        }),
        case(PoseStamped {
            header: header("fr3_link0"),
            pose: Pose {
                position: Point {
                    x: 0.5,
                    y: 0.0,
                    z: 0.6,
                },
                orientation: Quaternion {
                    x: 1.0,
                    y: 0.0,
                    z: 0.0,
                    w: 0.0,
                },
            },
        }),
        case(Image {
            header: header("cam"),
            height: 2,
            width: 3,
            encoding: "rgb8".into(),
            is_bigendian: 1,
            step: 9,
            data: (0..18).collect(),
        }),
        case(CompressedImage {
            header: header("cam"),
            format: "jpeg".into(),
            data: vec![0xFF, 0xD8, 0xFF, 0xD9, 7],
        }),
        case(AudioData {
            data: vec![1, 2, 3],
        }),
        case(AudioDataStamped {
            header: header("mic"),
            audio: AudioData { data: vec![9; 7] },
        }),
        case(AudioInfo {
            channels: 2,
            sample_rate: 48_000,
            sample_format: "S16LE".into(),
            bitrate: 1_536_000,
            coding_format: "wave".into(),
        }),
        case(SkillRequest {
            goal_id: "conductor-1a2b-7".into(),
            skill: "push".into(),
            trial: "banana/s05/t1".into(),
        }),
        case(SkillResponse {
            accepted: false,
            detail: "goal g6 is still running".into(),
        }),
        case(ControlRequest {
            command: ControlRequest::STOP,
            goal_id: String::new(),
        }),
        case(ControlResponse {
            ok: true,
            detail: "x".into(),
        }),
        case(SkillStatus {
            stamp: Time {
                sec: 1_800_000_000,
                nanosec: 7,
            },
            goal_id: "g".into(),
            state: SkillStatus::FAILED,
            detail: "reflex".into(),
        }),
    ];
    let ours: serde_json::Map<String, serde_json::Value> = cases
        .iter()
        .map(|c| {
            (
                c.name.to_owned(),
                serde_json::json!({ "le": hex(&c.le), "be": hex(&c.be) }),
            )
        })
        .collect();
    let mut python = Command::new(ros2_python())
        .arg(source_tree().join("tests/ros2/rosbags_cdr.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write as _;
    python
        .stdin
        .take()
        .unwrap()
        .write_all(serde_json::Value::Object(ours).to_string().as_bytes())
        .unwrap();
    let out = python.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rosbags: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let messages = &rosbags["messages"];
    assert_eq!(
        messages.as_object().unwrap().len(),
        cases.len(),
        "a case per shipped type"
    );
    for case in &cases {
        (case.check)(&messages[case.name]);
    }
    // Service hashes, computed as rosidl does: rmw_zenoh's documented
    // example first, which shows the way is right.
    let services = &rosbags["services"];
    assert_eq!(
        services["example_interfaces/srv/AddTwoInts"],
        "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
    );
    assert_eq!(services[Skill::TYPE], Skill::HASH, "{}", Skill::TYPE);
    assert_eq!(services[Control::TYPE], Control::HASH, "{}", Control::TYPE);
}

#[test]
fn d_pwf_streams_reach_ros_2_as_standard_messages_with_graph_tokens() {
    let dir = scratch("ros2-publish");
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start_with(&source_tree().join("tests/ros2/rmw_zenohd.json5"));
    let mapping = source_tree().join("deploy/ros2/franka.toml");
    // pwf's arm comes from the stand-in robot through the first bridge; the
    // second puts the rig back on ROS, under /pwf.
    let mut from_ros = KillOnDrop(spawn_pwf(
        &["agent", "ros2", "--mapping", mapping.to_str().unwrap()],
        &zenohd.endpoint,
        Stdio::null(),
    ));
    let mut to_ros = KillOnDrop(spawn_pwf(
        &["agent", "ros2", "--name", "ros2-out", "--publish"],
        &zenohd.endpoint,
        Stdio::null(),
    ));
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("both bridges", || {
        status(&session, "arm").is_some() && status(&session, "ros2-out").is_some()
    });
    let topics = [
        "/pwf/lab1/arm/state/joint_states=sensor_msgs/msg/JointState",
        "/pwf/lab1/arm/state/gripper/joint_states=sensor_msgs/msg/JointState",
        "/pwf/lab1/arm/state/wrench=geometry_msgs/msg/WrenchStamped",
        "/pwf/lab1/arm/state/pose=geometry_msgs/msg/PoseStamped",
        "/pwf/lab1/arm/color/compressed=sensor_msgs/msg/CompressedImage",
        "/pwf/lab1/arm/audio=audio_common_msgs/msg/AudioDataStamped",
        "/pwf/lab1/arm/audio_info=audio_common_msgs/msg/AudioInfo",
        "/pwf/lab1/events=std_msgs/msg/String",
    ];
    // It listens for 12 s, then reports (and exits, also if this test fails).
    let mut echo = Command::new(ros2_python())
        .arg(source_tree().join("tests/ros2/ros_echo.py"))
        .args([&zenohd.endpoint, "rmw_zenoh", "12"])
        .args(topics)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::BufRead as _;
        let mut line = String::new();
        std::io::BufReader::new(echo.stderr.as_mut().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert_eq!(line.trim(), "listening", "the echo did not start");
    }
    let states = 1000;
    let robot = Command::new(ros2_python())
        .arg(source_tree().join("tests/ros2/franka_ros2.py"))
        .args([&zenohd.endpoint, "rmw_zenoh", &states.to_string()])
        .output()
        .unwrap();
    assert!(
        robot.status.success(),
        "{}",
        String::from_utf8_lossy(&robot.stderr)
    );
    let event = Sample {
        seq: 0,
        t_ns: T0,
        body: pwf_protocol::messages::Event::run_start(),
    };
    zenoh::Wait::wait(
        session
            .put("pwf/lab1/events", codec::encode(&event))
            .encoding(pwf_agent::encoding_of::<pwf_protocol::messages::Event>()),
    )
    .unwrap();

    let out = echo.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seen: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let topic = |name: &str| &seen["topics"][name];

    let joints = topic("/pwf/lab1/arm/state/joint_states");
    let messages = joints["messages"].as_array().unwrap();
    assert_eq!(messages.len(), states - 1, "one JointState per arm state");
    for m in messages {
        let stamp = &m["header"]["stamp"];
        let t = stamp["sec"].as_i64().unwrap() * 1_000_000_000 + stamp["nanosec"].as_i64().unwrap();
        let i = ((t - T0) / 1_000_000) as f64;
        let position: Vec<f64> = serde_json::from_value(m["position"].clone()).unwrap();
        // serde_json reads decimals to within an ulp, not exactly (test a
        // checks the bridge's bits exactly).
        for (j, p) in position.iter().enumerate() {
            let expected = 0.1 * (j as f64 + 1.0) + 1e-5 * i;
            assert!(
                (p - expected).abs() <= 2.0 * f64::EPSILON * expected,
                "state {i}: {position:?}"
            );
        }
        assert_eq!(m["name"][0], "joint1");
        assert_eq!(m["header"]["frame_id"], "board");
    }
    let sequences: Vec<i64> = serde_json::from_value(joints["sequences"].clone()).unwrap();
    assert_eq!(
        sequences,
        (1..states as i64).collect::<Vec<_>>(),
        "rmw_zenoh's numbering"
    );
    assert_eq!(joints["gids"].as_array().unwrap().len(), 1);
    assert!(
        joints["key"].as_str().unwrap().starts_with(
            "0/pwf/lab1/arm/state/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9"
        ),
        "{}",
        joints["key"]
    );
    let wrench = &topic("/pwf/lab1/arm/state/wrench")["messages"][0]["wrench"]["force"];
    assert_eq!(wrench["y"], -0.2);
    let fingers = &topic("/pwf/lab1/arm/state/gripper/joint_states")["messages"][0];
    assert_eq!(fingers["position"], serde_json::json!([0.02, 0.02]));
    let images = topic("/pwf/lab1/arm/color/compressed")["messages"]
        .as_array()
        .unwrap();
    assert!(!images.is_empty());
    assert_eq!(images[0]["format"], "jpeg");
    assert_eq!(
        topic("/pwf/lab1/arm/audio_info")["messages"][0]["sample_rate"],
        48_000
    );
    assert!(!topic("/pwf/lab1/arm/audio")["messages"]
        .as_array()
        .unwrap()
        .is_empty());
    let events = topic("/pwf/lab1/events")["messages"].as_array().unwrap();
    assert_eq!(events.len(), 1);
    let event: serde_json::Value =
        serde_json::from_str(events[0]["data"].as_str().unwrap()).unwrap();
    assert_eq!(event["body"]["kind"], "run_start", "{event}");

    // The graph: the bridge's node, and a publisher token per topic.
    let tokens: Vec<&str> = seen["tokens"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    assert!(
        tokens.iter().any(|t| t.ends_with("/NN/%/%/pwf_ros2_out")),
        "{tokens:?}"
    );
    let publisher = tokens
        .iter()
        .find(|t| t.contains("/MP/%/%/pwf_ros2_out/%pwf%lab1%arm%state%joint_states/"))
        .unwrap_or_else(|| panic!("{tokens:?}"));
    assert!(
        publisher.contains(
            "/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e/"
        ),
        "{publisher}"
    );
    // The subscribing bridge is in the graph too.
    assert!(
        tokens.iter().any(|t| t
            .contains("/MS/%/%/pwf_arm/%franka_robot_state_broadcaster%measured_joint_states/")),
        "{tokens:?}"
    );
    assert_eq!(terminate(&mut to_ros.0).code(), Some(0));
    assert_eq!(terminate(&mut from_ros.0).code(), Some(0));
    drop(dir);
}

#[test]
fn e_a_recording_becomes_a_ros_2_bag_that_rosbags_and_mcap_ros2_read() {
    let (dir, recording) = {
        let _one = one_heavy_rig_at_a_time();
        let protocol = protocol("apple", "1", 1, "max");
        let protocol: Vec<&str> = protocol.iter().map(String::as_str).collect();
        recorded_sim_run("ros2-bag", &protocol)
    };
    let bag = dir.join("lab1-ros2.mcap");
    let written = run_ok(
        pwf()
            .arg("ros2-bag")
            .arg(dir.join("lab1.mcap"))
            .arg("--out")
            .arg(&bag),
    );
    assert!(String::from_utf8_lossy(&written.stdout).contains("ROS 2 messages"));
    // Never over a file that exists.
    let again = pwf()
        .arg("ros2-bag")
        .arg(dir.join("lab1.mcap"))
        .arg("--out")
        .arg(&bag)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));

    let out = Command::new(ros2_python())
        .arg(source_tree().join("tests/ros2/read_bag.py"))
        .arg(&bag)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let streams = decoded(&recording);
    let count = |key: &str| streams.get(key).map_or(0, Vec::len) as u64;
    let topic = |name: &str| &read["rosbags"][name];
    let arm = count("pwf/lab1/arm/state");
    assert!(arm > 1000, "{arm} arm states");
    for (name, ros_type) in [
        (
            "/pwf/lab1/arm/state/joint_states",
            "sensor_msgs/msg/JointState",
        ),
        (
            "/pwf/lab1/arm/state/gripper/joint_states",
            "sensor_msgs/msg/JointState",
        ),
        (
            "/pwf/lab1/arm/state/wrench",
            "geometry_msgs/msg/WrenchStamped",
        ),
        ("/pwf/lab1/arm/state/pose", "geometry_msgs/msg/PoseStamped"),
    ] {
        assert_eq!(topic(name)["type"], ros_type, "{name}");
        assert_eq!(topic(name)["count"], arm, "{name}");
        assert_eq!(read["mcap_ros2"][name], arm, "{name}");
    }
    assert_eq!(
        topic("/pwf/lab1/cam_overhead/color/compressed")["count"],
        count("pwf/lab1/cam-overhead/color")
    );
    // Both libraries read every topic alike.
    for (name, seen) in read["rosbags"].as_object().unwrap() {
        assert_eq!(read["mcap_ros2"][name], seen["count"], "{name}");
    }
    assert_eq!(topic("/pwf/lab1/events")["count"], count("pwf/lab1/events"));
    assert_eq!(
        topic("/pwf/lab1/mic_board/audio")["count"],
        count("pwf/lab1/mic-board/audio")
    );
    assert_eq!(topic("/pwf/lab1/mic_board/audio_info")["count"], 1);
    // The first state, as pwf recorded it.
    let AnySample::ArmState(first) = &streams["pwf/lab1/arm/state"][0] else {
        panic!()
    };
    let position: Vec<f64> = serde_json::from_value(read["joint_position"].clone()).unwrap();
    for (p, q) in position.iter().zip(first.body.joint_position_rad) {
        assert!(
            (p - q).abs() <= 2.0 * f64::EPSILON * q.abs(),
            "{position:?}"
        );
    }
    let stamp = &read["joint_stamp"];
    assert_eq!(
        stamp[0].as_i64().unwrap() * 1_000_000_000 + stamp[1].as_i64().unwrap(),
        first.t_ns
    );
    let event: serde_json::Value = serde_json::from_str(read["event"].as_str().unwrap()).unwrap();
    assert_eq!(event["body"]["kind"], "run_start", "{event}");
}

/// The arm states the reference robot side published during its goal of
/// `skill`, from its `--report`, as pwf's `ArmState` samples (z, push
/// force, gripper width and force: what P reads).
fn reported_states(report: &std::path::Path, skill: &str) -> Vec<Sample<ArmState>> {
    let text = std::fs::read_to_string(report).expect("the robot side's report");
    let goal: serde_json::Value = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|g| g["skill"] == skill)
        .unwrap_or_else(|| panic!("no {skill} goal in the report:\n{text}"));
    assert_eq!(
        goal["state"], 1,
        "the {skill} goal succeeded: {}",
        goal["goal"]
    );
    goal["states"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(seq, s)| {
            let v = |i: usize| s[i].as_f64().unwrap();
            let body = ArmState {
                joint_position_rad: [0.0; 7],
                joint_velocity_rad_s: [0.0; 7],
                joint_torque_nm: [0.0; 7],
                ee_position_m: [0.5, 0.0, v(1)],
                ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
                wrench: [0.0, 0.0, v(2), 0.0, 0.0, 0.0],
                gripper_width_m: v(3),
                gripper_force_n: v(4),
            };
            Sample {
                t_ns: s[0].as_i64().unwrap(),
                seq: seq as u64,
                body,
            }
        })
        .collect()
}

/// deploy/ros2/robot_side.py on `endpoint` in `key_format`, ready, its
/// goals reported to `report`; stopped when dropped.
fn start_robot_side(endpoint: &str, key_format: &str, report: &std::path::Path) -> KillOnDrop {
    let mut robot = Command::new(ros2_python())
        .arg(source_tree().join("deploy/ros2/robot_side.py"))
        .args([
            "--connect",
            endpoint,
            "--key-format",
            key_format,
            "--report",
        ])
        .arg(report)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("starting the robot side");
    let mut ready = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(robot.stdout.take().unwrap()),
        &mut ready,
    )
    .unwrap();
    let robot = KillOnDrop(robot);
    assert!(ready.starts_with("robot side ready"), "{ready:?}");
    robot
}

#[test]
fn f_the_conductor_plays_a_trial_on_the_reference_ros_2_arm_recorded_whole_with_its_p() {
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start_with(&source_tree().join("tests/ros2/rmw_zenohd.json5"));
    let dir = scratch("ros2-robot-side");
    let report = dir.join("robot.jsonl");
    let _robot = start_robot_side(&zenohd.endpoint, "rmw_zenoh", &report);

    let recording = dir.join("play.mcap");
    let mut rig = sim_rig(
        &zenohd.endpoint,
        None,
        &recording,
        protocol("banana", "5", 1, "1"),
        &[(
            "lab",
            &["recorder", "arm", "cam-overhead", "mic-board", "conductor"],
        )],
    );
    for gone in ["cam-side", "mic-hand", "analyzer"] {
        rig.agents.remove(gone);
    }
    let mapping = source_tree().join("deploy/ros2/franka.toml");
    rig.agents.insert(
        "arm".into(),
        pwf::rig::AgentDef::new(
            pwf::rig::Kind::Ros2,
            &["--mapping", mapping.to_str().unwrap()],
        ),
    );
    let rig_file = dir.join("rig.toml");
    write_rig_file(&rig_file, &rig);
    let up = run_ok(
        pwf()
            .args(["rig", "up", "--rig-file"])
            .arg(&rig_file)
            .args(["--host", "lab", "--out"])
            .arg(&*dir),
    );
    let summary = String::from_utf8_lossy(&up.stdout);
    assert!(
        summary.contains("complete: every published sample is in the recording"),
        "{summary}"
    );
    println!("{summary}");

    let features = dir.join("features");
    pwf_features(&recording, &features);
    let trials = trials_csv(&features);
    let row = trials.values().next().expect("one trial");
    let recorded = |column: &str| -> f64 {
        row[column]
            .parse()
            .unwrap_or_else(|_| panic!("{column} of {row:?}"))
    };
    // The same P from the robot's own states and from the recording.
    let (z_f, delta_z) =
        pwf_analyzer::proprio::push_depth(&reported_states(&report, "push")).unwrap();
    let w_g = pwf_analyzer::proprio::grasp_width(&reported_states(&report, "grasp")).unwrap();
    assert_eq!(recorded("z_f_m"), z_f);
    assert_eq!(recorded("delta_z_m"), delta_z);
    assert_eq!(recorded("w_g_m"), w_g);
    // The item gives as its springs say: 2000 N/m under the push (from
    // contact at 0.5 N to 9.9 N, a target reached), 20 000 N/m across the
    // grasp of its 40 mm (to 59.4 N), within a step of the motion.
    use pwf_analyzer::proprio::{CONTACT_FORCE_N, GRASP_TARGET_N, PUSH_TARGET_N, TARGET_TOLERANCE};
    let reached = |target: f64| target * (1.0 - TARGET_TOLERANCE);
    let expected_dz = (reached(PUSH_TARGET_N) - CONTACT_FORCE_N) / 2000.0;
    assert!((delta_z - expected_dz).abs() < 2e-5, "Δz {delta_z} m");
    let expected_w = 0.04 - reached(GRASP_TARGET_N) / 20_000.0;
    assert!((w_g - expected_w).abs() < 5e-5, "w_g {w_g} m");
}

#[test]
fn g_a_goal_asked_twice_a_cancel_and_a_stop_reach_the_ros_2_arm_safely() {
    use pwf_protocol::messages::{Action, Command, GoalState};
    let _one = one_heavy_rig_at_a_time();
    let zenohd = Zenohd::start_with(&source_tree().join("tests/ros2/rmw_zenohd.json5"));
    let dir = scratch("ros2-robot-control");
    let report = dir.join("robot.jsonl");
    // The ros2dds bridge's key format here; rmw_zenoh's in test f.
    let _robot = start_robot_side(&zenohd.endpoint, "ros2dds", &report);
    let mapping = source_tree().join("deploy/ros2/franka.toml");
    let _bridge = KillOnDrop(spawn_pwf(
        &[
            "agent",
            "ros2",
            "--mapping",
            mapping.to_str().unwrap(),
            "--key-format",
            "ros2dds",
        ],
        &zenohd.endpoint,
        Stdio::null(),
    ));
    let session = zenoh_client(&zenohd.endpoint);
    wait_until("the bridge", || status(&session, "arm").is_some());
    let trial = pwf_agents::world::catalog::trial(
        &pwf_agents::world::catalog::food("banana", false).unwrap(),
        5,
        0,
    );
    let ask =
        |command: &Command| try_command(&session, "arm", command).expect("the bridge answers");
    let skill = |action, goal: &str| Command::Skill {
        action,
        trial: trial.clone(),
        start_ns: pwf_protocol::time::now_ns(),
        goal: goal.into(),
    };
    let state = |reply: pwf_protocol::messages::CommandReply| {
        reply.goal.unwrap_or_else(|| panic!("no goal")).state
    };
    assert_eq!(state(ask(&skill(Action::Push, "g1"))), GoalState::Running);
    // Asked again: answered from the book, not carried out again.
    assert_eq!(state(ask(&skill(Action::Push, "g1"))), GoalState::Running);
    // The robot refuses a second goal while the first runs.
    let busy = ask(&skill(Action::Reset, "g2"));
    assert!(!busy.ok, "{busy:?}");
    assert!(
        busy.detail
            .as_deref()
            .unwrap()
            .contains("g1 is still running"),
        "{busy:?}"
    );
    std::thread::sleep(std::time::Duration::from_millis(300));
    let cancelled = ask(&Command::Cancel { goal: "g1".into() });
    let cancelled = cancelled.goal.unwrap();
    assert_eq!(cancelled.state, GoalState::Cancelled, "{cancelled:?}");
    assert!(cancelled.end_ns.is_some(), "{cancelled:?}");

    // After a stop no goal is taken until Resume.
    assert_eq!(state(ask(&skill(Action::Push, "g3"))), GoalState::Running);
    let stopped = ask(&Command::Stop);
    assert!(stopped.ok, "{stopped:?}");
    let refused = ask(&skill(Action::Reset, "g4"));
    assert!(!refused.ok, "{refused:?}");
    assert!(ask(&Command::Resume).ok);
    // A reset from home is over at once: its answer may already say so.
    let taken = state(ask(&skill(Action::Reset, "g5")));
    assert!(
        matches!(taken, GoalState::Running | GoalState::Succeeded),
        "{taken:?}"
    );
    wait_until("the reset", || {
        state(ask(&Command::Result { goal: "g5".into() })) == GoalState::Succeeded
    });
    assert_eq!(
        ask(&Command::Result { goal: "g3".into() })
            .goal
            .unwrap()
            .state,
        GoalState::Stopped
    );

    // The robot carried out g1 once (cancelled), g3 (stopped) and g5.
    let text = std::fs::read_to_string(&report).unwrap();
    let ended: Vec<(String, u64)> = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .map(|g| {
            (
                g["goal"].as_str().unwrap().to_owned(),
                g["state"].as_u64().unwrap(),
            )
        })
        .collect();
    let expected = [("g1", 2), ("g3", 3), ("g5", 1)].map(|(g, s)| (g.to_owned(), s));
    assert_eq!(ended, expected);
}
