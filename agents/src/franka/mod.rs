//! The Franka arm agent: a real FR3 or Panda (or a simulator that speaks
//! their protocol) on the fabric, over the robot's own network interface
//! (FCI) through `franka-rs`.
//!
//! It publishes `state` from every robot state the controller sends (1 kHz
//! on a real arm), stamped with the robot's own time mapped onto the wall
//! clock, in the board frame (z = 0 with the fingertips on the board,
//! `--board-z`). It serves the playing skills as goals on `@cmd`
//! ([`skill`]): push until 10 N, reset, grasp at 60 N, lift to 15 cm and
//! release, each driven from the measured state inside the safety envelope
//! of its options (speed, force, workspace box, timeout). A goal asked
//! again is answered from the goal book and never moves the arm twice;
//! `Cancel` and `Stop` bring it to rest within the ramp's 50 ms. A reflex
//! or error of the robot fails the goal with the robot's words and leaves
//! the arm refusing goals until `Resume`, which runs the robot's automatic
//! error recovery: the commander decides when the arm may move again.
//!
//! The robot's state is read on one thread ([`robot`]), the gripper's on
//! another ([`gripper`]); both connections fail at start with one line
//! (refused, unreachable, wrong protocol version), and a connection lost
//! later ends the agent with an error after what it published is out.

pub mod gripper;
pub mod robot;
pub mod skill;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use franka::{FciVersion, RealtimeConfig, Robot, RobotOptions, VersionPolicy};
use pwf_agent::{serve_free_running, Agent, BoxError, ConnectArgs, Goals, OnCommand, Stream};
use pwf_protocol::messages::{ArmState, Command, CommandReply, GoalState, GoalStatus};
use tokio::sync::{mpsc, Notify};

use gripper::GripperLink;
use robot::{Frame, MotionEnd, Reading, RobotLink, ROBOT_RATE_HZ};
use skill::{Halt, Limits, Segment, Site, Skill, Step};

/// The gripper's port, beside the robot's.
pub const GRIPPER_PORT: u16 = 1338;
/// How long `Stop` waits for the arm to come to rest before it answers.
const STOP_WAIT: Duration = Duration::from_millis(200);
/// How long `Cancel` waits for the arm to come to rest before it answers.
const CANCEL_WAIT: Duration = Duration::from_secs(1);

/// Which protocol the robot speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Model {
    /// Ask the robot: FCI v10 (FR3), or v5 (Panda) if it says so.
    Auto,
    /// Franka Research 3: FCI v10.
    Fr3,
    /// Panda (FER): FCI v5.
    Panda,
}

/// Which way the robot's force estimate points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WrenchSign {
    /// The force the robot exerts on what it touches: pressing down reads
    /// negative z (libfranka issue 26's reading; check on your robot).
    Exerted,
    /// The force acting on the robot: pressing down reads positive z.
    OnRobot,
}

/// Options of `pwf agent franka`.
#[derive(Debug, Clone, clap::Args)]
pub struct FrankaArgs {
    /// Agent name.
    #[arg(long, default_value = "arm")]
    pub name: String,
    /// The robot's controller: `HOST` or `HOST:PORT` (port 1337).
    #[arg(long, value_name = "HOST")]
    pub robot: String,
    /// The gripper: `HOST:PORT` (default: the robot's host, port 1338).
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "no_gripper")]
    pub gripper: Option<String>,
    /// The arm has no Franka Hand: grasp and release are refused.
    #[arg(long)]
    pub no_gripper: bool,
    /// The robot's model, which sets the protocol version.
    #[arg(long, value_enum, default_value = "auto")]
    pub model: Model,
    /// The end effector's z in the robot's base frame when the fingertips
    /// touch the board, m: z = 0 of the published frame.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub board_z: f64,
    /// Which way the robot's `O_F_ext_hat_K` points: pwf publishes the
    /// reaction on the hand (the food pushing up is +z).
    #[arg(long, value_enum, default_value = "exerted")]
    pub wrench_sign: WrenchSign,
    /// Where the food lies, `X,Y` in the robot's base frame, m.
    #[arg(long, value_name = "X,Y", default_value = "0.5,0.0", value_parser = parse_xy)]
    pub food_at: [f64; 2],
    /// Height of the home pose above the board, m.
    #[arg(long, default_value_t = 0.2)]
    pub home_height: f64,
    /// Height above the board where the push slows down to find the food
    /// (above the tallest item), m.
    #[arg(long, default_value_t = 0.06)]
    pub approach_height: f64,
    /// Height above the board the fingertips grasp at, m.
    #[arg(long, default_value_t = 0.01)]
    pub grasp_height: f64,
    /// Finger opening before a grasp, m.
    #[arg(long, default_value_t = 0.08)]
    pub open_width: f64,
    /// Fastest commanded hand speed, m/s.
    #[arg(long, default_value_t = 0.1)]
    pub max_speed: f64,
    /// A reaction past this stops any motion, N.
    #[arg(long, default_value_t = 40.0)]
    pub max_force: f64,
    /// How far the hand may go from the food in x and y, m; z runs from
    /// the board to `--ceiling`.
    #[arg(long, default_value_t = 0.15)]
    pub reach: f64,
    /// Highest the hand may go above the board, m.
    #[arg(long, default_value_t = 0.35)]
    pub ceiling: f64,
    /// Longest any one motion may take, s.
    #[arg(long, default_value_t = 30.0)]
    pub motion_timeout: f64,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

