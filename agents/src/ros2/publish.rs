//! `pwf agent ros2 --publish`: the rig's streams as ROS 2 topics, for
//! `ros2 topic echo`, `ros2 bag record`, RViz and a lab's own nodes.
//!
//! Every sample on `pwf/<rig>/**` of a type ROS has a standard message for
//! is published on a topic under `--namespace` (`/pwf`), named after its
//! key (`-` becomes `_`, which ROS names cannot hold):
//!
//! | pwf | ROS 2 topics |
//! |---|---|
//! | `pwf/lab1/arm/state` (`ArmState`) | `/pwf/lab1/arm/state/joint_states` (JointState, `joint1`…`joint7`), `/pwf/lab1/arm/state/gripper/joint_states` (JointState, two fingers of half the width each, half the force each), `/pwf/lab1/arm/state/wrench` (WrenchStamped), `/pwf/lab1/arm/state/pose` (PoseStamped) |
//! | `pwf/lab1/cam-overhead/color` (`Image`) | `/pwf/lab1/cam_overhead/color/compressed` (CompressedImage) for JPEG and PNG, `/pwf/lab1/cam_overhead/color` (Image, rgb8 or mono16) for raw |
//! | `pwf/lab1/mic-board/audio` (`AudioChunk`) | `/pwf/lab1/mic_board/audio` (audio_common's AudioDataStamped) and `/pwf/lab1/mic_board/audio_info` (AudioInfo) |
//! | `pwf/lab1/events` (`Event`) | `/pwf/lab1/events` (std_msgs/String: the sample as JSON, envelope included) |
//!
//! Stamps are the samples' capture times; frames are `board` (pwf's base
//! frame, z = 0 on the board) and the image's own. On rmw_zenoh each topic
//! is announced with a publisher token of node `pwf_<agent>`, so `ros2
//! topic list` shows it from its first sample on, and each put carries
//! rmw_zenoh's attachment: sequence number from 1, source time, GID.

use std::collections::HashMap;

use anyhow::{anyhow, Result};
use pwf_agent::{Agent, Input};
use pwf_protocol::codec::{self, AnySample, Decoded};
use pwf_protocol::messages::{
    ArmState, AudioChunk, Image as PwfImage, ImageEncoding, SampleFormat,
};
use pwf_protocol::Sample;
use pwf_ros2::graph::{gid_of, EntityKind, Node, Qos};
use pwf_ros2::msg::{
    AudioData, AudioDataStamped, AudioInfo, CompressedImage, Header, Image, JointState, Point,
    Pose, PoseStamped, Quaternion, StringMessage, Time, Vector3, Wrench, WrenchStamped,
};
use pwf_ros2::{Attachment, Endianness, Gid, KeyFormat, RosMessage};
use zenoh::qos::CongestionControl;
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

/// pwf's base frame: x forward, y left, z up, z = 0 on the board.
const FRAME: &str = "board";

/// A ROS topic pwf publishes on.
struct RosTopic {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: Option<Gid>,
    sequence: i64,
    ros_type: &'static str,
    _token: Option<zenoh::liveliness::LivelinessToken>,
}

impl RosTopic {
    async fn put<T: RosMessage>(&mut self, message: &T) -> Result<()> {
        debug_assert_eq!(T::TYPE, self.ros_type);
        self.sequence += 1;
        let payload = pwf_ros2::encode(message, Endianness::Little);
        let put = self.publisher.put(payload);
        let put = match self.gid {
            Some(gid) => put.attachment(
                Attachment {
                    sequence: self.sequence,
                    source_ns: pwf_protocol::time::now_ns(),
                    gid,
                }
                .to_bytes(),
            ),
            None => put,
        };
        put.await
            .map_err(|e| anyhow!("publishing on {}: {e}", self.publisher.key_expr()))
    }
}

/// The ROS side: a node (on rmw_zenoh) and its topics.
struct RosSide<'a> {
    agent: &'a Agent,
    format: KeyFormat,
    namespace: String,
    node: Option<Node>,
    topics: HashMap<String, RosTopic>,
    next_entity: u64,
    /// The format last announced of each audio stream.
    audio_formats: HashMap<String, AudioInfo>,
}

/// A ROS name's token from a pwf key chunk: ROS allows `[A-Za-z0-9_]`.
fn ros_token(chunk: &str) -> String {
    chunk.replace('-', "_")
}

