//! pwf's samples as ROS 2 messages: one conversion for the live bridge
//! (`pwf agent ros2 --publish`) and for ROS 2 bags (`pwf ros2-bag`), so
//! that a topic live and in a bag are the same.
//!
//! A sample on `pwf/<rig>/<agent>/<stream>` goes to topics under a
//! namespace (`/pwf`) named after its key, `-` made `_` (ROS names hold
//! `[A-Za-z0-9_]` only):
//!
//! | pwf | ROS 2 topics |
//! |---|---|
//! | `ArmState` on `pwf/lab1/arm/state` | `/pwf/lab1/arm/state/joint_states` (JointState, `joint1`…`joint7`), `…/state/gripper/joint_states` (two fingers, half the width and half the force each), `…/state/wrench` (WrenchStamped), `…/state/pose` (PoseStamped) |
//! | `Image` on `pwf/lab1/cam-overhead/color` | `/pwf/lab1/cam_overhead/color/compressed` (CompressedImage) for JPEG and PNG, `/pwf/lab1/cam_overhead/color` (Image, rgb8 or mono16) for raw |
//! | `AudioChunk` on `pwf/lab1/mic-board/audio` | `/pwf/lab1/mic_board/audio` (audio_common's AudioDataStamped), and `/pwf/lab1/mic_board/audio_info` (AudioInfo) before the first chunk and whenever the format changes |
//! | `Event` on `pwf/lab1/events` | `/pwf/lab1/events` (std_msgs/String: the sample as JSON, envelope included) |
//!
//! Stamps are the samples' capture times. The arm's frame is `board`, pwf's
//! base frame (z = 0 on the board); an image keeps its own.

use std::collections::HashMap;

use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{
    ArmState, AudioChunk, Image as PwfImage, ImageEncoding, SampleFormat,
};
use pwf_protocol::Sample;

use crate::cdr::{encode, Endianness};
use crate::msg::{
    AudioData, AudioDataStamped, AudioInfo, CompressedImage, Header, Image, JointState, Point,
    Pose, PoseStamped, Quaternion, RosMessage, StringMessage, Time, Vector3, Wrench, WrenchStamped,
};

/// pwf's base frame: x forward, y left, z up, z = 0 on the board.
pub const FRAME: &str = "board";

/// One ROS message of a converted sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// `sensor_msgs/msg/JointState`.
    JointState(JointState),
    /// `geometry_msgs/msg/WrenchStamped`.
    WrenchStamped(WrenchStamped),
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped(PoseStamped),
    /// `sensor_msgs/msg/Image`.
    Image(Image),
    /// `sensor_msgs/msg/CompressedImage`.
    CompressedImage(CompressedImage),
    /// `audio_common_msgs/msg/AudioDataStamped`.
    AudioDataStamped(AudioDataStamped),
    /// `audio_common_msgs/msg/AudioInfo`.
    AudioInfo(AudioInfo),
    /// `std_msgs/msg/String`.
    String(StringMessage),
}

macro_rules! each_message {
    ($self:ident, $m:ident => $body:expr) => {
        match $self {
            Message::JointState($m) => $body,
            Message::WrenchStamped($m) => $body,
            Message::PoseStamped($m) => $body,
            Message::Image($m) => $body,
            Message::CompressedImage($m) => $body,
            Message::AudioDataStamped($m) => $body,
            Message::AudioInfo($m) => $body,
            Message::String($m) => $body,
        }
    };
}

/// The `RosMessage` constants of a message's type.
fn constants<T: RosMessage>(_: &T) -> (&'static str, &'static str, &'static str) {
    (T::TYPE, T::HASH, T::DEFINITION)
}

impl Message {
    /// Its ROS type, `pkg/msg/Name`.
    pub fn ros_type(&self) -> &'static str {
        each_message!(self, m => constants(m).0)
    }

    /// Its type's RIHS01 hash.
    pub fn hash(&self) -> &'static str {
        each_message!(self, m => constants(m).1)
    }

    /// Its type's `ros2msg` definition.
    pub fn definition(&self) -> &'static str {
        each_message!(self, m => constants(m).2)
    }

    /// Its CDR, header included, little-endian as every ROS 2 node writes.
    pub fn to_cdr(&self) -> Vec<u8> {
        each_message!(self, m => encode(m, Endianness::Little))
    }
}

/// A converted sample's message and the topic it goes on.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// Fully qualified ROS topic.
    pub topic: String,
    /// The message.
    pub message: Message,
    /// Whether the stream must not drop (all but images).
    pub lossless: bool,
}

/// The conversion of a rig's samples; it remembers each audio stream's
/// format, to announce it again only when it changes.
#[derive(Debug)]
pub struct ToRos {
    namespace: String,
    audio_formats: HashMap<String, AudioInfo>,
}

/// A ROS name's token from a pwf key chunk.
fn ros_token(chunk: &str) -> String {
    chunk.replace('-', "_")
}

fn header(t_ns: i64, frame: &str) -> Header {
    Header {
        stamp: Time::from_ns(t_ns),
        frame_id: frame.to_owned(),
    }
}

impl ToRos {
    /// Topics under `namespace`, fully qualified (`/pwf`).
    pub fn new(namespace: &str) -> Self {
        Self {
            namespace: namespace.trim_end_matches('/').to_owned(),
            audio_formats: HashMap::new(),
        }
    }