fn parse_xy(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{text:?} is not X,Y in metres: {e}"))?;
    parts
        .try_into()
        .map_err(|_| format!("{text:?} is not X,Y in metres"))
}

impl FrankaArgs {
    fn site(&self) -> Site {
        Site {
            food_xy_m: self.food_at,
            home_height_m: self.home_height,
            approach_height_m: self.approach_height,
            grasp_height_m: self.grasp_height,
            open_width_m: self.open_width,
            gripper: !self.no_gripper,
        }
    }

    fn limits(&self) -> Limits {
        let [x, y] = self.food_at;
        Limits {
            max_speed_m_s: self.max_speed,
            max_force_n: self.max_force,
            // The fingertips may touch the board, not press into it.
            box_min_m: [x - self.reach, y - self.reach, -0.002],
            box_max_m: [x + self.reach, y + self.reach, self.ceiling],
            motion_timeout_s: self.motion_timeout,
        }
    }

    fn gripper_address(&self) -> Option<String> {
        if self.no_gripper {
            return None;
        }
        Some(self.gripper.clone().unwrap_or_else(|| {
            let host = self
                .robot
                .rsplit_once(':')
                .map_or(self.robot.as_str(), |(h, _)| h);
            format!("{host}:{GRIPPER_PORT}")
        }))
    }

    fn version(&self) -> VersionPolicy {
        match self.model {
            Model::Auto => VersionPolicy::Auto,
            Model::Fr3 => VersionPolicy::Exact(FciVersion::V10),
            Model::Panda => VersionPolicy::Exact(FciVersion::V5),
        }
    }
}

/// Connects to the robot on a thread of its own: `franka-rs` raises the
/// calling thread's scheduling priority where it may, which must not be a
/// thread of the async runtime.
async fn connect_robot(args: &FrankaArgs) -> Result<Robot> {
    let (address, version) = (args.robot.clone(), args.version());
    let connect = std::thread::Builder::new()
        .name("franka-connect".into())
        .spawn(move || {
            let options = RobotOptions::new(RealtimeConfig::Ignore).with_version(version);
            Robot::with_options(&address, options)
        })?;
    let robot = tokio::task::spawn_blocking(move || connect.join())
        .await?
        .map_err(|_| anyhow!("connecting to the robot panicked"))?;
    robot.map_err(|e| anyhow!("cannot connect to the Franka at {}: {e}", args.robot))
}

/// Runs the agent until SIGINT/SIGTERM, or until the robot is lost.
pub async fn run(args: FrankaArgs) -> Result<()> {
    let robot = connect_robot(&args).await?;
    let fci = robot.fci_version();
    let gripper = match args.gripper_address() {
        Some(address) => {
            let link = tokio::task::spawn_blocking({
                let address = address.clone();
                move || GripperLink::connect(&address)
            })
            .await?
            .map_err(|e| anyhow!("cannot connect to the Franka Hand at {address}: {e}"))?;
            Some(Arc::new(link))
        }
        None => None,
    };
    let agent = Agent::start(&args.connect, &args.name, "arm", "franka").await?;
    agent.calibrate("robot", &args.robot);
    agent.calibrate("fci", format!("{fci:?}"));
    agent.calibrate("tool", if gripper.is_some() { "gripper" } else { "none" });
    agent.calibrate("joints", 7);
    agent.calibrate(
        "frame",
        format!(
            "robot base: x forward, y left, z up, z = 0 on the board (base z {} m)",
            args.board_z
        ),
    );
    agent.calibrate(
        "wrench",
        format!(
            "the reaction on the hand from the robot's estimate O_F_ext_hat_K ({:?}), zeroed at each motion's start",
            args.wrench_sign
        ),
    );
    agent.calibrate("t_ns", "the robot's time (ms), fitted to the wall clock");
    let state = crate::arm::state_stream(&agent, ROBOT_RATE_HZ).await?;
    let (readings, arriving) = mpsc::unbounded_channel();
    let frame = Frame {
        board_z_m: args.board_z,
        wrench_sign: match args.wrench_sign {
            WrenchSign::Exerted => -1.0,
            WrenchSign::OnRobot => 1.0,
        },
        gripper: gripper.as_ref().map(|g| g.reading()),
    };
    let link = Arc::new(RobotLink::start(robot, frame, readings)?);
    let (ended, ends) = mpsc::unbounded_channel();
    let mut arm = FrankaArm {
        link,
        gripper,
        site: args.site(),
        limits: args.limits(),
        goals: Goals::default(),
        ended,
        ends,
        running: None,
        fault: Arc::default(),
    };
    let published = serve_free_running(&agent, publish(&agent, arriving, &state), &mut arm).await;
    agent.close().await?;
    Ok(published?)
}

