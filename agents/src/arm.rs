//! The simulated arm agent: 1 kHz `state` and its skills on `@cmd`.
//!
//! What it does depends on its [`Tool`]. With the gripper it plays: push
//! until 10 N, grasp until 60 N, lift 15 cm and release, planned by
//! [`ActionPlan`]. With the knife it cuts ([`CutPlan`]: slicing strokes
//! until the blade reaches the board). With the tongs it takes no command:
//! it holds the food whenever a cut is under way.
//!
//! A skill is a goal: the arm takes it at once (its reply says when the
//! plan expects it to end), moves as it plans, and reports it over once
//! the rig clock passes its end. A goal asked again is answered from the
//! first asking (the agent SDK's goal book), so the arm never moves twice
//! for one command; `Cancel` and `Stop` halt it where it is, and it holds
//! that pose until its next goal. Outside its goals the arm follows the
//! tick's scene (home, or the tongs' hold during a cut). The state stream
//! carries sensor noise on the force/torque, position and gripper width
//! readings (and the force sensor a bias per trial, see
//! [`crate::world::item::Handling`]). Joint values come from a
//! smooth map of the end-effector pose (a stand-in for the arm's inverse
//! kinematics, adequate for the features pwf computes, which use the pose).

use anyhow::Result;
use pwf_protocol::messages::{Action, ArmState, Command, CommandReply, GoalState, GoalStatus};

use crate::sim::{self, SimAgent, SimArgs, SimState};
use crate::world::cut::{self, CutPlan};
use crate::world::noise;
use crate::world::plan::{ActionPlan, Kinematics};
use pwf_agent::{Agent, BoxError, ConnectArgs, Goals, Grid, OnCommand, Stream, StreamSpec, Window};

/// Arm state rate, Hz.
pub const STATE_RATE_HZ: u32 = 1000;
const FORCE_NOISE_N: f64 = 0.03;
/// Noise of the end-effector position reading, m: joint encoders through
/// the kinematic chain.
const POSITION_NOISE_M: f64 = 0.1e-3;
/// Noise of the gripper's width reading, m: the finger encoder's
/// resolution and the fingers' play.
const GRIPPER_NOISE_M: f64 = 0.5e-3;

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
    goals: Goals,
    /// The last goal taken, and how far it went.
    motion: Option<Motion>,
    /// End of the last window published: where a halt takes effect.
    published_until_ns: i64,
}

/// One skill as the arm carries it out.
struct Motion {
    goal: String,
    plan: SkillPlan,
    start_ns: i64,
    end_ns: i64,
    /// Where a cancel or stop halted it.
    halted_ns: Option<i64>,
}

/// What a skill plans, by tool.
enum SkillPlan {
    Play(ActionPlan),
    Cut(CutPlan),
}

impl Motion {
    /// The tool at capture time `t_ns`, if the motion decides it: during
    /// the skill, and after a halt (holding still where it stopped).
    fn at(&self, t_ns: i64) -> Option<Kinematics> {
        let t = match self.halted_ns {
            Some(halted) if t_ns > halted => halted,
            _ if (self.start_ns..=self.end_ns).contains(&t_ns) => t_ns,
            _ => return None,
        };
        let t_s = (t - self.start_ns) as f64 * 1e-9;
        let mut k = match &self.plan {
            SkillPlan::Play(plan) => plan.at(t_s),
            SkillPlan::Cut(plan) => plan.at(t_s).as_arm(),
        };
        if t != t_ns {
            k.ee_vz_m_s = 0.0;
        }
        Some(k)
    }
}

impl SimArm {
    /// Halts the running goal at the last published time, ending it in
    /// `state`.
    fn halt(&mut self, state: GoalState) {
        if let Some(motion) = &mut self.motion {
            if motion.halted_ns.is_none() && self.published_until_ns < motion.end_ns {
                let at = self.published_until_ns.max(motion.start_ns);
                motion.halted_ns = Some(at);
                self.goals.finish(&motion.goal, state, Some(at));
            }
        }
    }

