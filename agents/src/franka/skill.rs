//! The playing skills as a real arm carries them out: steps of motion and
//! gripper commands, each motion driven tick by tick from the measured
//! state (position, reaction force), never from a plan of times.
//!
//! A [`Skill`] is a list of [`Step`]s built from the arm's [`Site`] (where
//! the food lies, in the board frame: z = 0 on the board). The robot thread
//! runs the arm's segments through [`Motion`], which turns each control
//! tick's [`Sensed`] state into a Cartesian velocity: toward a target, or
//! down until a force. Every motion stays inside [`Limits`]: its speed is
//! clamped, its acceleration ramped, a force past `max_force_n` or a
//! position outside the workspace box stops it, and so does its own
//! timeout. A halt (cancel, stop) decelerates it to rest at once.

use std::fmt;

use pwf_protocol::messages::Action;

// The protocol's thresholds, as the simulated world's arm uses them.
pub use crate::world::plan::{GRASP_FORCE_N, PUSH_FORCE_N, RELEASE_HEIGHT_M};

/// The reaction that counts as touching the food, N: the push slows down
/// to its pressing speed there.
pub const CONTACT_FORCE_N: f64 = 0.5;
/// Acceleration of every velocity change, m/s²: smooth for the robot, and
/// a stop from the fastest move (0.1 m/s) takes 50 ms.
pub const ACCELERATION_M_S2: f64 = 2.0;
/// A move has arrived within this distance of its target, m.
pub const ARRIVED_M: f64 = 0.0005;
/// How hard a press catches up with its descending reference, m/s per m
/// behind: a hand held back by the food is commanded faster, so the force
/// keeps rising under a controller whose force follows the commanded
/// speed (a simulator's) as well as under one that integrates it (the
/// robot's).
pub const PRESS_GAIN_PER_S: f64 = 5.0;

/// Where the skills act, in the board frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    /// Where the food lies on the board, m.
    pub food_xy_m: [f64; 2],
    /// Height of the home pose above the board, m.
    pub home_height_m: f64,
    /// Height above the board from which the push slows to find the food:
    /// above the tallest item, m.
    pub approach_height_m: f64,
    /// Height the fingertips grasp at, m.
    pub grasp_height_m: f64,
    /// Finger opening before a grasp and after a release, m.
    pub open_width_m: f64,
    /// Whether the arm has a gripper: its push presses with the fingers
    /// closed, as the paper's does.
    pub gripper: bool,
}

impl Site {
    fn above_food(&self, z_m: f64) -> [f64; 3] {
        [self.food_xy_m[0], self.food_xy_m[1], z_m]
    }
}

/// The safety envelope of every motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Fastest commanded speed, m/s.
    pub max_speed_m_s: f64,
    /// A reaction past this stops the motion, N.
    pub max_force_n: f64,
    /// The box the hand may move in (board frame), m: min corner.
    pub box_min_m: [f64; 3],
    /// Max corner, m.
    pub box_max_m: [f64; 3],
    /// Longest any one motion may take, s.
    pub motion_timeout_s: f64,
}

impl Limits {
    fn inside(&self, p: [f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.box_min_m[i] && p[i] <= self.box_max_m[i])
    }
}

/// One arm motion, run by [`Motion`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// A straight line to `target_m` at up to `speed_m_s`.
    MoveTo {
        /// Where the hand goes (board frame), m.
        target_m: [f64; 3],
        /// Cruise speed, m/s.
        speed_m_s: f64,
    },
    /// Straight down at `speed_m_s` until the reaction reaches `force_n`.
    PressUntil {
        /// The force that ends the press, N.
        force_n: f64,
        /// Descent speed, m/s.
        speed_m_s: f64,
    },
    /// Still for a while (the press holds its force).
    Hold {
        /// How long, s.
        seconds: f64,
    },
}

/// One command of the gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GripperCommand {
    /// Open or close to a width, m.
    MoveTo(f64),
    /// Close on the food with a force, N.
    Grasp(f64),
}

/// One step of a skill.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Arm motion.
    Arm(Segment),
    /// Gripper command (the arm holds still meanwhile).
    Gripper(GripperCommand),
}