/// Publishes every robot state; counts the robot's states that never
/// arrived (its millisecond counter skipping) in the manifest. Ends with an
/// error when the robot is lost.
async fn publish(
    agent: &Agent,
    mut arriving: mpsc::UnboundedReceiver<Reading>,
    state: &Stream<ArmState>,
) -> Result<()> {
    let (mut last_ms, mut missed) = (None::<u64>, 0u64);
    while let Some(reading) = arriving.recv().await {
        match reading {
            Reading::State {
                t_ns,
                robot_ms,
                state: body,
            } => {
                if let Some(last) = last_ms {
                    if robot_ms <= last {
                        continue;
                    }
                    if robot_ms > last + 1 {
                        missed += robot_ms - last - 1;
                        agent.calibrate("robot_states_missed", missed);
                    }
                }
                last_ms = Some(robot_ms);
                state.publish(t_ns, &body).await?;
            }
            Reading::Lost(why) => {
                agent.calibrate("robot", format!("lost: {why}"));
                bail!("lost the Franka after {} states: {why}", state.published());
            }
        }
    }
    Ok(())
}

/// The goal under way.
struct Running {
    goal: String,
    /// How it ends if halted from outside: cancelled or stopped.
    halted_as: Arc<Mutex<GoalState>>,
    /// Wakes a gripper command to stop it.
    halt_gripper: Arc<Notify>,
    task: tokio::task::JoinHandle<()>,
}

struct FrankaArm {
    link: Arc<RobotLink>,
    gripper: Option<Arc<GripperLink>>,
    site: Site,
    limits: Limits,
    goals: Goals,
    ended: mpsc::UnboundedSender<GoalStatus>,
    ends: mpsc::UnboundedReceiver<GoalStatus>,
    running: Option<Running>,
    /// A robot error that stopped the arm, until `Resume` recovers it.
    fault: Arc<Mutex<Option<String>>>,
}

impl FrankaArm {
    /// Halts the running goal as `state` and waits up to `wait` for the
    /// arm to come to rest.
    async fn halt(&mut self, state: GoalState, wait: Duration) -> Result<(), BoxError> {
        let Some(running) = self.running.as_mut() else {
            return Ok(());
        };
        *running.halted_as.lock().expect("never poisoned") = state;
        self.link.halt();
        running.halt_gripper.notify_one();
        if tokio::time::timeout(wait, &mut running.task).await.is_err() {
            return Err(format!(
                "the arm was still moving {} ms after the halt",
                wait.as_millis()
            )
            .into());
        }
        self.running = None;
        Ok(())
    }
}

