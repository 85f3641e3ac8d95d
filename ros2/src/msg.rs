//! The ROS 2 message types pwf maps, field for field as their `.msg` files
//! define them, so that serde's field order is CDR's.
//!
//! Each carries what the wire and the tools need besides its bytes
//! ([`RosMessage`]): its ROS name, its definition in the `ros2msg` form MCAP
//! stores (the type first, then each type it uses after a line of 80 `=`
//! and `MSG: pkg/Name`), and its RIHS01 type hash, which rmw_zenoh puts in
//! every key. The tests check the definitions and hashes against `rosbags`.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// A ROS 2 message type: its CDR form comes from serde, the rest from here.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// The ROS name, `pkg/msg/Name`.
    const TYPE: &'static str;
    /// The `ros2msg` definition with its dependencies.
    const DEFINITION: &'static str;
    /// The RIHS01 type hash (ROS 2 Iron and later), `RIHS01_<64 hex>`.
    const HASH: &'static str;
}

/// The DDS name rmw_zenoh uses for a ROS type: `sensor_msgs/msg/JointState`
/// is `sensor_msgs::msg::dds_::JointState_`.
pub fn dds_type_name(ros_type: &str) -> String {
    match ros_type.rsplit_once('/') {
        Some((namespace, name)) => format!("{}::dds_::{name}_", namespace.replace('/', "::")),
        None => format!("{ros_type}_"),
    }
}

/// The separator between a definition and each type it uses.
macro_rules! uses {
    ($name:literal) => {
        concat!(
            "================================================================================\nMSG: ",
            $name,
            "\n"
        )
    };
}
pub(crate) use uses;

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, below 10⁹.
    pub nanosec: u32,
}

