//! The mapping file: which ROS 2 topics make which pwf streams, and how
//! their fields map.
//!
//! ```toml
//! [[topic]]
//! name = "/franka_robot_state_broadcaster/measured_joint_states"
//! type = "sensor_msgs/msg/JointState"
//! stream = "state"
//! rate_hz = 1000
//! joints = ["fr3_joint1", "fr3_joint2", "fr3_joint3", "fr3_joint4", "fr3_joint5", "fr3_joint6", "fr3_joint7"]
//! fields = { joint_position_rad = "position", joint_velocity_rad_s = "velocity", joint_torque_nm = "effort" }
//! ```
//!
//! A stream is made of the topics that name it, in the order the file gives
//! them. JointState, WrenchStamped and PoseStamped topics make an
//! `ArmState` stream together: every one of its fields must be mapped,
//! once, and the stream's first topic drives it (one state per message of
//! it, with the latest of the others). Image and CompressedImage make an
//! `Image` stream, AudioData and AudioDataStamped an `AudioChunk` stream,
//! one topic each.
//!
//! Fields, by the topic's type (the pwf field on the left, as `ArmState`
//! names it):
//! - JointState: `joint_position_rad`, `joint_velocity_rad_s`,
//!   `joint_torque_nm` from `position`, `velocity` or `effort`, one entry
//!   per name of `joints` (7); `gripper_width_m`, `gripper_force_n` from
//!   `position.sum` or `effort.sum` over `joints` (a gripper's fingers
//!   each report half the width);
//! - WrenchStamped: `wrench` from `wrench` (the wrench on the robot: food
//!   pushing up is +z) or `-wrench` (the one it exerts);
//! - PoseStamped: `ee_position_m` from `pose.position`, with `board_z_m`
//!   (the end effector's z with the fingertips on the board) taken off, and
//!   `ee_orientation_xyzw` from `pose.orientation`.
//!
//! An arm that takes pwf's playing skills says where its `pwf_msgs`
//! interface is ([`Skills`]): services `<namespace>/skill` and
//! `<namespace>/control`, topic `<namespace>/skill_status`.
//!
//! ```toml
//! [skills]
//! namespace = "/pwf_robot"
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use pwf_protocol::messages::JOINTS;
use pwf_ros2::msg::{
    AudioData, AudioDataStamped, AudioInfo, CompressedImage, Image, JointState, PoseStamped,
    WrenchStamped,
};
use pwf_ros2::{fully_qualified, RosMessage};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    topic: Vec<Entry>,
    #[serde(default)]
    skills: Option<SkillsEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SkillsEntry {
    namespace: String,
}

/// Where an arm's `pwf_msgs` interface is, by which the playing protocol
/// drives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skills {
    /// `pwf_msgs/srv/Skill`: `<namespace>/skill`.
    pub skill: String,
    /// `pwf_msgs/srv/Control`: `<namespace>/control`.
    pub control: String,
    /// `pwf_msgs/msg/SkillStatus`: `<namespace>/skill_status`.
    pub status: String,
}

impl Skills {
    fn under(namespace: &str) -> Result<Self> {
        let namespace = fully_qualified(namespace).context("[skills] namespace")?;
        Ok(Self {
            skill: format!("{namespace}/skill"),
            control: format!("{namespace}/control"),
            status: format!("{namespace}/skill_status"),
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    name: String,
    #[serde(rename = "type")]
    ros_type: String,
    stream: String,
    #[serde(default)]
    rate_hz: Option<f64>,
    #[serde(default)]
    joints: Vec<String>,
    #[serde(default)]
    fields: BTreeMap<String, String>,
    #[serde(default)]
    board_z_m: f64,
    /// An audio topic's `AudioInfo` topic.
    #[serde(default)]
    info: Option<String>,
}

/// A field of `ArmState` that a topic fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ArmField {
    /// `joint_position_rad`.
    JointPosition,
    /// `joint_velocity_rad_s`.
    JointVelocity,
    /// `joint_torque_nm`.
    JointTorque,
    /// `ee_position_m`.
    EePosition,
    /// `ee_orientation_xyzw`.
    EeOrientation,
    /// `wrench`.
    Wrench,
    /// `gripper_width_m`.
    GripperWidth,
    /// `gripper_force_n`.
    GripperForce,
}

impl ArmField {
    const ALL: [ArmField; 8] = [
        ArmField::JointPosition,
        ArmField::JointVelocity,
        ArmField::JointTorque,
        ArmField::EePosition,
        ArmField::EeOrientation,
        ArmField::Wrench,
        ArmField::GripperWidth,
        ArmField::GripperForce,
    ];

    fn name(self) -> &'static str {
        match self {
            ArmField::JointPosition => "joint_position_rad",
            ArmField::JointVelocity => "joint_velocity_rad_s",
            ArmField::JointTorque => "joint_torque_nm",
            ArmField::EePosition => "ee_position_m",
            ArmField::EeOrientation => "ee_orientation_xyzw",
            ArmField::Wrench => "wrench",
            ArmField::GripperWidth => "gripper_width_m",
            ArmField::GripperForce => "gripper_force_n",
        }
    }

    fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// One of JointState's arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointArray {
    /// `position`.
    Position,
    /// `velocity`.
    Velocity,
    /// `effort`.
    Effort,
}

impl JointArray {
    fn parse(name: &str) -> Option<Self> {
        match name {
            "position" => Some(Self::Position),
            "velocity" => Some(Self::Velocity),
            "effort" => Some(Self::Effort),
            _ => None,
        }
    }

