//! The simulated cameras: the overhead RGB-D camera, which captures colour
//! and 16-bit depth on `@cmd`, and the side camera, which streams JPEG at a
//! fixed rate on the rig clock.

use std::io::Cursor;

use anyhow::{Context, Result};
use image::ImageFormat;
use pwf_protocol::messages::{Action, Command, CommandReply, Image, ImageEncoding};

use crate::connect::ConnectArgs;
use crate::runtime::{Agent, Stream, StreamSpec};
use crate::sim::{self, Grid, SimAgent, SimArgs, SimState};
use crate::world::render;

/// How long an overhead capture takes (exposure and readout), ns.
pub const CAPTURE_NS: i64 = 33_000_000;

/// Which camera an agent simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraRole {
    /// Overhead RGB-D: colour + depth, captured on command.
    Overhead,
    /// Side view: colour streamed at `--fps`.
    Side,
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
    /// Frames per second (side camera).
    #[arg(long, default_value_t = 15)]
    pub fps: u32,
    /// Colour encoding.
    #[arg(long, value_enum, default_value = "jpeg")]
    pub format: ColorFormat,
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
fn encode_jpeg(rgb: &image::RgbImage) -> Result<Vec<u8>> {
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

struct SimCamera {
    args: CameraArgs,
    side: render::SideRenderer,
    color: Stream<Image>,
    depth: Option<Stream<Image>>,
    grid: Grid,
    /// The last capture taken (trial, before/after, time): a conductor that
    /// asks again (its answer was lost) gets the same answer, not a second
    /// image.
    last_capture: Option<(String, Action, i64)>,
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

impl SimCamera {
    /// Renders and encodes the side view at each `(frame, t_ns)`, the
    /// frames shared out over the cores: at `--speed max` a tick holds
    /// several frames, and the side camera is the rig's busiest agent.
    fn side_frames(&self, state: &SimState, frames: &[(u64, i64)]) -> Result<Vec<Image>> {
        let trial = state.scene().map(|s| &s.trial);
        let poses: Vec<_> = frames
            .iter()
            .map(|&(frame, t_ns)| (frame, state.kinematics_at(t_ns)))
            .collect();
        let (side, args, seed) = (&self.side, &self.args, state.seed());
        let work = |part: &[(u64, _)]| -> Result<Vec<Image>> {
            part.iter()
                .map(|(frame, arm)| color_image(args, side.render(seed, *frame, trial, arm)))
                .collect()
        };
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        if poses.len() < 2 || cores < 2 {
            return work(&poses);
        }
        std::thread::scope(|scope| {
            let parts: Vec<_> = poses
                .chunks(poses.len().div_ceil(cores))
                .map(|part| scope.spawn(move || work(part)))
                .collect();
            let mut images = Vec::with_capacity(poses.len());
            for part in parts {
                images.extend(part.join().expect("a side frame's thread panicked")?);
            }
            Ok(images)
        })
    }
}

impl SimAgent for SimCamera {
    async fn on_tick(&mut self, state: &SimState, _from: i64, to_ns: i64) -> Result<()> {
        let frames = self.grid.take_until(to_ns);
        let images = self.side_frames(state, &frames)?;
        for ((_, t_ns), image) in frames.into_iter().zip(images) {
            self.color.publish(t_ns, &image).await?;
        }
        Ok(())
    }

    async fn on_command(&mut self, command: Command) -> Result<CommandReply> {
        let Command::Capture {
            trial,
            action,
            t_ns,
        } = command
        else {
            return Ok(CommandReply::refused("cameras take only Capture"));
        };
        let Some(depth_stream) = &self.depth else {
            return Ok(CommandReply::refused(
                "this camera streams; it takes no captures",
            ));
        };
        let capture = (trial.id.clone(), action, t_ns);
        if self.last_capture.as_ref() == Some(&capture) {
            return Ok(CommandReply::done(t_ns + CAPTURE_NS));
        }
        let after = action == Action::CaptureAfter;
        let (rgb, depth) = render::overhead(
            self.args.sim.seed,
            &trial,
            after,
            self.args.width,
            self.args.height,
        );
        let image = color_image(&self.args, rgb)?;
        let depth = Image {
            width: depth.width(),
            height: depth.height(),
            encoding: ImageEncoding::Png,
            frame_id: format!("{}_depth", self.args.name),
            data: encode_png(&image::DynamicImage::ImageLuma16(depth))
                .context("encoding depth image")?,
        };
        self.color.publish(t_ns, &image).await?;
        depth_stream.publish(t_ns, &depth).await?;
        self.last_capture = Some(capture);
        Ok(CommandReply::done(t_ns + CAPTURE_NS))
    }
}

/// Runs a simulated camera until SIGINT/SIGTERM.
pub async fn run(args: CameraArgs) -> Result<()> {
    let agent = Agent::start(&args.connect, &args.name, "camera", "sim").await?;
    agent.calibrate("width_px", args.width);
    agent.calibrate("height_px", args.height);
    let overhead = args.role == CameraRole::Overhead;
    if overhead {
        agent.calibrate("height_above_board_mm", render::OVERHEAD_HEIGHT_MM);
        agent.calibrate("depth_units", "mm");
    }
    let rate = if overhead { 0.0 } else { f64::from(args.fps) };
    // Images are large: a lost frame is counted, never worth stalling the arm.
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
    let depth = if overhead {
        Some(
            agent
                .stream::<Image>(
                    "depth",
                    StreamSpec {
                        rate_hz: 0.0,
                        units: "mm",
                        lossless: true,
                    },
                )
                .await?,
        )
    } else {
        None
    };
    let camera = SimCamera {
        side: render::SideRenderer::new(args.sim.seed, args.width, args.height),
        grid: Grid::new(args.sim.epoch_ns, args.fps),
        args: args.clone(),
        color,
        depth,
        last_capture: None,
    };
    sim::serve(&agent, &args.sim, !overhead, camera).await?;
    agent.close().await
}
