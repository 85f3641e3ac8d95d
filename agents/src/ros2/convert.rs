//! ROS messages into pwf bodies: the arm state assembled from its topics,
//! images, and audio chunks. Each conversion says why it cannot be done,
//! so that the bridge counts the message as malformed and names the cause.

use pwf_protocol::messages::{
    ArmState, AudioChunk, Image as PwfImage, ImageEncoding, SampleFormat, JOINTS,
};
use pwf_ros2::msg::{AudioInfo, CompressedImage, Image, JointState, PoseStamped, WrenchStamped};

use super::mapping::{ArmField, ArmPart, JointArray};

/// The arm's state as its topics last gave it; complete once each topic
/// has given it once.
#[derive(Debug, Clone)]
pub struct ArmAssembly {
    state: ArmState,
    seen: Vec<bool>,
}

/// A decoded message of one of an arm stream's topics.
#[derive(Debug)]
pub enum ArmMessage {
    /// A JointState.
    Joints(JointState),
    /// A WrenchStamped.
    Wrench(WrenchStamped),
    /// A PoseStamped.
    Pose(PoseStamped),
}

impl ArmAssembly {
    /// An assembly of `parts` topics, none seen yet.
    pub fn new(parts: usize) -> Self {
        Self {
            state: ArmState {
                joint_position_rad: [0.0; JOINTS],
                joint_velocity_rad_s: [0.0; JOINTS],
                joint_torque_nm: [0.0; JOINTS],
                ee_position_m: [0.0; 3],
                ee_orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                wrench: [0.0; 6],
                gripper_width_m: 0.0,
                gripper_force_n: 0.0,
            },
            seen: vec![false; parts],
        }
    }

    /// Takes topic `index`'s message into the state.
    pub fn apply(
        &mut self,
        index: usize,
        part: &ArmPart,
        message: &ArmMessage,
    ) -> Result<(), String> {
        match (part, message) {
            (ArmPart::Joints { names, fields }, ArmMessage::Joints(joints)) => {
                let mut state = self.state.clone();
                for (field, array, summed) in fields {
                    let values = selected(joints, names, *array)?;
                    if *summed {
                        let sum: f64 = values.iter().sum();
                        match field {
                            ArmField::GripperWidth => state.gripper_width_m = sum,
                            _ => state.gripper_force_n = sum,
                        }
                    } else {
                        let values: [f64; JOINTS] = values.try_into().map_err(|v: Vec<f64>| {
                            format!("{} has {} joints, not {JOINTS}", array.name(), v.len())
                        })?;
                        match field {
                            ArmField::JointPosition => state.joint_position_rad = values,
                            ArmField::JointVelocity => state.joint_velocity_rad_s = values,
                            _ => state.joint_torque_nm = values,
                        }
                    }
                }
                self.state = state;
            }
            (ArmPart::Wrench { sign }, ArmMessage::Wrench(w)) => {
                let (f, t) = (w.wrench.force, w.wrench.torque);
                self.state.wrench = [f.x, f.y, f.z, t.x, t.y, t.z].map(|v| sign * v);
            }
            (
                ArmPart::Pose {
                    position,
                    orientation,
                    board_z_m,
                },
                ArmMessage::Pose(p),
            ) => {
                let (at, q) = (p.pose.position, p.pose.orientation);
                if *position {
                    self.state.ee_position_m = [at.x, at.y, at.z - board_z_m];
                }
                if *orientation {
                    self.state.ee_orientation_xyzw = [q.x, q.y, q.z, q.w];
                }
            }
            _ => unreachable!("each part decodes its own type"),
        }
        self.seen[index] = true;
        Ok(())
    }

    /// Whether every topic has given its fields once.
    pub fn complete(&self) -> bool {
        self.seen.iter().all(|s| *s)
    }

    /// The state as it stands.
    pub fn state(&self) -> &ArmState {
        &self.state
    }
}

/// `array`'s entries for `names` (all of them, in order, when `names` is
/// empty).
fn selected(joints: &JointState, names: &[String], array: JointArray) -> Result<Vec<f64>, String> {
    let values = match array {
        JointArray::Position => &joints.position,
        JointArray::Velocity => &joints.velocity,
        JointArray::Effort => &joints.effort,
    };
    if names.is_empty() {
        return Ok(values.clone());
    }
    names
        .iter()
        .map(|name| {
            let at = joints
                .name
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| format!("no joint {name:?} among {:?}", joints.name))?;
            values.get(at).copied().ok_or_else(|| {
                format!(
                    "{} has {} entries for {} joints",
                    array.name(),
                    values.len(),
                    joints.name.len()
                )
            })
        })
        .collect()
}

