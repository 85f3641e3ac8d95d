//! The camera agent: `color` and, for RGB-D cameras, 16-bit `depth`,
//! either captured on the conductor's `Capture` command (the overhead
//! role) or streamed at `--fps` (the side and wrist roles), whatever the
//! source:
//!
//! - the simulated render of the scene, on the rig clock ([`sim`]);
//! - a folder of PNG or JPEG images, on the wall clock (`--folder`, [`folder`]);
//! - a V4L2 device, on the driver's capture clock (`--device`, `v4l2`; in
//!   builds with the `v4l2` feature).

mod folder;
mod sim;
#[cfg(feature = "v4l2")]
mod v4l2;

use std::io::Cursor;
use std::path::PathBuf;

use anyhow::{Context, Result};
use image::ImageFormat;
use pwf_protocol::messages::{
    Action, Command, CommandReply, GoalState, GoalStatus, Image, ImageEncoding, Trial,
};

use crate::sim::SimArgs;
use pwf_agent::{Agent, ConnectArgs, Stream, StreamSpec};

/// The options that make a camera follow a real source instead of the
/// simulated world (and so not the rig clock's ticks).
pub const SOURCE_OPTIONS: [&str; 2] = ["folder", "device"];

/// How long an overhead capture takes (exposure and readout), ns.
pub const CAPTURE_NS: i64 = 33_000_000;

/// Which camera an agent simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraRole {
    /// Overhead RGB-D: colour + depth, captured on command.
    Overhead,
    /// Side view: colour streamed at `--fps`.
    Side,
    /// On the knife's wrist, looking down past the blade: colour streamed
    /// at `--fps`.
    KnifeWrist,
    /// On the tongs' wrist, looking down past their tips: colour streamed
    /// at `--fps`.
    TongsWrist,
}

impl CameraRole {
    /// Whether the camera streams at `--fps` (every role but the overhead
    /// camera, which captures on command).
    pub fn streams(self) -> bool {
        self != CameraRole::Overhead
    }
}

/// Colour encoding of a camera's `color` stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorFormat {
    /// Lossy, small.
    Jpeg,
    /// Lossless.
    Png,
}

/// Options of `pwf agent camera`.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// Agent name.
    #[arg(long, default_value = "cam-overhead")]
    pub name: String,
    /// Which camera.
    #[arg(long, value_enum, default_value = "overhead")]
    pub role: CameraRole,
    /// Image width, px.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height, px.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Frames per second (streaming cameras).
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(1..))]
    pub fps: u32,
    /// Colour encoding of rendered frames.
    #[arg(long, value_enum, default_value = "jpeg")]
    pub format: ColorFormat,
    /// Publish the PNG or JPEG images of this folder, in name order, as
    /// they are, instead of rendering; 16-bit PNGs of the same name in its
    /// `depth/` subfolder are the depth images.
    #[arg(long)]
    pub folder: Option<PathBuf>,
    /// Start the folder over when its images run out.
    #[arg(long, requires = "folder")]
    pub repeat: bool,
    /// Capture colour from this V4L2 device (`/dev/video0`) at
    /// `--width`×`--height` and `--fps`, MJPEG or YUYV; needs a build with
    /// the `v4l2` feature.
    #[arg(long, conflicts_with = "folder")]
    pub device: Option<PathBuf>,
    #[command(flatten)]
    pub connect: ConnectArgs,
    #[command(flatten)]
    pub sim: SimArgs,
}

/// JPEG quality of colour streams.
const JPEG_QUALITY: u8 = 85;

/// Encodes a colour frame as JPEG with `jpeg-encoder`, whose AVX2 path is
/// several times faster than `image`'s encoder: what lets a 1280×720 side
/// camera keep 30 fps.
pub fn encode_jpeg(rgb: &image::RgbImage) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(rgb.as_raw().len() / 8);
    let (width, height) = (u16::try_from(rgb.width())?, u16::try_from(rgb.height())?);
    jpeg_encoder::Encoder::new(&mut out, JPEG_QUALITY).encode(
        rgb.as_raw(),
        width,
        height,
        jpeg_encoder::ColorType::Rgb,
    )?;
    Ok(out)
}

/// Encodes an image as PNG (8-bit colour or 16-bit depth).
fn encode_png(img: &image::DynamicImage) -> Result<Vec<u8>> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, ImageFormat::Png)?;
    Ok(out.into_inner())
}

