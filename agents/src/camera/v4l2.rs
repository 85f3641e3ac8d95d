//! A Video4Linux2 camera (`--device /dev/videoN`; built with the `v4l2`
//! cargo feature): colour frames as the driver delivers them, MJPEG kept as
//! JPEG and YUYV encoded as JPEG, each stamped with the driver's capture
//! time moved onto the wall clock.
//!
//! The device is opened and its format set before the agent joins the
//! rig, so a missing or unusable device is one error line. Frames are read
//! on their own thread, which only hands them over: a frame the agent has
//! no room for, and a jump in the driver's sequence numbers, are counted
//! as lost (`capture_lost_frames` in the manifest).
//!
//! A side camera publishes every frame. An overhead camera answers each
//! `Capture` with the first frame captured at or after the conductor's
//! capture time, and ends the action when that frame was taken.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use pwf_protocol::messages::{Command, CommandReply, Image, ImageEncoding};
use tokio::sync::watch;
use v4l::buffer::Type;
use v4l::capability::Flags;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::FourCC;

use super::{
    asked_capture, captured, encode_jpeg, Asked, CameraArgs, CameraRole, Streams, CAPTURE_NS,
};
use pwf_agent::{serve_free_running, Agent, BoxError, Goals, OnCommand, StatusOnly};

/// Driver buffers: enough to ride out a slow moment of the reader.
const BUFFERS: u32 = 4;

/// Longest wait for the frame a capture asks for.
const CAPTURE_TIMEOUT: Duration = Duration::from_secs(2);

/// The pixel layouts this backend takes, in order of preference.
const FORMATS: [&[u8; 4]; 2] = [b"MJPG", b"YUYV"];

/// An opened, configured capture device.
pub(super) struct Device {
    path: PathBuf,
    device: v4l::Device,
    fourcc: FourCC,
    width: u32,
    height: u32,
}

/// Opens `path` for capture at the size and rate `args` ask for.
pub(super) fn open(path: &Path, args: &CameraArgs) -> Result<Device> {
    let shown = path.display();
    let device =
        v4l::Device::with_path(path).with_context(|| format!("no V4L2 camera at {shown}"))?;
    let caps = device
        .query_caps()
        .with_context(|| format!("{shown} is not a V4L2 device"))?;
    if !caps
        .capabilities
        .contains(Flags::VIDEO_CAPTURE | Flags::STREAMING)
    {
        bail!("{shown} ({}) cannot stream video capture", caps.card);
    }
    let offered: Vec<FourCC> = device
        .enum_formats()
        .with_context(|| format!("listing the formats of {shown}"))?
        .into_iter()
        .map(|f| f.fourcc)
        .collect();
    let Some(fourcc) = FORMATS
        .iter()
        .map(|f| FourCC::new(f))
        .find(|f| offered.contains(f))
    else {
        let names: Vec<String> = offered.iter().map(ToString::to_string).collect();
        bail!(
            "{shown} ({}) offers {}; pwf takes MJPG or YUYV",
            caps.card,
            names.join(", ")
        );
    };
    let format = device
        .set_format(&v4l::Format::new(args.width, args.height, fourcc))
        .with_context(|| format!("setting the format of {shown}"))?;
    if format.fourcc != fourcc {
        bail!("{shown} took {} instead of {fourcc}", format.fourcc);
    }
    if (format.width, format.height) != (args.width, args.height) {
        tracing::warn!(
            "{shown} captures {}×{} rather than {}×{}",
            format.width,
            format.height,
            args.width,
            args.height
        );
    }
    device
        .set_params(&v4l::video::capture::Parameters::with_fps(args.fps))
        .with_context(|| format!("setting {shown} to {} fps", args.fps))?;
    Ok(Device {
        path: path.to_owned(),
        device,
        fourcc,
        width: format.width,
        height: format.height,
    })
}

/// How far the wall clock is ahead of the monotonic clock, ns: drivers
/// stamp buffers on the monotonic clock.
fn monotonic_to_wall_ns() -> i64 {
    let read = |clock| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid timespec to write to.
        unsafe { libc::clock_gettime(clock, &mut ts) };
        ts.tv_sec * 1_000_000_000 + ts.tv_nsec
    };
    read(libc::CLOCK_REALTIME) - read(libc::CLOCK_MONOTONIC)
}

/// One captured frame.
#[derive(Clone)]
struct Frame {
    t_ns: i64,
    image: Arc<Image>,
}