    /// The array's name in the message.
    pub fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::Velocity => "velocity",
            Self::Effort => "effort",
        }
    }
}

/// What one topic of an arm stream contributes.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmPart {
    /// A JointState: per field, the array it comes from, whole (7 joints)
    /// or summed (a gripper's fingers).
    Joints {
        /// The joints, in the order pwf lists them; empty: the message's order.
        names: Vec<String>,
        /// pwf field ← array, and whether it is the sum over `names`.
        fields: Vec<(ArmField, JointArray, bool)>,
    },
    /// A WrenchStamped, times `sign`.
    Wrench {
        /// 1 for the wrench on the robot, -1 for the one it exerts.
        sign: f64,
    },
    /// A PoseStamped; which of position and orientation it gives.
    Pose {
        /// `ee_position_m`, lowered by `board_z_m`.
        position: bool,
        /// `ee_orientation_xyzw`.
        orientation: bool,
        /// The end effector's z on the board.
        board_z_m: f64,
    },
}

/// One ROS topic and what it feeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    /// Fully qualified topic name.
    pub name: String,
    /// Its ROS type.
    pub ros_type: &'static str,
    /// The type's RIHS01 hash.
    pub hash: &'static str,
}

/// A pwf stream made from ROS topics.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamMapping {
    /// An `ArmState` stream; `parts[0]` drives it.
    Arm {
        /// The pwf stream's name.
        stream: String,
        /// Its nominal rate, Hz (the driving topic's).
        rate_hz: f64,
        /// Its topics, each with what it fills.
        parts: Vec<(Topic, ArmPart)>,
    },
    /// An `Image` stream from an Image or CompressedImage topic.
    Image {
        /// The pwf stream's name.
        stream: String,
        /// Its nominal rate, Hz.
        rate_hz: f64,
        /// The topic.
        topic: Topic,
    },
    /// An `AudioChunk` stream from an audio topic and its AudioInfo topic.
    Audio {
        /// The pwf stream's name.
        stream: String,
        /// Its nominal rate (chunks per second), Hz.
        rate_hz: f64,
        /// The audio topic.
        topic: Topic,
        /// The AudioInfo topic that gives the chunks' format.
        info: Topic,
    },
}

/// A validated mapping file.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    /// The streams, in the file's order of first mention.
    pub streams: Vec<StreamMapping>,
    /// The arm's skill interface, if it takes the playing protocol's skills.
    pub skills: Option<Skills>,
}

/// The types a topic may have, by the stream kind they make.
const ARM_TYPES: [&str; 3] = [JointState::TYPE, WrenchStamped::TYPE, PoseStamped::TYPE];
const IMAGE_TYPES: [&str; 2] = [Image::TYPE, CompressedImage::TYPE];
const AUDIO_TYPES: [&str; 2] = [AudioData::TYPE, AudioDataStamped::TYPE];