/// A CompressedImage as a pwf image: the same bytes, with the size from
/// the file's header.
pub fn compressed_image(message: CompressedImage) -> Result<PwfImage, String> {
    let format = message.format.to_ascii_lowercase();
    let encoding = if format.contains("jpeg") || format.contains("jpg") {
        ImageEncoding::Jpeg
    } else if format.contains("png") {
        ImageEncoding::Png
    } else {
        return Err(format!(
            "compressed format {:?} is neither jpeg nor png",
            message.format
        ));
    };
    let (width, height) = image::ImageReader::new(std::io::Cursor::new(&message.data))
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .into_dimensions()
        .map_err(|e| format!("the {format} image does not decode: {e}"))?;
    Ok(PwfImage {
        width,
        height,
        encoding,
        frame_id: message.header.frame_id,
        data: message.data,
    })
}

/// A raw Image as a pwf image: rgb8 and bgr8 as rgb8, mono16 and 16UC1
/// (depth, mm) as mono16, rows packed.
pub fn raw_image(message: Image) -> Result<PwfImage, String> {
    let (encoding, bytes_per_pixel) = match message.encoding.as_str() {
        "rgb8" | "bgr8" => (ImageEncoding::Rgb8, 3),
        "mono16" | "16UC1" => (ImageEncoding::Mono16, 2),
        other => {
            return Err(format!(
                "image encoding {other:?} is not rgb8, bgr8, mono16 or 16UC1"
            ))
        }
    };
    let (width, height) = (message.width as usize, message.height as usize);
    let row = width * bytes_per_pixel;
    let step = message.step as usize;
    // The last row need not carry its padding.
    let needed = match height {
        0 => 0,
        h => step.saturating_mul(h - 1).saturating_add(row),
    };
    if step < row || message.data.len() < needed {
        return Err(format!(
            "{width}x{height} {} needs {needed} bytes in rows of {step}, and has {}",
            message.encoding,
            message.data.len()
        ));
    }
    let mut data = Vec::with_capacity(row * height);
    for y in 0..height {
        data.extend_from_slice(&message.data[y * step..y * step + row]);
    }
    if message.encoding == "bgr8" {
        data.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
    }
    if bytes_per_pixel == 2 && message.is_bigendian != 0 {
        data.chunks_exact_mut(2).for_each(|p| p.swap(0, 1));
    }
    Ok(PwfImage {
        width: message.width,
        height: message.height,
        encoding,
        frame_id: message.header.frame_id,
        data,
    })
}

/// The layout of an audio topic's chunks, from its AudioInfo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AudioFormat {
    /// Frames per second.
    pub sample_rate_hz: u32,
    /// Interleaved channels.
    pub channels: u16,
    /// Sample layout.
    pub format: SampleFormat,
}

/// The format AudioInfo gives, if pwf takes it: raw (wave) S16LE or F32LE.
pub fn audio_format(info: &AudioInfo) -> Result<AudioFormat, String> {
    let coding = info.coding_format.to_ascii_lowercase();
    if !matches!(coding.as_str(), "wave" | "wav" | "raw" | "pcm") {
        return Err(format!(
            "audio coding {:?} is not raw samples (wave)",
            info.coding_format
        ));
    }
    let format = match info.sample_format.to_ascii_uppercase().as_str() {
        "S16LE" => SampleFormat::S16le,
        "F32LE" => SampleFormat::F32le,
        other => return Err(format!("sample format {other:?} is not S16LE or F32LE")),
    };
    if info.channels == 0 || info.sample_rate == 0 {
        return Err(format!(
            "{} channels at {} Hz",
            info.channels, info.sample_rate
        ));
    }
    Ok(AudioFormat {
        sample_rate_hz: info.sample_rate,
        channels: u16::from(info.channels),
        format,
    })
}