/// Encodes a colour frame as `args` say.
fn color_image(args: &CameraArgs, rgb: image::RgbImage) -> Result<Image> {
    let (width, height) = (rgb.width(), rgb.height());
    let (encoding, data) = match args.format {
        ColorFormat::Jpeg => (ImageEncoding::Jpeg, encode_jpeg(&rgb)),
        ColorFormat::Png => (ImageEncoding::Png, encode_png(&rgb.into())),
    };
    Ok(Image {
        width,
        height,
        encoding,
        frame_id: format!("{}_color", args.name),
        data: data.context("encoding colour image")?,
    })
}

/// A camera's streams: colour, and depth for an RGB-D camera.
struct Streams {
    color: Stream<Image>,
    depth: Option<Stream<Image>>,
}

impl Streams {
    /// Declares them. Captured frames are lossless; a streamed frame lost
    /// in flight is counted, never worth stalling the arm for.
    async fn declare(agent: &Agent, args: &CameraArgs, depth: bool) -> Result<Self> {
        let overhead = args.role == CameraRole::Overhead;
        let rate = if overhead { 0.0 } else { f64::from(args.fps) };
        let color = agent
            .stream::<Image>(
                "color",
                StreamSpec {
                    rate_hz: rate,
                    units: "sRGB",
                    lossless: overhead,
                },
            )
            .await?;
        let depth = if depth {
            let spec = StreamSpec {
                rate_hz: rate,
                units: "mm",
                lossless: overhead,
            };
            Some(agent.stream::<Image>("depth", spec).await?)
        } else {
            None
        };
        Ok(Self { color, depth })
    }
}

/// A capture a command asks for.
struct Asked {
    trial: Trial,
    action: Action,
    t_ns: i64,
    goal: String,
}

/// The capture a command asks for; any other command is refused, for the
/// reason given. A capture asked again is answered by the agent SDK from its
/// goal book ([`pwf_agent::Goals`]): it is not taken twice.
fn asked_capture(command: Command) -> Result<Asked, &'static str> {
    match command {
        Command::Capture {
            trial,
            action,
            t_ns,
            goal,
        } => Ok(Asked {
            trial,
            action,
            t_ns,
            goal,
        }),
        _ => Err("cameras take only Capture"),
    }
}

/// The reply for a capture taken, done at `end_ns`.
fn captured(goal: &str, end_ns: i64) -> CommandReply {
    CommandReply::of_goal(GoalStatus::over(goal, GoalState::Succeeded, Some(end_ns)))
}

/// Runs a camera until SIGINT/SIGTERM.
pub async fn run(args: CameraArgs) -> Result<()> {
    if let Some(path) = &args.device {
        return run_device(path, &args).await;
    }
    if let Some(dir) = &args.folder {
        // Read the folder before joining the rig: a bad one is one error line.
        let images = folder::Images::open(dir, args.repeat)?;
        let agent = Agent::start(&args.connect, &args.name, "camera", "folder").await?;
        agent.calibrate("folder", dir.display());
        let streams = Streams::declare(&agent, &args, images.has_depth()).await?;
        folder::serve(&agent, &args, streams, images).await?;
        return Ok(agent.close().await?);
    }
    let agent = Agent::start(&args.connect, &args.name, "camera", "sim").await?;
    let streams = Streams::declare(&agent, &args, args.role == CameraRole::Overhead).await?;
    sim::serve(&agent, &args, streams).await?;
    Ok(agent.close().await?)
}

/// Runs a V4L2 camera; the device is set up before the agent joins.
#[cfg(feature = "v4l2")]
async fn run_device(path: &std::path::Path, args: &CameraArgs) -> Result<()> {
    let device = v4l2::open(path, args)?;
    let agent = Agent::start(&args.connect, &args.name, "camera", "v4l2").await?;
    let streams = Streams::declare(&agent, args, false).await?;
    v4l2::serve(&agent, args, streams, device).await?;
    Ok(agent.close().await?)
}

/// Without the `v4l2` feature a device is one clear error.
#[cfg(not(feature = "v4l2"))]
async fn run_device(path: &std::path::Path, _args: &CameraArgs) -> Result<()> {
    anyhow::bail!(
        "cannot open {}: this pwf was built without V4L2 cameras (build it with `--features v4l2`)",
        path.display()
    )
}
