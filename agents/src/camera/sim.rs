//! The simulated cameras, rendered from the scene on the rig clock: the
//! overhead RGB-D camera captures colour and 16-bit depth on `@cmd`, the
//! side and wrist cameras stream colour at `--fps`.

use anyhow::{Context, Result};
use pwf_protocol::messages::{Action, Command, CommandReply, Image, ImageEncoding};
use rayon::prelude::*;

use super::{
    asked_capture, captured, color_image, encode_png, Asked, CameraArgs, CameraRole, Streams,
    CAPTURE_NS,
};
use crate::sim::{self, SimAgent, SimState};
use crate::world::cut;
use crate::world::plan::Kinematics;
use crate::world::render::{self, Kerf, Wrist, WristScene};
use pwf_agent::{Agent, BoxError, Goals, Grid, OnCommand, Window};

/// How a streaming camera renders.
enum Streamed {
    /// The side view of the arm and slice.
    Side(render::SideRenderer),
    /// The view from a tool's wrist.
    Wrist(render::WristRenderer),
}

/// What one streamed frame shows, worked out from the state before it is
/// rendered (on any core).
enum Shot<'a> {
    Side(Kinematics),
    Wrist(WristScene<'a>),
}

impl Streamed {
    /// The renderer of a streaming `role`; `None` for the overhead camera.
    fn of(role: CameraRole, seed: u64, width: u32, height: u32) -> Option<Self> {
        let wrist = |tool| {
            Some(Streamed::Wrist(render::WristRenderer::new(
                seed, tool, width, height,
            )))
        };
        match role {
            CameraRole::Overhead => None,
            CameraRole::Side => Some(Streamed::Side(render::SideRenderer::new(
                seed, width, height,
            ))),
            CameraRole::KnifeWrist => wrist(Wrist::Knife),
            CameraRole::TongsWrist => wrist(Wrist::Tongs),
        }
    }

    /// What the camera sees at capture time `t_ns`.
    fn shot<'a>(&self, state: &'a SimState, t_ns: i64) -> Shot<'a> {
        let wrist = match self {
            Streamed::Side(_) => return Shot::Side(state.kinematics_at(t_ns)),
            Streamed::Wrist(renderer) => renderer.wrist(),
        };
        let trial = state.scene().map(|s| &s.trial);
        let (tool, food) = match (state.cut_at(t_ns), trial) {
            (Some((plan, t_s)), Some(trial)) => {
                let knife = plan.at(t_s);
                let kerf = if t_s >= plan.through_s() {
                    Kerf::Through
                } else if knife.depth_in_food_m > 0.0 {
                    Kerf::Cutting
                } else {
                    Kerf::None
                };
                let tool = match wrist {
                    Wrist::Knife => knife.as_arm(),
                    Wrist::Tongs => plan.tongs_at(t_s),
                };
                (tool, Some((trial, plan.food_height_m(), kerf)))
            }
            _ => match wrist {
                Wrist::Knife => (cut::knife_home(), None),
                Wrist::Tongs => (cut::tongs_home(), None),
            },
        };
        Shot::Wrist(WristScene {
            tool_m: tool.ee_m,
            opening_m: tool.gripper_width_m,
            food,
        })
    }

    /// Renders frame `frame` of `shot`.
    fn render(&self, state: &SimState, frame: u64, shot: &Shot) -> image::RgbImage {
        let seed = state.seed();
        match (self, shot) {
            (Streamed::Side(side), Shot::Side(arm)) => {
                side.render(seed, frame, state.scene().map(|s| &s.trial), arm)
            }
            (Streamed::Wrist(wrist), Shot::Wrist(scene)) => wrist.render(seed, frame, scene),
            _ => unreachable!("a shot is taken by its own renderer"),
        }
    }
}

struct SimCamera {
    args: CameraArgs,
    streamed: Option<Streamed>,
    streams: Streams,
    grid: Grid,
    goals: Goals,
}

impl SimCamera {
    /// Renders and encodes the streamed view at each `(frame, t_ns)`, the
    /// frames shared out over the cores: at `--speed max` a tick holds
    /// several frames, and the side camera is the rig's busiest agent.
    fn streamed_frames(
        &self,
        streamed: &Streamed,
        state: &SimState,
        frames: &[(u64, i64)],
    ) -> Result<Vec<Image>> {
        let shots: Vec<_> = frames
            .iter()
            .map(|&(frame, t_ns)| (frame, streamed.shot(state, t_ns)))
            .collect();
        shots
            .par_iter()
            .map(|(frame, shot)| color_image(&self.args, streamed.render(state, *frame, shot)))
            .collect()
    }
}

impl SimAgent for SimCamera {
    async fn on_tick(&mut self, state: &SimState, window: Window) -> Result<()> {
        let to_ns = window.to_ns;
        let Some(streamed) = &self.streamed else {
            return Ok(());
        };
        let frames = self.grid.take_until(to_ns);
        let images = self.streamed_frames(streamed, state, &frames)?;
        for ((_, t_ns), image) in frames.into_iter().zip(images) {
            self.streams.color.publish(t_ns, &image).await?;
        }
        Ok(())
    }
}

impl OnCommand for SimCamera {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        let Asked {
            trial,
            action,
            t_ns,
            goal,
        } = match asked_capture(command) {
            Ok(capture) => capture,
            Err(why) => return Ok(CommandReply::refused(why)),
        };
        if let Err(why) = crate::world::catalog::check_simulable(&trial) {
            return Ok(CommandReply::refused(why));
        }
        let Some(depth_stream) = &self.streams.depth else {
            return Ok(CommandReply::refused(
                "this camera streams; it takes no captures",
            ));
        };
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
        Ok(captured(&goal, t_ns + CAPTURE_NS))
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        Some(&mut self.goals)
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
        streamed: Streamed::of(args.role, args.sim.seed, args.width, args.height),
        grid: Grid::new(args.sim.epoch_ns, args.fps),
        args: args.clone(),
        streams,
        goals: Goals::default(),
    };
    sim::serve(agent, &args.sim, !overhead, camera).await
}
