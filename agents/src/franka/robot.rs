//! The link to the robot: one thread that owns the FCI connection, streams
//! every robot state it receives, and runs the motions it is handed.
//!
//! libfranka's model, which `franka-rs` follows, is one blocking loop at a
//! time: reading the state (`read`) or a motion (`control_*`), whose
//! callback sees every state the robot sends (1 kHz on a real arm). So the
//! thread reads while idle and, when a [`Job`] arrives, ends the read and
//! runs it; every state of both loops becomes an [`ArmState`] on the
//! [`Reading`] channel, stamped with the robot's own time mapped onto the
//! wall clock ([`FrameClock`], [`Tracking::Stepped`]: a simulator's clock
//! can fall behind real time). A lost connection ends the thread with a
//! last [`Reading::Lost`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, TryRecvError};
use std::sync::{Arc, Mutex};

use franka::{CartesianVelocities, ControllerMode, FrankaError, Robot, RobotState};
use pwf_protocol::messages::ArmState;
use tokio::sync::{mpsc as async_mpsc, oneshot};

use super::gripper::GripperReading;
use super::skill::{Halt, Limits, Motion, Segment, Sensed};
use crate::frame_clock::{FrameClock, Tracking};

/// The robot controller's state rate, Hz: its time counts milliseconds.
pub const ROBOT_RATE_HZ: u32 = 1000;
/// How the robot's time is followed: a real controller's counter keeps
/// real time, a simulator's falls behind it when a step takes longer than
/// a millisecond; 50 ms of states smooth the arrival jitter.
const CLOCK_TRACKING: Tracking = Tracking::Stepped { window_s: 0.05 };
/// States averaged for the force estimate's zero at the start of a motion.
const TARE_STATES: usize = 50;

/// What the robot thread hands over.
#[derive(Debug)]
pub enum Reading {
    /// One robot state, at its capture time on the wall clock.
    State {
        /// Capture time, ns.
        t_ns: i64,
        /// The robot's own time, ms.
        robot_ms: u64,
        /// The state as pwf publishes it.
        state: Box<ArmState>,
    },
    /// The connection is gone: why. Nothing follows.
    Lost(String),
}

/// How a motion ended.
#[derive(Debug, Clone, PartialEq)]
pub enum MotionEnd {
    /// Through its last segment, at rest.
    Done,
    /// Brought to rest early.
    Halted(Halt),
    /// The robot refused or aborted it (a reflex, an error): its words.
    Robot(String),
}

/// Work for the robot thread.
pub enum Job {
    /// Run `segments` inside `limits`; the end goes to `done`.
    Move {
        /// The arm's segments, in order.
        segments: Vec<Segment>,
        /// The safety envelope.
        limits: Limits,
        /// Where the end is told.
        done: oneshot::Sender<MotionEnd>,
    },
    /// Clear the robot's error state (after a reflex); the outcome goes to
    /// `done`.
    Recover(oneshot::Sender<Result<(), String>>),
}

/// How robot states become pwf's [`ArmState`]: the board frame and the
/// gripper's latest reading.
#[derive(Clone)]
pub struct Frame {
    /// The end effector's z (robot base frame) with the fingertips on the
    /// board, m: z = 0 of the board frame.
    pub board_z_m: f64,
    /// The reaction on the hand is this times the robot's force estimate.
    pub wrench_sign: f64,
    /// The gripper's latest reading, if there is a gripper.
    pub gripper: Option<Arc<Mutex<GripperReading>>>,
}

/// The robot thread's handle.
pub struct RobotLink {
    jobs: mpsc::Sender<Job>,
    halt: Arc<AtomicBool>,
}

impl RobotLink {
    /// Starts the thread on a connected `robot`; its states go to
    /// `readings`.
    pub fn start(
        robot: Robot,
        frame: Frame,
        readings: async_mpsc::UnboundedSender<Reading>,
    ) -> std::io::Result<Self> {
        let (jobs, queue) = mpsc::channel();
        let halt = Arc::new(AtomicBool::new(false));
        let link = RobotThread {
            robot,
            stamp: Stamper::new(frame),
            readings,
            queue,
            halt: halt.clone(),
        };
        std::thread::Builder::new()
            .name("franka-robot".into())
            .spawn(move || link.run())?;
        Ok(Self { jobs, halt })
    }