impl RosSide<'_> {
    /// The topic `suffix` under the sample key's name, declared on first use.
    async fn topic<T: RosMessage>(
        &mut self,
        key: &str,
        suffix: &str,
        lossless: bool,
    ) -> Result<&mut RosTopic> {
        let base: Vec<String> = key.split('/').skip(1).map(ros_token).collect();
        let mut name = format!("{}/{}", self.namespace, base.join("/"));
        if !suffix.is_empty() {
            name = format!("{name}/{suffix}");
        }
        if !self.topics.contains_key(&name) {
            let qos = Qos {
                reliable: lossless,
                ..Qos::default()
            };
            let token = self.node.as_ref().map(|node| {
                self.next_entity += 1;
                node.entity_token(
                    EntityKind::Publisher,
                    self.next_entity,
                    &name,
                    T::TYPE,
                    T::HASH,
                    &qos,
                )
            });
            let publisher = self
                .agent
                .session()
                .declare_publisher(self.format.topic_key(&name, T::TYPE, T::HASH))
                .congestion_control(if lossless {
                    CongestionControl::Block
                } else {
                    CongestionControl::Drop
                })
                .await
                .map_err(|e| anyhow!("declaring the publisher of {name}: {e}"))?;
            let declared = match &token {
                Some(token) => Some(
                    self.agent
                        .session()
                        .liveliness()
                        .declare_token(token)
                        .await
                        .map_err(|e| anyhow!("declaring {token}: {e}"))?,
                ),
                None => None,
            };
            tracing::info!("publishing {key} on ROS topic {name} ({})", T::TYPE);
            self.topics.insert(
                name.clone(),
                RosTopic {
                    publisher,
                    gid: token.as_deref().map(gid_of),
                    sequence: 0,
                    ros_type: T::TYPE,
                    _token: declared,
                },
            );
        }
        Ok(self.topics.get_mut(&name).expect("declared above"))
    }

    async fn put<T: RosMessage>(
        &mut self,
        key: &str,
        suffix: &str,
        lossless: bool,
        message: &T,
    ) -> Result<()> {
        self.topic::<T>(key, suffix, lossless)
            .await?
            .put(message)
            .await
    }
}

fn header(t_ns: i64, frame: &str) -> Header {
    Header {
        stamp: Time::from_ns(t_ns),
        frame_id: frame.to_owned(),
    }
}

fn arm_messages(t_ns: i64, s: &ArmState) -> (JointState, JointState, WrenchStamped, PoseStamped) {
    let joints = JointState {
        header: header(t_ns, FRAME),
        name: (1..=s.joint_position_rad.len())
            .map(|j| format!("joint{j}"))
            .collect(),
        position: s.joint_position_rad.to_vec(),
        velocity: s.joint_velocity_rad_s.to_vec(),
        effort: s.joint_torque_nm.to_vec(),
    };
    let fingers = JointState {
        header: header(t_ns, FRAME),
        name: vec!["finger_joint1".into(), "finger_joint2".into()],
        position: vec![s.gripper_width_m / 2.0; 2],
        velocity: vec![],
        effort: vec![s.gripper_force_n / 2.0; 2],
    };
    let [fx, fy, fz, tx, ty, tz] = s.wrench;
    let wrench = WrenchStamped {
        header: header(t_ns, FRAME),
        wrench: Wrench {
            force: Vector3 {
                x: fx,
                y: fy,
                z: fz,
            },
            torque: Vector3 {
                x: tx,
                y: ty,
                z: tz,
            },
        },
    };
    let [x, y, z] = s.ee_position_m;
    let [qx, qy, qz, qw] = s.ee_orientation_xyzw;
    let pose = PoseStamped {
        header: header(t_ns, FRAME),
        pose: Pose {
            position: Point { x, y, z },
            orientation: Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        },
    };
    (joints, fingers, wrench, pose)
}

fn audio_info(chunk: &AudioChunk) -> AudioInfo {
    let (format, bits) = match chunk.format {
        SampleFormat::S16le => ("S16LE", 16),
        SampleFormat::F32le => ("F32LE", 32),
    };
    AudioInfo {
        channels: chunk.channels.min(255) as u8,
        sample_rate: chunk.sample_rate_hz,
        sample_format: format.into(),
        bitrate: chunk.sample_rate_hz * u32::from(chunk.channels) * bits,
        coding_format: "wave".into(),
    }
}