/// Reads frames until the stream fails, handing each to `latest`.
fn read_frames(
    device: Device,
    frame_id: String,
    latest: watch::Sender<Option<Frame>>,
    lost: Arc<AtomicU64>,
) -> Result<()> {
    let mut stream =
        v4l::io::mmap::Stream::with_buffers(&device.device, Type::VideoCapture, BUFFERS)
            .with_context(|| format!("starting the stream of {}", device.path.display()))?;
    let offset_ns = monotonic_to_wall_ns();
    let mut next_sequence = None;
    loop {
        let (data, meta) = stream
            .next()
            .with_context(|| format!("reading {}", device.path.display()))?;
        if let Some(expected) = next_sequence {
            lost.fetch_add(
                u64::from(meta.sequence.wrapping_sub(expected)),
                Ordering::Relaxed,
            );
        }
        next_sequence = Some(meta.sequence.wrapping_add(1));
        let t_ns = meta.timestamp.sec * 1_000_000_000 + meta.timestamp.usec * 1_000 + offset_ns;
        let data = &data[..(meta.bytesused as usize).min(data.len())];
        let jpeg = if device.fourcc == FourCC::new(b"MJPG") {
            data.to_vec()
        } else {
            encode_jpeg(&yuyv_to_rgb(data, device.width, device.height)?)?
        };
        let image = Image {
            width: device.width,
            height: device.height,
            encoding: ImageEncoding::Jpeg,
            frame_id: frame_id.clone(),
            data: jpeg,
        };
        if latest
            .send(Some(Frame {
                t_ns,
                image: Arc::new(image),
            }))
            .is_err()
        {
            return Ok(());
        }
    }
}

/// YUYV 4:2:2 to RGB (BT.601, studio swing).
fn yuyv_to_rgb(data: &[u8], width: u32, height: u32) -> Result<image::RgbImage> {
    let pixels = width as usize * height as usize;
    if data.len() < pixels * 2 {
        bail!("a YUYV frame of {} bytes for {width}×{height}", data.len());
    }
    let mut rgb = Vec::with_capacity(pixels * 3);
    for quad in data[..pixels * 2].chunks_exact(4) {
        let (u, v) = (f32::from(quad[1]) - 128.0, f32::from(quad[3]) - 128.0);
        for y in [quad[0], quad[2]] {
            let y = 1.164 * (f32::from(y) - 16.0);
            let clamp = |x: f32| x.round().clamp(0.0, 255.0) as u8;
            rgb.extend([
                clamp(y + 1.596 * v),
                clamp(y - 0.392 * u - 0.813 * v),
                clamp(y + 2.017 * u),
            ]);
        }
    }
    image::RgbImage::from_raw(width, height, rgb).ok_or_else(|| anyhow!("YUYV frame size"))
}

/// Serves the device as `args.role` says until SIGINT/SIGTERM.
pub(super) async fn serve(
    agent: &Agent,
    args: &CameraArgs,
    streams: Streams,
    device: Device,
) -> Result<()> {
    agent.calibrate("device", device.path.display());
    agent.calibrate("pixel_format", device.fourcc);
    agent.calibrate("width_px", device.width);
    agent.calibrate("height_px", device.height);
    let (latest, mut frames) = watch::channel(None);
    let lost = Arc::new(AtomicU64::new(0));
    let reader = {
        let (frame_id, lost) = (format!("{}_color", args.name), lost.clone());
        tokio::task::spawn_blocking(move || read_frames(device, frame_id, latest, lost))
    };
    let capture = async {
        reader.await.context("the frame reader panicked")??;
        bail!("the camera stopped delivering frames")
    };
    match args.role {
        CameraRole::Side | CameraRole::KnifeWrist | CameraRole::TongsWrist => {
            let publish = async {
                let mut reported_lost = 0;
                agent.calibrate("capture_lost_frames", reported_lost);
                while frames.changed().await.is_ok() {
                    let frame = frames.borrow_and_update().clone();
                    if let Some(frame) = frame {
                        streams.color.publish(frame.t_ns, &frame.image).await?;
                        let now_lost = lost.load(Ordering::Relaxed);
                        if now_lost != reported_lost {
                            agent.calibrate("capture_lost_frames", now_lost);
                            reported_lost = now_lost;
                        }
                    }
                }
                Ok(())
            };
            let both = async { tokio::try_join!(capture, publish).map(|_| ()) };
            Ok(serve_free_running(agent, both, &mut StatusOnly).await?)
        }
        CameraRole::Overhead => {
            let mut camera = Overhead {
                frames,
                streams,
                goals: Goals::default(),
            };
            Ok(serve_free_running(agent, capture, &mut camera).await?)
        }
    }
}

/// An overhead camera's answer to captures.
struct Overhead {
    frames: watch::Receiver<Option<Frame>>,
    streams: Streams,
    goals: Goals,
}

impl Overhead {
    /// The first frame captured at or after `t_ns`.
    async fn frame_after(&mut self, t_ns: i64) -> Result<Frame> {
        let wait = self
            .frames
            .wait_for(|f| f.as_ref().is_some_and(|f| f.t_ns >= t_ns));
        let frame = tokio::time::timeout(CAPTURE_TIMEOUT, wait)
            .await
            .map_err(|_| anyhow!("no frame within {CAPTURE_TIMEOUT:?}"))?
            .map_err(|_| anyhow!("the camera stopped"))?;
        Ok(frame.clone().expect("waited for a frame"))
    }
}

impl OnCommand for Overhead {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        let Asked { t_ns, goal, .. } = match asked_capture(command) {
            Ok(capture) => capture,
            Err(why) => return Ok(CommandReply::refused(why)),
        };
        let frame = match self.frame_after(t_ns).await {
            Ok(frame) => frame,
            Err(e) => return Ok(CommandReply::refused(format!("{e:#}"))),
        };
        self.streams.color.publish(frame.t_ns, &frame.image).await?;
        Ok(captured(&goal, frame.t_ns.max(t_ns + CAPTURE_NS)))
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        Some(&mut self.goals)
    }
}