    /// Runs `segments`; resolves once the arm is at rest.
    pub async fn run_motion(&self, segments: Vec<Segment>, limits: Limits) -> MotionEnd {
        let (done, end) = oneshot::channel();
        self.halt.store(false, Ordering::SeqCst);
        if self
            .jobs
            .send(Job::Move {
                segments,
                limits,
                done,
            })
            .is_err()
        {
            return MotionEnd::Robot("lost the Franka: its connection is closed".into());
        }
        end.await
            .unwrap_or_else(|_| MotionEnd::Robot("lost the Franka mid-motion".into()))
    }

    /// Brings the running motion to rest (it ends [`Halt::Asked`]).
    pub fn halt(&self) {
        self.halt.store(true, Ordering::SeqCst);
    }

    /// Clears a reflex or error, as the robot's automatic error recovery
    /// does.
    pub async fn recover(&self) -> Result<(), String> {
        let (done, outcome) = oneshot::channel();
        self.jobs
            .send(Job::Recover(done))
            .map_err(|_| "the robot connection is closed".to_owned())?;
        outcome
            .await
            .unwrap_or_else(|_| Err("the robot connection closed".into()))
    }
}

struct RobotThread {
    robot: Robot,
    stamp: Stamper,
    readings: async_mpsc::UnboundedSender<Reading>,
    queue: mpsc::Receiver<Job>,
    halt: Arc<AtomicBool>,
}

impl RobotThread {
    fn run(mut self) {
        if let Err(e) = self.serve() {
            let _ = self.readings.send(Reading::Lost(e.to_string()));
        }
    }

    /// Reads until a job comes, runs it, and again; returns when the
    /// handle is dropped, or with the error that lost the robot.
    fn serve(&mut self) -> Result<(), FrankaError> {
        loop {
            let mut next = None;
            let (stamp, readings, queue) = (&mut self.stamp, &self.readings, &self.queue);
            self.robot.read(|state| {
                let _ = readings.send(stamp.reading(state));
                match queue.try_recv() {
                    Ok(job) => {
                        next = Some(job);
                        false
                    }
                    Err(TryRecvError::Empty) => true,
                    Err(TryRecvError::Disconnected) => false,
                }
            })?;
            match next {
                None => return Ok(()),
                Some(Job::Move {
                    segments,
                    limits,
                    done,
                }) => {
                    let end = self.run_motion(segments, limits)?;
                    let _ = done.send(end);
                }
                Some(Job::Recover(done)) => {
                    let outcome = self.robot.automatic_error_recovery();
                    let _ = done.send(outcome.map_err(|e| e.to_string()));
                }
            }
        }
    }

    /// One motion through the Cartesian velocity interface. A network
    /// error is the link's end; any other error is the motion's.
    fn run_motion(
        &mut self,
        segments: Vec<Segment>,
        limits: Limits,
    ) -> Result<MotionEnd, FrankaError> {
        let mut motion = Motion::new(segments, limits);
        self.stamp.tare();
        let (stamp, readings, halt) = (&mut self.stamp, &self.readings, &self.halt);
        let result = self.robot.control_cartesian_velocities(
            |state, dt| {
                let reading = stamp.reading(state);
                let sensed = Sensed {
                    position_m: stamp.board_position(state),
                    force_z_n: stamp.force_z(state),
                    dt_s: dt.as_secs_f64(),
                };
                let _ = readings.send(reading);
                if halt.load(Ordering::SeqCst) {
                    motion.halt(Halt::Asked);
                }
                let command = motion.step(&sensed);
                let [vx, vy, vz] = command.velocity_m_s;
                let out = CartesianVelocities::new([vx, vy, vz, 0.0, 0.0, 0.0]);
                if command.finished {
                    franka::motion_finished(out)
                } else {
                    out
                }
            },
            ControllerMode::CartesianImpedance,
            true,
            franka::DEFAULT_CUTOFF_FREQUENCY,
        );
        match result {
            Ok(()) => Ok(match motion.halted() {
                None => MotionEnd::Done,
                Some(halt) => MotionEnd::Halted(halt.clone()),
            }),
            Err(e @ FrankaError::Network(_)) => Err(e),
            Err(e) => Ok(MotionEnd::Robot(e.to_string())),
        }
    }
}

