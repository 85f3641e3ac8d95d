//! Foxglove views: pwf samples again, in Foxglove's well-known protobuf
//! schemas, so a recording opened in Foxglove shows its images, audio, arm
//! and trial events at once (Foxglove does not decode CBOR).
//!
//! A view is derived, never the record: the pwf channel beside it holds the
//! sample as published, and every reader of pwf data (`pwf info`, replay,
//! features, export) skips views. Each view's topic is the pwf key under
//! [`TOPIC_PREFIX`]:
//!
//! | pwf sample | view | topic |
//! |---|---|---|
//! | `Image`, JPEG/PNG colour | `CompressedImage` | `/foxglove/<key>` |
//! | `Image`, 16-bit depth | `RawImage` (`16UC1`, mm) | `/foxglove/<key>` |
//! | `AudioChunk` | `RawAudio` (`pcm-s16`) | `/foxglove/<key>` |
//! | `ArmState` | `FrameTransform` board → end effector | `/foxglove/<key>/tf` |
//! | `ArmState` | `JointStates` | `/foxglove/<key>/joints` |
//! | `Event` | `Log` | `/foxglove/<key>` |

use std::borrow::Cow;

use foxglove::messages::{
    CompressedImage, FrameTransform, JointState, JointStates, Log, Quaternion, RawAudio, RawImage,
    Timestamp, Vector3,
};
use foxglove::Encode;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{ArmState, AudioChunk, Event, Image, ImageEncoding};

/// What every view's topic starts with.
pub const TOPIC_PREFIX: &str = "/foxglove/";
/// The frame the arm's poses are given in.
pub const BOARD_FRAME: &str = "board";

/// One message of a Foxglove view.
pub struct View {
    /// The view's topic.
    pub topic: String,
    /// Its schema name (`foxglove.CompressedImage`, …).
    pub schema_name: String,
    /// Its schema: a protobuf `FileDescriptorSet`.
    pub schema: Cow<'static, [u8]>,
    /// The encoded protobuf message.
    pub data: Vec<u8>,
}

fn view<M: Encode>(topic: String, message: &M) -> Option<View> {
    let schema = M::get_schema()?;
    let mut data = Vec::with_capacity(message.encoded_len().unwrap_or(256));
    message.encode(&mut data).ok()?;
    Some(View {
        topic,
        schema_name: schema.name,
        schema: schema.data,
        data,
    })
}

fn timestamp(t_ns: i64) -> Option<Timestamp> {
    let t_ns = u64::try_from(t_ns).ok()?;
    let sec = u32::try_from(t_ns / 1_000_000_000).ok()?;
    Some(Timestamp::new(sec, (t_ns % 1_000_000_000) as u32))
}

/// The Foxglove views of the sample published on `key`; none for types
/// Foxglove has no schema for (features, embeddings, manifests, clocks).
pub fn views(key: &str, sample: &AnySample) -> Vec<View> {
    let topic = format!("{TOPIC_PREFIX}{key}");
    let stamp = timestamp(sample.t_ns());
    match sample {
        AnySample::Image(s) => image_view(topic, stamp, &s.body).into_iter().collect(),
        AnySample::AudioChunk(s) => view(topic, &audio(stamp, &s.body)).into_iter().collect(),
        AnySample::ArmState(s) => arm_views(&topic, key, stamp, &s.body),
        AnySample::Event(s) => view(topic, &log(stamp, key, &s.body)).into_iter().collect(),
        _ => Vec::new(),
    }
}

/// Largest image a view is made of, in pixels (16 Mpx): a sample that
/// claims more is recorded, but gets no view.
const MAX_VIEW_PIXELS: u64 = 1 << 24;

/// Whether an image's claimed size is one a view may be made of: a peer
/// may publish any width, height and data, and a view must not trust them.
fn sane_size(image: &Image) -> bool {
    u64::from(image.width) * u64::from(image.height) <= MAX_VIEW_PIXELS
}

/// The row length of a raw image of `bytes_per_pixel`, if its size is sane
/// and its data holds exactly its rows.
fn raw_step(image: &Image, bytes_per_pixel: u32) -> Option<u32> {
    let step = image.width.checked_mul(bytes_per_pixel)?;
    let whole = u64::from(step) * u64::from(image.height) == image.data.len() as u64;
    (sane_size(image) && whole).then_some(step)
}

fn image_view(topic: String, timestamp: Option<Timestamp>, image: &Image) -> Option<View> {
    let raw = |encoding: &str, step: u32, data: Vec<u8>| RawImage {
        timestamp,
        frame_id: image.frame_id.clone(),
        width: image.width,
        height: image.height,
        encoding: encoding.to_owned(),
        step,
        data: data.into(),
    };
    match image.encoding {
        ImageEncoding::Jpeg | ImageEncoding::Png => {
            // A 16-bit grey PNG is depth: Foxglove shows it as a raw image.
            // Only that one is decoded; colour goes out as it came.
            if is_grey16_png(&image.data) {
                if !sane_size(image) || png_size(&image.data) != Some((image.width, image.height)) {
                    return None;
                }
                let Ok(::image::DynamicImage::ImageLuma16(depth)) =
                    ::image::load_from_memory_with_format(&image.data, ::image::ImageFormat::Png)
                else {
                    return None;
                };
                let data = depth
                    .as_raw()
                    .iter()
                    .flat_map(|d| d.to_le_bytes())
                    .collect();
                return view(topic, &raw("16UC1", image.width * 2, data));
            }
            let format = if image.encoding == ImageEncoding::Jpeg {
                "jpeg"
            } else {
                "png"
            };
            view(
                topic,
                &CompressedImage {
                    timestamp,
                    frame_id: image.frame_id.clone(),
                    data: image.data.clone().into(),
                    format: format.to_owned(),
                },
            )
        }
        ImageEncoding::Rgb8 => view(topic, &raw("rgb8", raw_step(image, 3)?, image.data.clone())),
        ImageEncoding::Mono16 => view(
            topic,
            &raw("16UC1", raw_step(image, 2)?, image.data.clone()),
        ),
    }
}

