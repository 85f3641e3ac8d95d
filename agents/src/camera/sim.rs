//! The simulated cameras, rendered from the scene on the rig clock: the
//! overhead RGB-D camera captures colour and 16-bit depth on `@cmd`, the
//! side camera streams colour at `--fps`.

use anyhow::{Context, Result};
use pwf_protocol::messages::{Action, Command, CommandReply, Image, ImageEncoding};

use super::{
    asked_capture, color_image, encode_png, CameraArgs, CameraRole, LastCapture, Streams,
    CAPTURE_NS,
};
use crate::runtime::{Agent, OnCommand};
use crate::sim::{self, Grid, SimAgent, SimState};
use crate::world::render;

struct SimCamera {
    args: CameraArgs,
    side: render::SideRenderer,
    streams: Streams,
    grid: Grid,
    last_capture: LastCapture,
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
            self.streams.color.publish(t_ns, &image).await?;
        }
        Ok(())
    }
}

impl OnCommand for SimCamera {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply> {
        let (trial, action, t_ns) = match asked_capture(command) {
            Ok(capture) => capture,
            Err(refusal) => return Ok(refusal),
        };
        let Some(depth_stream) = &self.streams.depth else {
            return Ok(CommandReply::refused(
                "this camera streams; it takes no captures",
            ));
        };
        if self.last_capture.is_repeat(&trial.id, action, t_ns) {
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
        self.streams.color.publish(t_ns, &image).await?;
        depth_stream.publish(t_ns, &depth).await?;
        self.last_capture.answered(&trial.id, action, t_ns);
        Ok(CommandReply::done(t_ns + CAPTURE_NS))
    }
}

/// Renders and publishes as the rig clock's ticks and the conductor's
/// captures ask, until SIGINT/SIGTERM.
pub(super) async fn serve(agent: &Agent, args: &CameraArgs, streams: Streams) -> Result<()> {
    let overhead = args.role == CameraRole::Overhead;
    if overhead {
        agent.calibrate("height_above_board_mm", render::OVERHEAD_HEIGHT_MM);
        agent.calibrate("depth_units", "mm");
    }
    agent.calibrate("width_px", args.width);
    agent.calibrate("height_px", args.height);
    let camera = SimCamera {
        side: render::SideRenderer::new(args.sim.seed, args.width, args.height),
        grid: Grid::new(args.sim.epoch_ns, args.fps),
        args: args.clone(),
        streams,
        last_capture: LastCapture::default(),
    };
    sim::serve(agent, &args.sim, !overhead, camera).await
}