impl Time {
    /// The time `t_ns` nanoseconds after the epoch.
    pub fn from_ns(t_ns: i64) -> Self {
        Self {
            sec: t_ns.div_euclid(1_000_000_000) as i32,
            nanosec: t_ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_ns(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

impl RosMessage for Time {
    const TYPE: &'static str = "builtin_interfaces/msg/Time";
    const DEFINITION: &'static str = "int32 sec\nuint32 nanosec\n";
    const HASH: &'static str =
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197";
}

/// `std_msgs/msg/Header`: when the data was captured, in which frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Capture time.
    pub stamp: Time,
    /// Coordinate frame of the data.
    pub frame_id: String,
}

impl RosMessage for Header {
    const TYPE: &'static str = "std_msgs/msg/Header";
    const DEFINITION: &'static str = concat!(
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n"
    );
    const HASH: &'static str =
        "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01";
}

/// `std_msgs/msg/String`: what pwf's events travel as on ROS (their JSON).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMessage {
    /// The text.
    pub data: String,
}

impl RosMessage for StringMessage {
    const TYPE: &'static str = "std_msgs/msg/String";
    const DEFINITION: &'static str = "string data\n";
    const HASH: &'static str =
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
}

/// `sensor_msgs/msg/JointState`: joints by name; any array may be empty.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Capture time and frame.
    pub header: Header,
    /// Joint names, one per entry of the arrays that are not empty.
    pub name: Vec<String>,
    /// Positions, rad or m.
    pub position: Vec<f64>,
    /// Velocities, rad/s or m/s.
    pub velocity: Vec<f64>,
    /// Efforts, N·m or N.
    pub effort: Vec<f64>,
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        uses!("std_msgs/Header"),
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n"
    );
    const HASH: &'static str =
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Wrench`: force (N) and torque (N·m).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N·m.
    pub torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Capture time and frame.
    pub header: Header,
    /// The wrench.
    pub wrench: Wrench,
}

impl RosMessage for WrenchStamped {
    const TYPE: &'static str = "geometry_msgs/msg/WrenchStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n",
        uses!("std_msgs/Header"),
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n",
        uses!("geometry_msgs/Wrench"),
        "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
        uses!("geometry_msgs/Vector3"),
        "float64 x\nfloat64 y\nfloat64 z\n"
    );
    const HASH: &'static str =
        "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77";
}

/// `geometry_msgs/msg/Point`, m.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity, as the `.msg` file's defaults give it.
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Capture time and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        uses!("std_msgs/Header"),
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n",
        uses!("geometry_msgs/Pose"),
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        uses!("geometry_msgs/Point"),
        "float64 x\nfloat64 y\nfloat64 z\n",
        uses!("geometry_msgs/Quaternion"),
        "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    );
    const HASH: &'static str =
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8";
}

/// `sensor_msgs/msg/Image`: raw pixels, rows `step` bytes apart.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Capture time and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel layout: `rgb8`, `bgr8`, `mono8`, `mono16`, `16UC1`, …
    pub encoding: String,
    /// 1 when multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row, padding included.
    pub step: u32,
    /// The pixels.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
        uses!("std_msgs/Header"),
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n"
    );
    const HASH: &'static str =
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47";
}

/// `sensor_msgs/msg/CompressedImage`: a JPEG or PNG file's bytes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Capture time and frame.
    pub header: Header,
    /// `jpeg` or `png` (image_transport also writes `rgb8; jpeg compressed bgr8`).
    pub format: String,
    /// The compressed image.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\nstring format\nuint8[] data\n",
        uses!("std_msgs/Header"),
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n"
    );
    const HASH: &'static str =
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a";
}

/// `audio_common_msgs/msg/AudioData` (ros-drivers/audio_common): a chunk of
/// audio in the format its `AudioInfo` topic gives. It has no header: its
/// capture time is the publisher's source timestamp.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AudioData {
    /// The samples, interleaved.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for AudioData {
    const TYPE: &'static str = "audio_common_msgs/msg/AudioData";
    const DEFINITION: &'static str = "uint8[] data\n";
    const HASH: &'static str =
        "RIHS01_a9742fba1567e649bbdba6ae034a72c7ef129b97c7a4da50fd2f3e1bfd8ffa86";
}

/// `audio_common_msgs/msg/AudioDataStamped`: [`AudioData`] with its capture time.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AudioDataStamped {
    /// Capture time (of the chunk's first frame) and frame.
    pub header: Header,
    /// The chunk.
    pub audio: AudioData,
}

impl RosMessage for AudioDataStamped {
    const TYPE: &'static str = "audio_common_msgs/msg/AudioDataStamped";
    const DEFINITION: &'static str = concat!(
        "std_msgs/Header header\naudio_common_msgs/AudioData audio\n",
        uses!("std_msgs/Header"),
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n",
        uses!("audio_common_msgs/AudioData"),
        "uint8[] data\n"
    );
    const HASH: &'static str =
        "RIHS01_6fc679d5a868ed68e4d301f1ef42abecc86140afb57d255656ff2d9e476ea9e3";
}

/// `audio_common_msgs/msg/AudioInfo`: the format of an audio topic's chunks.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AudioInfo {
    /// Interleaved channels.
    pub channels: u8,
    /// Frames per second.
    pub sample_rate: u32,
    /// Sample layout, GStreamer's names: `S16LE`, `F32LE`, …
    pub sample_format: String,
    /// Bits per second.
    pub bitrate: u32,
    /// `wave` for raw samples (`mp3` is not decoded).
    pub coding_format: String,
}

impl RosMessage for AudioInfo {
    const TYPE: &'static str = "audio_common_msgs/msg/AudioInfo";
    const DEFINITION: &'static str =
        "uint8 channels\nuint32 sample_rate\nstring sample_format\nuint32 bitrate\nstring coding_format\n";
    const HASH: &'static str =
        "RIHS01_b3494d204e513d2cceefae1888e5be3da7c8c8ca31eb277f7b5b62f364bcb1fb";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_names_follow_rmw_zenoh() {
        assert_eq!(
            dds_type_name(JointState::TYPE),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(
            dds_type_name("pwf_msgs/action/Skill_SendGoal"),
            "pwf_msgs::action::dds_::Skill_SendGoal_"
        );
    }

    #[test]
    fn time_splits_at_the_second_also_before_the_epoch() {
        for t in [0, 1, 999_999_999, 1_700_000_000_123_456_789, -1] {
            assert_eq!(Time::from_ns(t).to_ns(), t);
            assert!(Time::from_ns(t).nanosec < 1_000_000_000);
        }
    }
}