/// A skill: its steps, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Skill {
    /// Which action of the protocol it is.
    pub action: Action,
    /// What it does.
    pub steps: Vec<Step>,
}

const FAST_M_S: f64 = 0.1;
const APPROACH_M_S: f64 = 0.01;
const PRESS_M_S: f64 = 0.005;
const PRESS_HOLD_S: f64 = 0.25;
/// How long a grasp holds before the skill ends: the hand's grasp shows in
/// the arm's states only once the gripper poller has read it, so a skill
/// that ended as the grasp command returned could end before any state
/// carried its force (seen under load: `w_g` missing, peak 0 N).
const GRASP_HOLD_S: f64 = 0.25;
const DROP_S: f64 = 0.5;

impl Skill {
    /// The skill of `action` at `site`, or why the arm does not do it.
    pub fn of(action: Action, site: &Site) -> Result<Self, String> {
        let home = site.above_food(site.home_height_m);
        let fast = |target_m| {
            Step::Arm(Segment::MoveTo {
                target_m,
                speed_m_s: FAST_M_S,
            })
        };
        let steps = match action {
            Action::Push => [
                site.gripper
                    .then_some(Step::Gripper(GripperCommand::MoveTo(0.0))),
                Some(fast(home)),
                Some(fast(site.above_food(site.approach_height_m))),
            ]
            .into_iter()
            .flatten()
            .chain([
                Step::Arm(Segment::PressUntil {
                    force_n: CONTACT_FORCE_N,
                    speed_m_s: APPROACH_M_S,
                }),
                Step::Arm(Segment::PressUntil {
                    force_n: PUSH_FORCE_N,
                    speed_m_s: PRESS_M_S,
                }),
                Step::Arm(Segment::Hold {
                    seconds: PRESS_HOLD_S,
                }),
                fast(home),
            ])
            .collect(),
            Action::Reset => vec![fast(home)],
            Action::Grasp => vec![
                fast(home),
                Step::Gripper(GripperCommand::MoveTo(site.open_width_m)),
                fast(site.above_food(site.grasp_height_m)),
                Step::Gripper(GripperCommand::Grasp(GRASP_FORCE_N)),
                Step::Arm(Segment::Hold {
                    seconds: GRASP_HOLD_S,
                }),
            ],
            Action::Release => vec![
                fast(site.above_food(RELEASE_HEIGHT_M)),
                Step::Gripper(GripperCommand::MoveTo(site.open_width_m)),
                Step::Arm(Segment::Hold { seconds: DROP_S }),
                fast(home),
            ],
            other => return Err(format!("the Franka arm does not {other:?}")),
        };
        Ok(Self { action, steps })
    }