    /// The topic of key `key` (`pwf/<rig>/...`), with `suffix` if not empty.
    fn topic(&self, key: &str, suffix: &str) -> String {
        let base: Vec<String> = key.split('/').skip(1).map(ros_token).collect();
        let topic = format!("{}/{}", self.namespace, base.join("/"));
        if suffix.is_empty() {
            topic
        } else {
            format!("{topic}/{suffix}")
        }
    }

    /// The ROS messages of `sample`, received on `key`; none for a type
    /// ROS has no standard message for.
    pub fn convert(&mut self, key: &str, sample: AnySample) -> Vec<Output> {
        let out = |topic: String, message: Message, lossless: bool| Output {
            topic,
            message,
            lossless,
        };
        match sample {
            AnySample::ArmState(Sample { t_ns, body, .. }) => {
                let [joints, fingers, wrench, pose] = arm(t_ns, &body);
                vec![
                    out(self.topic(key, "joint_states"), joints, true),
                    out(self.topic(key, "gripper/joint_states"), fingers, true),
                    out(self.topic(key, "wrench"), wrench, true),
                    out(self.topic(key, "pose"), pose, true),
                ]
            }
            AnySample::Image(Sample { t_ns, body, .. }) => {
                let compressed = matches!(body.encoding, ImageEncoding::Jpeg | ImageEncoding::Png);
                let topic = self.topic(key, if compressed { "compressed" } else { "" });
                vec![out(topic, image(t_ns, body), false)]
            }
            AnySample::AudioChunk(Sample { t_ns, body, .. }) => {
                let info = audio_info(&body);
                let mut messages = Vec::new();
                // Before its chunk, so that a subscriber knows the format.
                if self.audio_formats.get(key) != Some(&info) {
                    self.audio_formats.insert(key.to_owned(), info.clone());
                    messages.push(out(
                        self.topic(&format!("{key}_info"), ""),
                        Message::AudioInfo(info),
                        true,
                    ));
                }
                let chunk = AudioDataStamped {
                    header: header(t_ns, "microphone"),
                    audio: AudioData { data: body.data },
                };
                messages.push(out(
                    self.topic(key, ""),
                    Message::AudioDataStamped(chunk),
                    true,
                ));
                messages
            }
            AnySample::Event(sample) => {
                let data = serde_json::to_string(&sample).expect("an event serializes to JSON");
                vec![out(
                    self.topic(key, ""),
                    Message::String(StringMessage { data }),
                    true,
                )]
            }
            _ => Vec::new(),
        }
    }
}

fn arm(t_ns: i64, s: &ArmState) -> [Message; 4] {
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
    [
        Message::JointState(joints),
        Message::JointState(fingers),
        Message::WrenchStamped(wrench),
        Message::PoseStamped(pose),
    ]
}

fn image(t_ns: i64, image: PwfImage) -> Message {
    let header = header(t_ns, &image.frame_id);
    match image.encoding {
        ImageEncoding::Jpeg | ImageEncoding::Png => Message::CompressedImage(CompressedImage {
            header,
            format: if image.encoding == ImageEncoding::Jpeg {
                "jpeg"
            } else {
                "png"
            }
            .into(),
            data: image.data,
        }),
        ImageEncoding::Rgb8 | ImageEncoding::Mono16 => {
            let (encoding, bytes) = if image.encoding == ImageEncoding::Rgb8 {
                ("rgb8", 3)
            } else {
                ("mono16", 2)
            };
            Message::Image(Image {
                header,
                height: image.height,
                width: image.width,
                encoding: encoding.into(),
                is_bigendian: 0,
                step: image.width * bytes,
                data: image.data,
            })
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_protocol::messages::{AudioChunk, Event};

    #[test]
    fn topics_and_types_of_each_kind_of_sample() {
        let mut ros = ToRos::new("/pwf");
        let chunk = |rate| {
            AnySample::AudioChunk(Sample {
                seq: 0,
                t_ns: 5,
                body: AudioChunk {
                    sample_rate_hz: rate,
                    channels: 1,
                    format: SampleFormat::S16le,
                    first_frame: 0,
                    data: vec![0; 4],
                },
            })
        };
        let topics = |outs: Vec<Output>| -> Vec<(String, &'static str)> {
            outs.into_iter()
                .map(|o| (o.topic, o.message.ros_type()))
                .collect()
        };
        assert_eq!(
            topics(ros.convert("pwf/lab1/mic-board/audio", chunk(48_000))),
            [
                ("/pwf/lab1/mic_board/audio_info".into(), AudioInfo::TYPE),
                ("/pwf/lab1/mic_board/audio".into(), AudioDataStamped::TYPE)
            ]
        );
        // The same format again: no info; another: info again.
        assert_eq!(
            ros.convert("pwf/lab1/mic-board/audio", chunk(48_000)).len(),
            1
        );
        assert_eq!(
            ros.convert("pwf/lab1/mic-board/audio", chunk(44_100)).len(),
            2
        );
        let event = AnySample::Event(Sample {
            seq: 3,
            t_ns: 9,
            body: Event::run_start(),
        });
        let out = ros.convert("pwf/lab1/events", event);
        let Message::String(text) = &out[0].message else {
            panic!("{out:?}")
        };
        assert!(
            text.data.contains("\"seq\":3") && text.data.contains("run_start"),
            "{}",
            text.data
        );
        assert_eq!(out[0].topic, "/pwf/lab1/events");
    }
}