/// A chunk of `format` audio, the next after `first_frame` frames.
pub fn audio_chunk(
    format: AudioFormat,
    first_frame: u64,
    data: Vec<u8>,
) -> Result<AudioChunk, String> {
    let frame = format.format.bytes_per_sample() * usize::from(format.channels);
    if !data.len().is_multiple_of(frame) {
        return Err(format!(
            "{} bytes are not whole frames of {frame} bytes",
            data.len()
        ));
    }
    Ok(AudioChunk {
        sample_rate_hz: format.sample_rate_hz,
        channels: format.channels,
        format: format.format,
        first_frame,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_ros2::msg::{Header, Point, Pose, Quaternion, Time, Vector3, Wrench};

    fn joints(names: &[&str], position: Vec<f64>) -> JointState {
        JointState {
            header: Header::default(),
            name: names.iter().map(|n| n.to_string()).collect(),
            velocity: position.iter().map(|p| p * 10.0).collect(),
            effort: position.iter().map(|p| p * 100.0).collect(),
            position,
        }
    }

    #[test]
    fn the_state_is_complete_once_every_topic_gave_it() {
        let arm_names: Vec<String> = (1..=7).map(|i| format!("j{i}")).collect();
        let parts = [
            ArmPart::Joints {
                names: arm_names.clone(),
                fields: vec![
                    (ArmField::JointPosition, JointArray::Position, false),
                    (ArmField::JointTorque, JointArray::Effort, false),
                    (ArmField::JointVelocity, JointArray::Velocity, false),
                ],
            },
            ArmPart::Wrench { sign: -1.0 },
            ArmPart::Pose {
                position: true,
                orientation: true,
                board_z_m: 0.5,
            },
            ArmPart::Joints {
                names: vec!["f1".into(), "f2".into()],
                fields: vec![(ArmField::GripperWidth, JointArray::Position, true)],
            },
        ];
        let mut arm = ArmAssembly::new(parts.len());
        // The joints in another order than pwf's, with an extra one.
        let names = ["j7", "j6", "j5", "j4", "j3", "j2", "j1", "extra"];
        let message = ArmMessage::Joints(joints(
            &names,
            vec![7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 99.0],
        ));
        arm.apply(0, &parts[0], &message).unwrap();
        assert!(!arm.complete());
        assert_eq!(
            arm.state().joint_position_rad,
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
        );
        assert_eq!(arm.state().joint_torque_nm[0], 100.0);
        let wrench = WrenchStamped {
            header: Header::default(),
            wrench: Wrench {
                force: Vector3 {
                    x: 1.0,
                    y: 2.0,
                    z: -10.0,
                },
                torque: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.5,
                },
            },
        };
        arm.apply(1, &parts[1], &ArmMessage::Wrench(wrench))
            .unwrap();
        assert_eq!(arm.state().wrench, [-1.0, -2.0, 10.0, -0.0, -0.0, -0.5]);
        let pose = PoseStamped {
            header: Header {
                stamp: Time::from_ns(5),
                frame_id: "base".into(),
            },
            pose: Pose {
                position: Point {
                    x: 0.4,
                    y: 0.0,
                    z: 0.52,
                },
                orientation: Quaternion {
                    x: 1.0,
                    y: 0.0,
                    z: 0.0,
                    w: 0.0,
                },
            },
        };
        arm.apply(2, &parts[2], &ArmMessage::Pose(pose)).unwrap();
        assert!((arm.state().ee_position_m[2] - 0.02).abs() < 1e-12);
        let fingers = ArmMessage::Joints(joints(&["f1", "f2"], vec![0.02, 0.0201]));
        arm.apply(3, &parts[3], &fingers).unwrap();
        assert!(arm.complete());
        assert!((arm.state().gripper_width_m - 0.0401).abs() < 1e-12);
        // A message short of a joint is refused, and changes nothing.
        let short = ArmMessage::Joints(joints(&names[..6], vec![0.0; 6]));
        let before = arm.state().clone();
        assert!(arm
            .apply(0, &parts[0], &short)
            .unwrap_err()
            .contains("no joint \"j1\""));
        assert_eq!(arm.state(), &before);
    }

    #[test]
    fn raw_images_are_packed_and_made_rgb() {
        // 2x2 bgr8 with 2 bytes of row padding.
        let data = vec![1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9, 10, 11, 12, 0, 0];
        let message = Image {
            header: Header::default(),
            height: 2,
            width: 2,
            encoding: "bgr8".into(),
            is_bigendian: 0,
            step: 8,
            data,
        };
        let image = raw_image(message.clone()).unwrap();
        assert_eq!(image.data, vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10]);
        let short = Image {
            data: vec![0; 10],
            ..message.clone()
        };
        assert!(raw_image(short).unwrap_err().contains("has 10"));
        let mono8 = Image {
            encoding: "mono8".into(),
            ..message
        };
        assert!(raw_image(mono8).unwrap_err().contains("\"mono8\""));
    }

    #[test]
    fn audio_formats() {
        let info = AudioInfo {
            channels: 2,
            sample_rate: 48_000,
            sample_format: "S16LE".into(),
            bitrate: 0,
            coding_format: "wave".into(),
        };
        let format = audio_format(&info).unwrap();
        assert_eq!(audio_chunk(format, 10, vec![0; 8]).unwrap().frames(), 2);
        assert!(audio_chunk(format, 0, vec![0; 6]).is_err());
        let mp3 = AudioInfo {
            coding_format: "mp3".into(),
            ..info.clone()
        };
        assert!(audio_format(&mp3).unwrap_err().contains("mp3"));
        let s24 = AudioInfo {
            sample_format: "S24LE".into(),
            ..info
        };
        assert!(audio_format(&s24).is_err());
    }
}