    /// Refuses a skill whose targets lie outside the workspace box, before
    /// anything moves.
    pub fn check(&self, limits: &Limits) -> Result<(), String> {
        for step in &self.steps {
            if let Step::Arm(Segment::MoveTo { target_m, .. }) = step {
                if !limits.inside(*target_m) {
                    return Err(format!(
                        "{:?} would move to {} outside the workspace box {} – {}",
                        self.action,
                        Point(*target_m),
                        Point(limits.box_min_m),
                        Point(limits.box_max_m)
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A position, printed in mm.
struct Point([f64; 3]);

impl fmt::Display for Point {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [x, y, z] = self.0.map(|v| v * 1e3);
        write!(f, "({x:.0}, {y:.0}, {z:.0}) mm")
    }
}

/// What one control tick measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed {
    /// The hand's position (board frame), m.
    pub position_m: [f64; 3],
    /// Vertical reaction on the hand, N (the food pushing up is positive).
    pub force_z_n: f64,
    /// Time since the previous tick, s.
    pub dt_s: f64,
}

/// Why a motion ended before its segments did.
#[derive(Debug, Clone, PartialEq)]
pub enum Halt {
    /// Cancelled or stopped from outside.
    Asked,
    /// It would have left the safety envelope: why.
    Unsafe(String),
}

/// What [`Motion::step`] commands for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Hand velocity (base frame), m/s.
    pub velocity_m_s: [f64; 3],
    /// The motion is over: at rest, after its last segment or a halt.
    pub finished: bool,
}

/// A run of arm segments, tick by tick.
#[derive(Debug)]
pub struct Motion {
    segments: Vec<Segment>,
    limits: Limits,
    current: usize,
    /// Seconds into the current segment.
    elapsed_s: f64,
    /// Seconds into the whole motion.
    total_s: f64,
    velocity: [f64; 3],
    /// Where a press's hand should be by now, m: descending from where the
    /// press began at its speed.
    press_reference_z_m: Option<f64>,
    /// A press has reached its force: it only comes to rest now.
    press_reached: bool,
    /// Set once the motion must come to rest.
    halt: Option<Halt>,
}

impl Motion {
    /// A motion through `segments`, inside `limits`.
    pub fn new(segments: Vec<Segment>, limits: Limits) -> Self {
        Self {
            segments,
            limits,
            current: 0,
            elapsed_s: 0.0,
            total_s: 0.0,
            velocity: [0.0; 3],
            press_reference_z_m: None,
            press_reached: false,
            halt: None,
        }
    }

    /// Brings the motion to rest now; the first reason given is kept.
    pub fn halt(&mut self, why: Halt) {
        self.halt.get_or_insert(why);
    }

    /// Why the motion was halted, if it was.
    pub fn halted(&self) -> Option<&Halt> {
        self.halt.as_ref()
    }

    /// The command for the tick that measured `sensed`.
    pub fn step(&mut self, sensed: &Sensed) -> Command {
        let dt = sensed.dt_s.max(0.0);
        self.elapsed_s += dt;
        self.total_s += dt;
        if self.halt.is_none() {
            if let Some(why) = self.unsafe_now(sensed) {
                self.halt(Halt::Unsafe(why));
            }
        }
        let wanted = if self.halt.is_some() {
            [0.0; 3]
        } else {
            self.wanted(sensed)
        };
        let max_change = ACCELERATION_M_S2 * dt;
        for (v, w) in self.velocity.iter_mut().zip(wanted) {
            *v += (w - *v).clamp(-max_change, max_change);
        }
        let at_rest = self.velocity.iter().all(|v| *v == 0.0);
        Command {
            velocity_m_s: self.velocity,
            finished: at_rest && (self.halt.is_some() || self.current >= self.segments.len()),
        }
    }

    /// Why the motion cannot go on, if it cannot.
    fn unsafe_now(&self, sensed: &Sensed) -> Option<String> {
        let limits = &self.limits;
        if sensed.force_z_n.abs() > limits.max_force_n {
            return Some(format!(
                "a reaction of {:.1} N passed the {:.0} N limit",
                sensed.force_z_n, limits.max_force_n
            ));
        }
        if !limits.inside(sensed.position_m) {
            return Some(format!(
                "the hand reached {}, the edge of the workspace box",
                Point(sensed.position_m)
            ));
        }
        if self.total_s > limits.motion_timeout_s {
            return Some(format!(
                "the motion took more than its {:.0} s timeout",
                limits.motion_timeout_s
            ));
        }
        None
    }

    /// The velocity the current segment asks for, moving on to the next
    /// segment once it is done.
    fn wanted(&mut self, sensed: &Sensed) -> [f64; 3] {
        while let Some(segment) = self.segments.get(self.current).copied() {
            if let Some(velocity) = self.segment_velocity(segment, sensed) {
                return velocity
                    .map(|v| v.clamp(-self.limits.max_speed_m_s, self.limits.max_speed_m_s));
            }
            self.current += 1;
            self.elapsed_s = 0.0;
            self.press_reference_z_m = None;
            self.press_reached = false;
        }
        [0.0; 3]
    }

    /// `segment`'s velocity now, or `None` once it is done.
    fn segment_velocity(&mut self, segment: Segment, sensed: &Sensed) -> Option<[f64; 3]> {
        let moving = self.velocity.iter().any(|v| v.abs() > 1e-4);
        match segment {
            Segment::MoveTo {
                target_m,
                speed_m_s,
            } => {
                let error: Vec<f64> = (0..3).map(|i| target_m[i] - sensed.position_m[i]).collect();
                let distance = error.iter().map(|e| e * e).sum::<f64>().sqrt();
                if distance < ARRIVED_M {
                    // Arrived: come to rest here (a steady load may hold
                    // the hand a fraction of a millimetre off).
                    return moving.then_some([0.0; 3]);
                }
                // Fast enough to stop on the target at the ramp's rate.
                let speed = speed_m_s
                    .min((2.0 * ACCELERATION_M_S2 * distance).sqrt())
                    .min(distance * 20.0);
                Some([0, 1, 2].map(|i| error[i] / distance.max(1e-9) * speed))
            }
            Segment::PressUntil { force_n, speed_m_s } => {
                self.press_reached |= sensed.force_z_n >= force_n;
                if self.press_reached {
                    // Reached: rest here before the next segment.
                    return moving.then_some([0.0; 3]);
                }
                let z = sensed.position_m[2];
                let reference = self.press_reference_z_m.get_or_insert(z);
                *reference -= speed_m_s * sensed.dt_s;
                let behind_m = z - *reference;
                Some([
                    0.0,
                    0.0,
                    -(speed_m_s + PRESS_GAIN_PER_S * behind_m).max(0.0),
                ])
            }
            Segment::Hold { seconds } => (self.elapsed_s < seconds || moving).then_some([0.0; 3]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.001;

    fn site() -> Site {
        Site {
            food_xy_m: [0.5, 0.0],
            home_height_m: 0.2,
            approach_height_m: 0.06,
            grasp_height_m: 0.01,
            open_width_m: 0.08,
            gripper: true,
        }
    }

    fn limits() -> Limits {
        Limits {
            max_speed_m_s: 0.1,
            max_force_n: 40.0,
            box_min_m: [0.3, -0.2, 0.0],
            box_max_m: [0.7, 0.2, 0.4],
            motion_timeout_s: 30.0,
        }
    }

    /// Runs `motion` against a point hand over a spring of `stiffness` N/m
    /// whose top is at `top_m`, until it finishes; returns the positions
    /// and forces it went through, and how it ended.
    fn run(
        mut motion: Motion,
        start: [f64; 3],
        top_m: f64,
        stiffness: f64,
    ) -> (Vec<([f64; 3], f64)>, Option<Halt>) {
        let mut p = start;
        let mut trace = Vec::new();
        for _ in 0..200_000 {
            let force = (top_m - p[2]).max(0.0) * stiffness;
            trace.push((p, force));
            let command = motion.step(&Sensed {
                position_m: p,
                force_z_n: force,
                dt_s: DT,
            });
            if command.finished {
                return (trace, motion.halted().cloned());
            }
            for (x, v) in p.iter_mut().zip(command.velocity_m_s) {
                *x += v * DT;
            }
        }
        panic!("the motion never finished");
    }

    fn arm_segments(skill: &Skill) -> Vec<Segment> {
        skill
            .steps
            .iter()
            .filter_map(|s| match s {
                Step::Arm(segment) => Some(*segment),
                Step::Gripper(_) => None,
            })
            .collect()
    }

    #[test]
    fn a_push_stops_at_10_newtons_deeper_in_soft_food_than_hard() {
        let push = Skill::of(Action::Push, &site()).unwrap();
        let depth_at_10_n = |stiffness: f64| {
            let motion = Motion::new(arm_segments(&push), limits());
            let (trace, halt) = run(motion, [0.5, 0.0, 0.2], 0.03, stiffness);
            assert_eq!(halt, None);
            let peak = trace.iter().map(|t| t.1).fold(0.0, f64::max);
            assert!(
                (PUSH_FORCE_N..PUSH_FORCE_N * 1.05).contains(&peak),
                "peak {peak}"
            );
            let first = trace.iter().find(|t| t.1 >= PUSH_FORCE_N).unwrap();
            let last = trace.last().unwrap().0;
            assert!((last[2] - 0.2).abs() < 0.001, "back home: {last:?}");
            0.03 - first.0[2]
        };
        let soft = depth_at_10_n(500.0);
        let hard = depth_at_10_n(20_000.0);
        assert!((soft - 0.02).abs() < 0.0005, "{soft}");
        assert!(hard < 0.001, "{hard}");
    }

    #[test]
    fn the_box_the_force_limit_and_the_timeout_each_stop_a_press() {
        let press = vec![Segment::PressUntil {
            force_n: PUSH_FORCE_N,
            speed_m_s: 0.01,
        }];
        // Nothing under the hand: the box's floor stops it.
        let (trace, halt) = run(
            Motion::new(press.clone(), limits()),
            [0.5, 0.0, 0.05],
            -1.0,
            0.0,
        );
        assert!(
            matches!(halt, Some(Halt::Unsafe(ref why)) if why.contains("workspace box")),
            "{halt:?}"
        );
        let lowest = trace.iter().map(|t| t.0[2]).fold(1.0, f64::min);
        assert!(lowest > -0.0001, "{lowest}");
        // A pushing target beyond the force limit.
        let strong = vec![Segment::PressUntil {
            force_n: 100.0,
            speed_m_s: 0.01,
        }];
        let (trace, halt) = run(
            Motion::new(strong, limits()),
            [0.5, 0.0, 0.05],
            0.04,
            20_000.0,
        );
        assert!(
            matches!(halt, Some(Halt::Unsafe(ref why)) if why.contains("40 N limit")),
            "{halt:?}"
        );
        let peak = trace.iter().map(|t| t.1).fold(0.0, f64::max);
        assert!(peak < 45.0, "{peak}");
        // Too slow for the timeout.
        let quick = Limits {
            motion_timeout_s: 1.0,
            ..limits()
        };
        let (trace, halt) = run(Motion::new(press, quick), [0.5, 0.0, 0.3], -1.0, 0.0);
        assert!(
            matches!(halt, Some(Halt::Unsafe(ref why)) if why.contains("timeout")),
            "{halt:?}"
        );
        assert!((trace.len() as f64 * DT) < 1.1);
    }

    #[test]
    fn a_press_held_back_by_a_controller_whose_force_follows_speed_still_reaches_its_force() {
        // The simulator's Cartesian velocity control: blocked on a rigid
        // top, the hand pushes with 700 N per m/s commanded, so a constant
        // 5 mm/s would stall at 3.5 N.
        let mut motion = Motion::new(
            vec![Segment::PressUntil {
                force_n: PUSH_FORCE_N,
                speed_m_s: 0.005,
            }],
            limits(),
        );
        let (mut force, mut peak, mut ticks) = (0.0, 0.0f64, 0);
        while !motion
            .step(&Sensed {
                position_m: [0.5, 0.0, 0.03],
                force_z_n: force,
                dt_s: DT,
            })
            .finished
        {
            force = 700.0 * -motion.velocity[2];
            peak = peak.max(force);
            ticks += 1;
            assert!(ticks < 5_000, "stalled at {force} N");
        }
        assert_eq!(motion.halted(), None);
        assert!(
            (PUSH_FORCE_N..PUSH_FORCE_N * 1.05).contains(&peak),
            "{peak}"
        );
    }

    #[test]
    fn a_halt_brings_the_hand_to_rest_within_the_ramp() {
        let mut motion = Motion::new(
            vec![Segment::MoveTo {
                target_m: [0.5, 0.0, 0.05],
                speed_m_s: 0.1,
            }],
            limits(),
        );
        let mut p = [0.5, 0.0, 0.3];
        for tick in 0.. {
            if tick == 500 {
                motion.halt(Halt::Asked);
            }
            let command = motion.step(&Sensed {
                position_m: p,
                force_z_n: 0.0,
                dt_s: DT,
            });
            if command.finished {
                assert!(tick < 500 + 60, "{tick}");
                break;
            }
            p[2] += command.velocity_m_s[2] * DT;
        }
        assert_eq!(motion.halted(), Some(&Halt::Asked));
        assert!(p[2] > 0.2, "{p:?}");
    }

    #[test]
    fn a_skill_outside_the_box_is_refused_before_it_moves() {
        let far = Site {
            food_xy_m: [0.9, 0.0],
            ..site()
        };
        let why = Skill::of(Action::Grasp, &far)
            .unwrap()
            .check(&limits())
            .unwrap_err();
        assert!(why.contains("outside the workspace box"), "{why}");
        assert!(Skill::of(Action::Grasp, &site())
            .unwrap()
            .check(&limits())
            .is_ok());
        assert!(Skill::of(Action::Cut, &site()).is_err());
    }
}