/// Publishes one pwf sample on its ROS topics, if ROS has a standard
/// message for its type.
async fn republish(ros: &mut RosSide<'_>, key: &str, sample: AnySample) -> Result<()> {
    match sample {
        AnySample::ArmState(Sample { t_ns, body, .. }) => {
            let (joints, fingers, wrench, pose) = arm_messages(t_ns, &body);
            ros.put(key, "joint_states", true, &joints).await?;
            ros.put(key, "gripper/joint_states", true, &fingers).await?;
            ros.put(key, "wrench", true, &wrench).await?;
            ros.put(key, "pose", true, &pose).await?;
        }
        AnySample::Image(Sample { t_ns, body, .. }) => {
            let PwfImage {
                width,
                height,
                encoding,
                frame_id,
                data,
            } = body;
            let header = header(t_ns, &frame_id);
            match encoding {
                ImageEncoding::Jpeg | ImageEncoding::Png => {
                    let format = if encoding == ImageEncoding::Jpeg {
                        "jpeg"
                    } else {
                        "png"
                    };
                    let message = CompressedImage {
                        header,
                        format: format.into(),
                        data,
                    };
                    ros.put(key, "compressed", false, &message).await?;
                }
                ImageEncoding::Rgb8 | ImageEncoding::Mono16 => {
                    let (name, bytes) = if encoding == ImageEncoding::Rgb8 {
                        ("rgb8", 3)
                    } else {
                        ("mono16", 2)
                    };
                    let message = Image {
                        header,
                        height,
                        width,
                        encoding: name.into(),
                        is_bigendian: 0,
                        step: width * bytes,
                        data,
                    };
                    ros.put(key, "", false, &message).await?;
                }
            }
        }
        AnySample::AudioChunk(Sample { t_ns, body, .. }) => {
            let info = audio_info(&body);
            let message = AudioDataStamped {
                header: header(t_ns, "microphone"),
                audio: AudioData { data: body.data },
            };
            // Before its chunk, so that a subscriber knows the format it is in.
            if ros.audio_formats.get(key) != Some(&info) {
                ros.put(&format!("{key}_info"), "", true, &info).await?;
                ros.audio_formats.insert(key.to_owned(), info);
            }
            ros.put(key, "", true, &message).await?;
        }
        AnySample::Event(sample) => {
            let json = serde_json::to_string(&sample).expect("an event serializes to JSON");
            ros.put(key, "", true, &StringMessage { data: json })
                .await?;
        }
        _ => {}
    }
    Ok(())
}

/// Runs the publishing bridge until `agent`'s subscription ends.
pub async fn run(agent: &Agent, format: KeyFormat, namespace: &str, domain: u32) -> Result<()> {
    let namespace = pwf_ros2::fully_qualified(namespace)?;
    let node = match format {
        KeyFormat::RmwZenoh { .. } => {
            let name = format!("pwf_{}", ros_token(agent.name().as_str()));
            Some(Node::new(
                domain,
                &agent.session().zid().to_string(),
                0,
                "/",
                &name,
            )?)
        }
        KeyFormat::Ros2Dds => None,
    };
    let _node_token = match &node {
        Some(node) => Some(
            agent
                .session()
                .liveliness()
                .declare_token(node.token())
                .await
                .map_err(|e| anyhow!("declaring the ROS node: {e}"))?,
        ),
        None => None,
    };
    let mut ros = RosSide {
        agent,
        format,
        namespace,
        node,
        topics: HashMap::new(),
        next_entity: 0,
        audio_formats: HashMap::new(),
    };
    let input: Input = agent.input(&agent.rig().all_data(), "pwf samples");
    let subscriber = agent
        .session()
        .declare_subscriber(agent.rig().all_data())
        .history(HistoryConfig::default().detect_late_publishers())
        .recovery(RecoveryConfig::default().heartbeat())
        .await
        .map_err(|e| anyhow!("subscribing to the rig: {e}"))?;
    while let Ok(sample) = subscriber.recv_async().await {
        input.received();
        let key = sample.key_expr().as_str().to_owned();
        let encoding = sample.encoding().to_string();
        let decoded = codec::schema_of_encoding(&encoding)
            .and_then(|schema| codec::decode_any(schema, &sample.payload().to_bytes()));
        match decoded {
            Ok(Decoded::Known(known)) => republish(&mut ros, &key, known).await?,
            // A type of a lab's own: ROS has no message for it.
            Ok(Decoded::Opaque(_)) => {}
            Err(why) => input.malformed(format!("{key}: {why}")),
        }
    }
    Ok(())
}