impl OnCommand for FrankaArm {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        let Command::Skill { action, goal, .. } = command else {
            return Ok(CommandReply::refused(format!(
                "the Franka arm does not take {command:?}"
            )));
        };
        if let Some(why) = self.fault.lock().expect("never poisoned").clone() {
            return Ok(CommandReply::refused(format!(
                "the arm stopped on a robot error ({why}): send Resume to recover it"
            )));
        }
        if let Some(running) = &self.running {
            if !running.task.is_finished() {
                return Ok(CommandReply::refused(format!(
                    "goal {} is still running: cancel it first",
                    running.goal
                )));
            }
        }
        let skill = Skill::of(action, &self.site)?;
        skill.check(&self.limits)?;
        let uses_gripper = skill.steps.iter().any(|s| matches!(s, Step::Gripper(_)));
        if uses_gripper && self.gripper.is_none() {
            return Ok(CommandReply::refused(format!(
                "{action:?} needs the gripper, and this arm has none"
            )));
        }
        let halted_as = Arc::new(Mutex::new(GoalState::Cancelled));
        let halt_gripper = Arc::new(Notify::new());
        let execution = Execution {
            goal: goal.clone(),
            link: self.link.clone(),
            gripper: self.gripper.clone(),
            limits: self.limits,
            halted_as: halted_as.clone(),
            halt_gripper: halt_gripper.clone(),
            fault: self.fault.clone(),
        };
        let ended = self.ended.clone();
        let task = tokio::spawn(async move {
            let status = execution.run(skill).await;
            let _ = ended.send(status);
        });
        self.running = Some(Running {
            goal: goal.clone(),
            halted_as,
            halt_gripper,
            task,
        });
        Ok(CommandReply::of_goal(GoalStatus::running(&goal, None)))
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        while let Ok(status) = self.ends.try_recv() {
            self.goals.end(status);
        }
        Some(&mut self.goals)
    }

    async fn on_cancel(&mut self, goal: String) -> Result<(), BoxError> {
        if self.running.as_ref().is_some_and(|r| r.goal == goal) {
            self.halt(GoalState::Cancelled, CANCEL_WAIT).await?;
        }
        Ok(())
    }

    async fn on_stop(&mut self) -> Result<(), BoxError> {
        self.halt(GoalState::Stopped, STOP_WAIT).await
    }

    async fn on_resume(&mut self) -> Result<(), BoxError> {
        let fault = self.fault.lock().expect("never poisoned").clone();
        if let Some(why) = fault {
            self.link
                .recover()
                .await
                .map_err(|e| format!("recovering from {why}: {e}"))?;
            tracing::info!("recovered from the robot error: {why}");
            *self.fault.lock().expect("never poisoned") = None;
        }
        Ok(())
    }
}

/// One goal's skill, carried out step by step.
struct Execution {
    goal: String,
    link: Arc<RobotLink>,
    gripper: Option<Arc<GripperLink>>,
    limits: Limits,
    halted_as: Arc<Mutex<GoalState>>,
    halt_gripper: Arc<Notify>,
    fault: Arc<Mutex<Option<String>>>,
}

impl Execution {
    /// Runs `skill` and says how its goal ended.
    async fn run(self, skill: Skill) -> GoalStatus {
        let outcome = self.steps(&skill.steps).await;
        let end_ns = Some(pwf_protocol::time::now_ns());
        match outcome {
            Ok(()) => GoalStatus::over(&self.goal, GoalState::Succeeded, end_ns),
            Err(Ended::Halted) => {
                let state = *self.halted_as.lock().expect("never poisoned");
                GoalStatus::over(&self.goal, state, end_ns)
            }
            Err(Ended::Failed(why)) => GoalStatus {
                end_ns,
                ..GoalStatus::failed(&self.goal, why)
            },
        }
    }

    async fn steps(&self, steps: &[Step]) -> Result<(), Ended> {
        let mut index = 0;
        while index < steps.len() {
            match steps[index] {
                Step::Arm(_) => {
                    // Consecutive segments are one motion: no stop between.
                    let segments: Vec<Segment> = steps[index..]
                        .iter()
                        .map_while(|s| match s {
                            Step::Arm(segment) => Some(*segment),
                            Step::Gripper(_) => None,
                        })
                        .collect();
                    index += segments.len();
                    match self.link.run_motion(segments, self.limits).await {
                        MotionEnd::Done => {}
                        MotionEnd::Halted(Halt::Asked) => return Err(Ended::Halted),
                        MotionEnd::Halted(Halt::Unsafe(why)) => return Err(Ended::Failed(why)),
                        MotionEnd::Robot(why) => {
                            *self.fault.lock().expect("never poisoned") = Some(why.clone());
                            return Err(Ended::Failed(format!("the robot stopped: {why}")));
                        }
                    }
                }
                Step::Gripper(command) => {
                    index += 1;
                    let gripper = self
                        .gripper
                        .as_ref()
                        .expect("checked when the goal was taken");
                    tokio::select! {
                        done = gripper.run(command) => done.map_err(|why| Ended::Failed(format!("the gripper: {why}")))?,
                        _ = self.halt_gripper.notified() => {
                            gripper.stop().await.map_err(|why| Ended::Failed(format!("stopping the gripper: {why}")))?;
                            return Err(Ended::Halted);
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// Why a skill ended before its last step.
enum Ended {
    /// Cancelled or stopped.
    Halted,
    /// Unsafe, refused by the robot, or an error: why.
    Failed(String),
}