    /// Where the tool is at capture time `t_ns`, and what it feels.
    fn kinematics(&self, state: &SimState, t_ns: i64) -> Kinematics {
        if let Some(k) = self.motion.as_ref().and_then(|m| m.at(t_ns)) {
            return k;
        }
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
    let reading = |noise_m: f64, stream: u64| noise_m * noise::gaussian(seed, stream, n);
    let ee_m = [
        x + reading(POSITION_NOISE_M, 0xe0),
        y + reading(POSITION_NOISE_M, 0xe1),
        z + reading(POSITION_NOISE_M, 0xe2),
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
        ee_position_m: ee_m,
        ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        wrench: [fx, fy, fz, 0.0, 0.0, 0.0],
        gripper_width_m: (k.gripper_width_m + reading(GRIPPER_NOISE_M, 0x961)).max(0.0),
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
        self.published_until_ns = to_ns;
        if let Some(motion) = &self.motion {
            if motion.halted_ns.is_none() && motion.end_ns <= to_ns {
                self.goals
                    .finish(&motion.goal, GoalState::Succeeded, Some(motion.end_ns));
            }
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
                goal,
            } => {
                if let Err(why) = crate::world::catalog::check_simulable(&trial) {
                    return Ok(CommandReply::refused(why));
                }
                // The plan is a pure function of the skill and slice: the
                // one the scene's other agents render, so its end is known.
                let plan = match (self.tool, action) {
                    (Tool::Knife, Action::Cut) => SkillPlan::Cut(CutPlan::new(self.seed, &trial)),
                    (Tool::Gripper, action) if action != Action::Cut => {
                        SkillPlan::Play(ActionPlan::new(self.seed, &trial, action))
                    }
                    (tool, action) => {
                        return Ok(CommandReply::refused(format!(
                            "an arm with the {tool:?} does not {action:?}"
                        )))
                    }
                };
                let duration_ns = match &plan {
                    SkillPlan::Play(plan) => plan.duration_ns(),
                    SkillPlan::Cut(plan) => plan.duration_ns(),
                };
                // A new goal takes over from one still running.
                self.halt(GoalState::Cancelled);
                // A skill asked to start in the past starts now.
                let start_ns = start_ns.max(self.published_until_ns);
                let end_ns = start_ns + duration_ns;
                self.motion = Some(Motion {
                    goal: goal.clone(),
                    plan,
                    start_ns,
                    end_ns,
                    halted_ns: None,
                });
                Ok(CommandReply::of_goal(GoalStatus::running(
                    &goal,
                    Some(end_ns),
                )))
            }
            other => Ok(CommandReply::refused(format!(
                "the arm does not take {other:?}"
            ))),
        }
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        Some(&mut self.goals)
    }

    async fn on_cancel(&mut self, goal: String) -> Result<(), BoxError> {
        if self.motion.as_ref().is_some_and(|m| m.goal == goal) {
            self.halt(GoalState::Cancelled);
        }
        Ok(())
    }

    async fn on_stop(&mut self) -> Result<(), BoxError> {
        self.halt(GoalState::Stopped);
        Ok(())
    }
}

/// The `state` stream every arm agent publishes, lossless, at `rate_hz`.
pub async fn state_stream(agent: &Agent, rate_hz: u32) -> pwf_agent::Result<Stream<ArmState>> {
    agent
        .stream::<ArmState>(
            "state",
            StreamSpec {
                rate_hz: f64::from(rate_hz),
                units: "rad, rad/s, N·m, m, N",
                lossless: true,
            },
        )
        .await
}

/// Runs the simulated arm until SIGINT/SIGTERM.
pub async fn run(args: ArmArgs) -> Result<()> {
    let agent = Agent::start(&args.connect, &args.name, "arm", "sim").await?;
    agent.calibrate("tool", format!("{:?}", args.tool).to_lowercase());
    agent.calibrate("joints", 7);
    agent.calibrate("frame", "base: x forward, y left, z up, z = 0 on the board");
    let state = state_stream(&agent, STATE_RATE_HZ).await?;
    let arm = SimArm {
        seed: args.sim.seed,
        tool: args.tool,
        state,
        grid: Grid::new(args.sim.epoch_ns, STATE_RATE_HZ),
        goals: Goals::default(),
        motion: None,
        published_until_ns: args.sim.epoch_ns - 1,
    };
    sim::serve(&agent, &args.sim, true, arm).await?;
    Ok(agent.close().await?)
}