/// Turns robot states into stamped [`ArmState`]s.
struct Stamper {
    frame: Frame,
    clock: FrameClock,
    /// The force estimate's zero, subtracted from every published wrench.
    tare: [f64; 6],
    /// The latest raw wrench estimates, for the next tare.
    recent: std::collections::VecDeque<[f64; 6]>,
}

impl Stamper {
    fn new(frame: Frame) -> Self {
        Self {
            frame,
            clock: FrameClock::tracking(ROBOT_RATE_HZ, CLOCK_TRACKING),
            tare: [0.0; 6],
            recent: std::collections::VecDeque::with_capacity(TARE_STATES + 1),
        }
    }

    /// Zeroes the force estimate on the mean of the latest states: the arm
    /// is still and touches nothing before a motion starts.
    fn tare(&mut self) {
        if self.recent.is_empty() {
            return;
        }
        let n = self.recent.len() as f64;
        self.tare = [0, 1, 2, 3, 4, 5].map(|i| self.recent.iter().map(|w| w[i]).sum::<f64>() / n);
    }

    fn board_position(&self, state: &RobotState) -> [f64; 3] {
        let t = &state.O_T_EE;
        [t[12], t[13], t[14] - self.frame.board_z_m]
    }

    /// The reaction on the hand, before the tare.
    fn reaction(&self, state: &RobotState) -> [f64; 6] {
        state.O_F_ext_hat_K.map(|f| self.frame.wrench_sign * f)
    }

    fn force_z(&self, state: &RobotState) -> f64 {
        self.reaction(state)[2] - self.tare[2]
    }

    fn reading(&mut self, state: &RobotState) -> Reading {
        let robot_ms = state.time.as_millis();
        self.clock.observe(robot_ms, pwf_protocol::time::now_ns());
        let t_ns = self.clock.time_of(robot_ms).expect("observed just now");
        if self.recent.len() == TARE_STATES {
            self.recent.pop_front();
        }
        self.recent.push_back(self.reaction(state));
        let gripper = self
            .frame
            .gripper
            .as_ref()
            .map(|g| *g.lock().expect("the gripper reading is never poisoned"))
            .unwrap_or_default();
        let reaction = self.reaction(state);
        let wrench = [0, 1, 2, 3, 4, 5].map(|i| reaction[i] - self.tare[i]);
        let state = ArmState {
            joint_position_rad: state.q,
            joint_velocity_rad_s: state.dq,
            joint_torque_nm: state.tau_J,
            ee_position_m: self.board_position(state),
            ee_orientation_xyzw: orientation_xyzw(&state.O_T_EE),
            wrench,
            gripper_width_m: gripper.width_m,
            gripper_force_n: gripper.force_n,
        };
        Reading::State {
            t_ns,
            robot_ms,
            state: Box::new(state),
        }
    }
}

/// The rotation of a column-major homogeneous transform, as a unit
/// quaternion (x, y, z, w).
fn orientation_xyzw(t: &[f64; 16]) -> [f64; 4] {
    let rotation = nalgebra::Matrix3::new(t[0], t[4], t[8], t[1], t[5], t[9], t[2], t[6], t[10]);
    let q = nalgebra::UnitQuaternion::from_matrix(&rotation);
    [q.i, q.j, q.k, q.w]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hand_pointing_down_is_a_half_turn_about_x() {
        // Column-major: x stays, y and z flip (the Franka's home pose).
        let t = [
            1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.3, 0.0, 0.5, 1.0,
        ];
        let [x, y, z, w] = orientation_xyzw(&t);
        assert!((x.abs() - 1.0).abs() < 1e-9 && y.abs() < 1e-9 && z.abs() < 1e-9 && w.abs() < 1e-9);
    }
}
