//! The simulated arm agent: 1 kHz `state` and its skills on `@cmd`.
//!
//! What it does depends on its [`Tool`]. With the gripper it plays: push
//! until 10 N, grasp until 60 N, lift 15 cm and release, planned by
//! [`ActionPlan`]. With the knife it cuts ([`CutPlan`]: slicing strokes
//! until the blade reaches the board). With the tongs it takes no command:
//! it holds the food whenever a cut is under way. A skill's reply says when
//! it ends on the rig clock. The state stream samples the plan of the tick's scene, with
//! sensor noise on the force/torque readings. Joint values come from a
//! smooth map of the end-effector pose (a stand-in for the arm's inverse
//! kinematics, adequate for the features pwf computes, which use the pose).

use anyhow::Result;
use pwf_protocol::messages::{Action, ArmState, Command, CommandReply};

use crate::sim::{self, SimAgent, SimArgs, SimState};
use crate::world::cut::{self, CutPlan};
use crate::world::noise;
use crate::world::plan::{ActionPlan, Kinematics};
use pwf_agent::{Agent, BoxError, ConnectArgs, Grid, OnCommand, Stream, StreamSpec, Window};

/// Arm state rate, Hz.
pub const STATE_RATE_HZ: u32 = 1000;
const FORCE_NOISE_N: f64 = 0.03;

/// What the arm holds: which skills it takes and what it feels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Tool {
    /// The playing arm's parallel gripper.
    Gripper,
    /// The cutting rig's knife.
    Knife,
    /// The cutting rig's tongs, holding the food for the knife.
    Tongs,
}

/// Options of `pwf agent arm`.
#[derive(Debug, Clone, clap::Args)]
pub struct ArmArgs {
    /// Agent name.
    #[arg(long, default_value = "arm")]
    pub name: String,
    /// What the arm holds.
    #[arg(long, value_enum, default_value = "gripper")]
    pub tool: Tool,
    #[command(flatten)]
    pub connect: ConnectArgs,
    #[command(flatten)]
    pub sim: SimArgs,
}

struct SimArm {
    seed: u64,
    tool: Tool,
    state: Stream<ArmState>,
    grid: Grid,
}

impl SimArm {
    /// Where the tool is at capture time `t_ns`, and what it feels.
    fn kinematics(&self, state: &SimState, t_ns: i64) -> Kinematics {
        match (self.tool, state.cut_at(t_ns)) {
            (Tool::Gripper, _) => state.kinematics_at(t_ns),
            (Tool::Knife, Some((plan, t_s))) => plan.at(t_s).as_arm(),
            (Tool::Knife, None) => cut::knife_home(),
            (Tool::Tongs, Some((plan, t_s))) => plan.tongs_at(t_s),
            (Tool::Tongs, None) => cut::tongs_home(),
        }
    }
}

/// The arm's full state for kinematics `k`, sample `n` of the stream.
pub fn arm_state(seed: u64, n: u64, k: &Kinematics) -> ArmState {
    let [x, y, z] = k.ee_m;
    let q = [
        y.atan2(x),
        -0.6 + 1.8 * (0.25 - z),
        0.0,
        -2.2 + 1.2 * (x - 0.5) + 2.0 * (0.25 - z),
        0.0,
        1.6 + 0.8 * (0.25 - z),
        0.785,
    ];
    let qd = [
        0.0,
        -1.8 * k.ee_vz_m_s,
        0.0,
        -2.0 * k.ee_vz_m_s,
        0.0,
        -0.8 * k.ee_vz_m_s,
        0.0,
    ];
    let fz = k.force_z_n + FORCE_NOISE_N * noise::gaussian(seed, 0xa2f, n);
    let fx = k.force_x_n + FORCE_NOISE_N * noise::gaussian(seed, 0xa2f0, n);
    let fy = FORCE_NOISE_N * noise::gaussian(seed, 0xa2f1, n);
    let lever = [0.0, 0.45, 0.0, 0.3, 0.0, 0.1, 0.0];
    let gravity = [0.0, -12.0, 0.5, 8.0, 0.2, 1.5, 0.0];
    let tau: Vec<f64> = (0..7).map(|j| gravity[j] + lever[j] * fz).collect();
    ArmState {
        joint_position_rad: q,
        joint_velocity_rad_s: qd,
        joint_torque_nm: tau.try_into().expect("7 joints"),
        ee_position_m: k.ee_m,
        ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        wrench: [fx, fy, fz, 0.0, 0.0, 0.0],
        gripper_width_m: k.gripper_width_m,
        gripper_force_n: k.gripper_force_n,
    }
}

impl SimAgent for SimArm {
    async fn on_tick(&mut self, state: &SimState, window: Window) -> Result<()> {
        let to_ns = window.to_ns;
        for (n, t_ns) in self.grid.take_until(to_ns) {
            let body = arm_state(state.seed(), n, &self.kinematics(state, t_ns));
            self.state.publish(t_ns, &body).await?;
        }
        Ok(())
    }
}

impl OnCommand for SimArm {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        match command {
            Command::Skill {
                action,
                trial,
                start_ns,
            } => {
                if let Err(why) = crate::world::catalog::check_simulable(&trial) {
                    return Ok(CommandReply::refused(why));
                }
                // The plan is a pure function of the skill and slice: the
                // same one the ticks will replay, so its end is known now.
                let duration_ns = match (self.tool, action) {
                    (Tool::Knife, Action::Cut) => CutPlan::new(self.seed, &trial).duration_ns(),
                    (Tool::Gripper, action) if action != Action::Cut => {
                        ActionPlan::new(self.seed, &trial, action).duration_ns()
                    }
                    (tool, action) => {
                        return Ok(CommandReply::refused(format!(
                            "an arm with the {tool:?} does not {action:?}"
                        )))
                    }
                };
                Ok(CommandReply::done(start_ns + duration_ns))
            }
            other => Ok(CommandReply::refused(format!(
                "the arm does not take {other:?}"
            ))),
        }
    }
}

/// Runs the simulated arm until SIGINT/SIGTERM.
pub async fn run(args: ArmArgs) -> Result<()> {
    let agent = Agent::start(&args.connect, &args.name, "arm", "sim").await?;
    agent.calibrate("tool", format!("{:?}", args.tool).to_lowercase());
    agent.calibrate("joints", 7);
    agent.calibrate("frame", "base: x forward, y left, z up, z = 0 on the board");
    let state = agent
        .stream::<ArmState>(
            "state",
            StreamSpec {
                rate_hz: f64::from(STATE_RATE_HZ),
                units: "rad, rad/s, N·m, m, N",
                lossless: true,
            },
        )
        .await?;
    let arm = SimArm {
        seed: args.sim.seed,
        tool: args.tool,
        state,
        grid: Grid::new(args.sim.epoch_ns, STATE_RATE_HZ),
    };
    sim::serve(&agent, &args.sim, true, arm).await?;
    Ok(agent.close().await?)
}