/// Whether `data` is a PNG of 16-bit grey pixels, from its header alone
/// (IHDR's bit depth and colour type follow the signature and width/height).
fn is_grey16_png(data: &[u8]) -> bool {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    data.starts_with(SIGNATURE) && data.get(24) == Some(&16) && data.get(25) == Some(&0)
}

/// A PNG's width and height, from its header.
fn png_size(data: &[u8]) -> Option<(u32, u32)> {
    let word = |at: usize| Some(u32::from_be_bytes(data.get(at..at + 4)?.try_into().ok()?));
    Some((word(16)?, word(20)?))
}

/// Foxglove plays 16-bit PCM: f32 samples are scaled and clipped.
fn audio(timestamp: Option<Timestamp>, chunk: &AudioChunk) -> RawAudio {
    let data: Vec<u8> = match chunk.format {
        pwf_protocol::messages::SampleFormat::S16le => chunk.data.clone(),
        pwf_protocol::messages::SampleFormat::F32le => chunk
            .samples_f32()
            .into_iter()
            .flat_map(|x| ((x.clamp(-1.0, 1.0) * 32767.0).round() as i16).to_le_bytes())
            .collect(),
    };
    RawAudio {
        timestamp,
        data: data.into(),
        format: "pcm-s16".to_owned(),
        sample_rate: chunk.sample_rate_hz,
        number_of_channels: u32::from(chunk.channels),
    }
}

fn arm_views(topic: &str, key: &str, timestamp: Option<Timestamp>, state: &ArmState) -> Vec<View> {
    let agent = key.split('/').nth(2).unwrap_or("arm");
    let [x, y, z] = state.ee_position_m;
    let [qx, qy, qz, qw] = state.ee_orientation_xyzw;
    let transform = FrameTransform {
        timestamp,
        parent_frame_id: BOARD_FRAME.to_owned(),
        child_frame_id: format!("{agent}_ee"),
        translation: Some(Vector3 { x, y, z }),
        rotation: Some(Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        }),
    };
    let joints = JointStates {
        timestamp,
        joints: (0..state.joint_position_rad.len())
            .map(|j| JointState {
                name: format!("{agent}_joint{}", j + 1),
                position: Some(state.joint_position_rad[j]),
                velocity: Some(state.joint_velocity_rad_s[j]),
                acceleration: None,
                effort: Some(state.joint_torque_nm[j]),
            })
            .collect(),
    };
    [
        view(format!("{topic}/tf"), &transform),
        view(format!("{topic}/joints"), &joints),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// A trial event as one log line: what happened, to which slice.
fn log(timestamp: Option<Timestamp>, key: &str, event: &Event) -> Log {
    let mut message = format!("{:?}", event.kind);
    if let Some(action) = event.action {
        message += &format!(" {action:?}");
    }
    if let Some(trial) = &event.trial {
        message += &format!(" trial {}", trial.id);
    }
    if let Some(detail) = &event.detail {
        message += &format!(": {detail}");
    }
    Log {
        timestamp,
        level: foxglove::messages::log::Level::Info as i32,
        message,
        name: key.to_owned(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(image: ::image::DynamicImage) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        image.write_to(&mut out, ::image::ImageFormat::Png).unwrap();
        out.into_inner()
    }

    fn rgb8(width: u32, height: u32, data: Vec<u8>) -> AnySample {
        AnySample::Image(pwf_protocol::Sample {
            seq: 0,
            t_ns: 0,
            body: Image {
                width,
                height,
                encoding: ImageEncoding::Rgb8,
                frame_id: "cam".into(),
                data,
            },
        })
    }

    #[test]
    fn images_whose_size_their_data_belies_get_no_view_and_no_panic() {
        let key = "pwf/lab1/cam/color";
        assert_eq!(views(key, &rgb8(2, 2, vec![0; 12])).len(), 1);
        assert!(views(key, &rgb8(2, 2, vec![0; 11])).is_empty());
        assert!(views(key, &rgb8(u32::MAX, 2, vec![0; 12])).is_empty());
        assert!(views(key, &rgb8(1 << 16, 1 << 16, Vec::new())).is_empty());
    }

    #[test]
    fn only_16_bit_grey_pngs_are_taken_for_depth() {
        let depth =
            ::image::ImageBuffer::<::image::Luma<u16>, _>::from_pixel(4, 3, ::image::Luma([600]));
        let colour = ::image::RgbImage::from_pixel(4, 3, ::image::Rgb([1, 2, 3]));
        let grey8 = ::image::GrayImage::from_pixel(4, 3, ::image::Luma([9]));
        assert!(is_grey16_png(&png(depth.into())));
        assert!(!is_grey16_png(&png(colour.into())));
        assert!(!is_grey16_png(&png(grey8.into())));
        assert!(!is_grey16_png(&[0xff, 0xd8, 0xff, 0xe0]));
    }
}