/// Every type pwf maps, with its hash.
const HASHES: [(&str, &str); 8] = [
    (JointState::TYPE, JointState::HASH),
    (WrenchStamped::TYPE, WrenchStamped::HASH),
    (PoseStamped::TYPE, PoseStamped::HASH),
    (Image::TYPE, Image::HASH),
    (CompressedImage::TYPE, CompressedImage::HASH),
    (AudioData::TYPE, AudioData::HASH),
    (AudioDataStamped::TYPE, AudioDataStamped::HASH),
    (AudioInfo::TYPE, AudioInfo::HASH),
];

fn known_type(name: &str) -> Option<(&'static str, &'static str)> {
    HASHES
        .into_iter()
        .find(|(t, _)| *t == name && *t != AudioInfo::TYPE)
}

impl Mapping {
    /// Reads and checks a mapping file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the mapping file {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("mapping file {}", path.display()))
    }

    /// Every topic the bridge subscribes to.
    pub fn topics(&self) -> impl Iterator<Item = &Topic> {
        self.streams.iter().flat_map(|stream| match stream {
            StreamMapping::Arm { parts, .. } => parts.iter().map(|(t, _)| t).collect::<Vec<_>>(),
            StreamMapping::Image { topic, .. } => vec![topic],
            StreamMapping::Audio { topic, info, .. } => vec![topic, info],
        })
    }

    /// Checks a mapping file's text.
    pub fn parse(text: &str) -> Result<Self> {
        let file: File = toml::from_str(text)?;
        if file.topic.is_empty() {
            bail!("it maps no topic");
        }
        let mut by_stream: Vec<(String, Vec<Entry>)> = Vec::new();
        for entry in file.topic {
            match by_stream.iter_mut().find(|(s, _)| *s == entry.stream) {
                Some((_, entries)) => entries.push(entry),
                None => by_stream.push((entry.stream.clone(), vec![entry])),
            }
        }
        let streams = by_stream
            .into_iter()
            .map(|(stream, entries)| {
                stream_mapping(&stream, entries).with_context(|| format!("stream {stream:?}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let skills = file
            .skills
            .map(|s| Skills::under(&s.namespace))
            .transpose()?;
        if skills.is_some()
            && !streams
                .iter()
                .any(|s| matches!(s, StreamMapping::Arm { .. }))
        {
            bail!("[skills] needs an arm: no topic makes an ArmState stream");
        }
        Ok(Self { streams, skills })
    }
}

fn topic(entry: &Entry) -> Result<Topic> {
    let name = fully_qualified(&entry.name)?;
    let (ros_type, hash) = known_type(&entry.ros_type).with_context(|| {
        format!(
            "topic {name}: type {:?} is not one pwf maps ({})",
            entry.ros_type,
            ARM_TYPES
                .iter()
                .chain(&IMAGE_TYPES)
                .chain(&AUDIO_TYPES)
                .copied()
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    Ok(Topic {
        name,
        ros_type,
        hash,
    })
}

fn rate(entry: &Entry, default: f64) -> Result<f64> {
    match entry.rate_hz {
        Some(r) if !(r.is_finite() && r >= 0.0) => bail!("rate_hz {r} is not a rate"),
        Some(r) => Ok(r),
        None => Ok(default),
    }
}

fn stream_mapping(stream: &str, entries: Vec<Entry>) -> Result<StreamMapping> {
    let first = topic(&entries[0])?;
    let single = |kind: &str| -> Result<()> {
        if entries.len() > 1 {
            bail!(
                "an {kind} stream comes from one topic, and {} name it",
                entries.len()
            );
        }
        let e = &entries[0];
        if !e.fields.is_empty() || !e.joints.is_empty() {
            bail!(
                "topic {}: fields and joints belong to arm topics",
                first.name
            );
        }
        Ok(())
    };
    if IMAGE_TYPES.contains(&first.ros_type) {
        single("image")?;
        if entries[0].info.is_some() {
            bail!("topic {}: info belongs to audio topics", first.name);
        }
        return Ok(StreamMapping::Image {
            stream: stream.to_owned(),
            rate_hz: rate(&entries[0], 30.0)?,
            topic: first,
        });
    }
    if AUDIO_TYPES.contains(&first.ros_type) {
        single("audio")?;
        let info = entries[0].info.as_deref().with_context(|| {
            format!(
                "topic {}: an audio topic needs its AudioInfo topic (info = ...)",
                first.name
            )
        })?;
        return Ok(StreamMapping::Audio {
            stream: stream.to_owned(),
            rate_hz: rate(&entries[0], 100.0)?,
            topic: first,
            info: Topic {
                name: fully_qualified(info)?,
                ros_type: AudioInfo::TYPE,
                hash: AudioInfo::HASH,
            },
        });
    }
    let mut covered: BTreeMap<ArmField, String> = BTreeMap::new();
    let mut parts = Vec::new();
    for entry in &entries {
        let topic = topic(entry)?;
        if !ARM_TYPES.contains(&topic.ros_type) {
            bail!(
                "topic {} ({}) cannot join an arm stream with {}",
                topic.name,
                topic.ros_type,
                first.name
            );
        }
        let part = arm_part(&topic, entry).with_context(|| format!("topic {}", topic.name))?;
        for field in entry.fields.keys() {
            let field = ArmField::parse(field).expect("arm_part checked the names");
            if let Some(other) = covered.insert(field, topic.name.clone()) {
                bail!(
                    "{} is mapped twice: from {other} and {}",
                    field.name(),
                    topic.name
                );
            }
        }
        parts.push((topic, part));
    }
    let missing: Vec<&str> = ArmField::ALL
        .into_iter()
        .filter(|f| !covered.contains_key(f))
        .map(ArmField::name)
        .collect();
    if !missing.is_empty() {
        bail!(
            "an ArmState needs every field, and none of its topics gives {}",
            missing.join(", ")
        );
    }
    Ok(StreamMapping::Arm {
        stream: stream.to_owned(),
        rate_hz: rate(&entries[0], 1000.0)?,
        parts,
    })
}

fn arm_part(topic: &Topic, entry: &Entry) -> Result<ArmPart> {
    if entry.info.is_some() {
        bail!("info belongs to audio topics");
    }
    if entry.fields.is_empty() {
        bail!("it maps no field (fields = {{ ... }})");
    }
    let mut fields = Vec::new();
    for (field, source) in &entry.fields {
        let field = ArmField::parse(field).with_context(|| {
            format!(
                "{field:?} is not a field of ArmState ({})",
                ArmField::ALL.map(ArmField::name).join(", ")
            )
        })?;
        fields.push((field, source.as_str()));
    }
    let wrong = |field: ArmField, source: &str, allowed: &str| {
        anyhow::anyhow!(
            "{} = {source:?}: a {} gives it from {allowed}",
            field.name(),
            topic.ros_type
        )
    };
    if !entry.joints.is_empty() && topic.ros_type != JointState::TYPE {
        bail!("joints belong to JointState topics");
    }
    if entry.board_z_m != 0.0 && topic.ros_type != PoseStamped::TYPE {
        bail!("board_z_m belongs to PoseStamped topics");
    }
    match topic.ros_type {
        t if t == JointState::TYPE => {
            let mut mapped = Vec::new();
            for (field, source) in fields {
                let summed = matches!(field, ArmField::GripperWidth | ArmField::GripperForce);
                let whole = matches!(
                    field,
                    ArmField::JointPosition | ArmField::JointVelocity | ArmField::JointTorque
                );
                let array = if summed {
                    source.strip_suffix(".sum").and_then(JointArray::parse)
                } else if whole {
                    JointArray::parse(source)
                } else {
                    None
                };
                let allowed = if summed {
                    "position.sum, velocity.sum or effort.sum"
                } else {
                    "position, velocity or effort"
                };
                let array = array.ok_or_else(|| wrong(field, source, allowed))?;
                if whole && !entry.joints.is_empty() && entry.joints.len() != JOINTS {
                    bail!(
                        "{} needs {JOINTS} joints, and joints names {}",
                        field.name(),
                        entry.joints.len()
                    );
                }
                mapped.push((field, array, summed));
            }
            Ok(ArmPart::Joints {
                names: entry.joints.clone(),
                fields: mapped,
            })
        }
        t if t == WrenchStamped::TYPE => {
            let mut sign = None;
            for (field, source) in fields {
                sign = match (field, source) {
                    (ArmField::Wrench, "wrench") => Some(1.0),
                    (ArmField::Wrench, "-wrench") => Some(-1.0),
                    _ => return Err(wrong(field, source, "wrench or -wrench")),
                };
            }
            Ok(ArmPart::Wrench {
                sign: sign.expect("one field at least"),
            })
        }
        _ => {
            let (mut position, mut orientation) = (false, false);
            for (field, source) in fields {
                match (field, source) {
                    (ArmField::EePosition, "pose.position") => position = true,
                    (ArmField::EeOrientation, "pose.orientation") => orientation = true,
                    (ArmField::EePosition, _) => return Err(wrong(field, source, "pose.position")),
                    _ => return Err(wrong(field, source, "pose.orientation")),
                }
            }
            if !entry.board_z_m.is_finite() {
                bail!("board_z_m {} is not a height", entry.board_z_m);
            }
            Ok(ArmPart::Pose {
                position,
                orientation,
                board_z_m: entry.board_z_m,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRANKA: &str = include_str!("../../../deploy/ros2/franka.toml");

    #[test]
    fn the_shipped_franka_mapping_is_complete() {
        let mapping = Mapping::parse(FRANKA).unwrap();
        let StreamMapping::Arm {
            stream,
            rate_hz,
            parts,
        } = &mapping.streams[0]
        else {
            panic!("{mapping:?}");
        };
        assert_eq!((stream.as_str(), *rate_hz), ("state", 1000.0));
        assert_eq!(parts[0].0.ros_type, JointState::TYPE);
        assert_eq!(parts.len(), 4);
        assert!(mapping
            .streams
            .iter()
            .any(|s| matches!(s, StreamMapping::Image { .. })));
        assert!(mapping
            .streams
            .iter()
            .any(|s| matches!(s, StreamMapping::Audio { .. })));
        let skills = mapping
            .skills
            .expect("franka.toml names its skill interface");
        assert_eq!(skills.status, "/pwf_robot/skill_status");
        assert!(format!(
            "{:#}",
            Mapping::parse(&FRANKA.replace("\"/pwf_robot\"", "\"/a//b\"")).unwrap_err()
        )
        .contains("[skills] namespace"));
    }

    fn error(text: &str) -> String {
        format!("{:#}", Mapping::parse(text).unwrap_err())
    }

    #[test]
    fn mistakes_are_named() {
        let joints = r#"[[topic]]
name = "/js"
type = "sensor_msgs/msg/JointState"
stream = "state"
fields = { joint_position_rad = "position", joint_velocity_rad_s = "velocity", joint_torque_nm = "effort" }
"#;
        assert!(error(joints).contains("none of its topics gives ee_position_m, ee_orientation_xyzw, wrench, gripper_width_m, gripper_force_n"), "{}", error(joints));
        let twice = format!(
            "{joints}[[topic]]\nname = \"/js2\"\ntype = \"sensor_msgs/msg/JointState\"\nstream = \"state\"\nfields = {{ joint_torque_nm = \"effort\" }}\n"
        );
        assert!(
            error(&twice).contains("joint_torque_nm is mapped twice: from /js and /js2"),
            "{}",
            error(&twice)
        );
        let bad_source = joints.replace("\"velocity\"", "\"speed\"");
        assert!(
            error(&bad_source).contains("joint_velocity_rad_s = \"speed\""),
            "{}",
            error(&bad_source)
        );
        let bad_type = joints.replace("sensor_msgs/msg/JointState", "sensor_msgs/msg/Imu");
        assert!(
            error(&bad_type).contains("\"sensor_msgs/msg/Imu\" is not one pwf maps"),
            "{}",
            error(&bad_type)
        );
        let bad_field = joints.replace("joint_torque_nm", "torque");
        assert!(
            error(&bad_field).contains("\"torque\" is not a field of ArmState"),
            "{}",
            error(&bad_field)
        );
        let bad_name = joints.replace("\"/js\"", "\"/a//b\"");
        assert!(
            error(&bad_name).contains("not a ROS 2 name"),
            "{}",
            error(&bad_name)
        );
        let audio = "[[topic]]\nname = \"/audio\"\ntype = \"audio_common_msgs/msg/AudioData\"\nstream = \"audio\"\n";
        assert!(
            error(audio).contains("needs its AudioInfo topic"),
            "{}",
            error(audio)
        );
        assert!(error("topic = []").contains("maps no topic"));
        let skills_alone = format!("{audio}info = \"/i\"\n[skills]\nnamespace = \"/r\"\n");
        assert!(
            error(&skills_alone).contains("[skills] needs an arm"),
            "{}",
            error(&skills_alone)
        );
        assert!(error("[[topic]]\nname = \"/x\"\n").contains("missing field"));
    }
}
