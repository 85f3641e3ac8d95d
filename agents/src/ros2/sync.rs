//! An arm stream's topics, aligned by capture time.
//!
//! Each topic of an arm stream arrives on its own, and in no fixed order
//! with the others: a state's wrench may come before or after its joints.
//! So a state is not assembled in arrival order. For each message of the
//! driving topic, at capture time `t`, it takes of every other topic the
//! latest message captured at or before `t`, and waits for it: a state goes
//! out once every other topic has been heard at `t` or later, or once the
//! driving topic is [`PATIENCE_NS`] past `t` (a topic that went quiet, or
//! publishes only on change, holds the state back no longer than that).

use std::collections::VecDeque;

use pwf_protocol::messages::ArmState;

use super::convert::{ArmAssembly, ArmMessage};
use super::mapping::ArmPart;

/// How far the driving topic may run ahead of another topic before a
/// state goes out with that topic's latest: 100 ms of capture time.
pub const PATIENCE_NS: i64 = 100_000_000;

/// What became of one message of the driving topic.
#[derive(Debug, PartialEq)]
pub enum Outcome {
    /// The state at capture time `t_ns`.
    State(i64, Box<ArmState>),
    /// Another topic had given nothing at or before it yet.
    HeldBack,
    /// Topic `part`'s message could not be used, for the reason.
    Unusable {
        /// Index of the topic in the stream.
        part: usize,
        /// Why.
        why: String,
    },
}

/// The alignment of one arm stream; `parts[0]` drives it.
pub struct ArmSync {
    parts: Vec<ArmPart>,
    /// Messages of each topic not yet superseded, in capture order.
    queues: Vec<VecDeque<(i64, ArmMessage)>>,
    /// The newest capture time heard of each topic.
    newest: Vec<Option<i64>>,
    assembly: ArmAssembly,
}

impl ArmSync {
    /// The alignment of `parts`.
    pub fn new(parts: Vec<ArmPart>) -> Self {
        let n = parts.len();
        Self {
            parts,
            queues: (0..n).map(|_| VecDeque::new()).collect(),
            newest: vec![None; n],
            assembly: ArmAssembly::new(n),
        }
    }

    /// Takes topic `part`'s message captured at `t_ns`; what is now ready.
    pub fn push(&mut self, part: usize, t_ns: i64, message: ArmMessage) -> Vec<Outcome> {
        self.newest[part] = Some(self.newest[part].map_or(t_ns, |n| n.max(t_ns)));
        self.queues[part].push_back((t_ns, message));
        self.ready(false)
    }

    /// Everything still waiting, as it stands: the topics have ended.
    pub fn finish(&mut self) -> Vec<Outcome> {
        self.ready(true)
    }

    fn ready(&mut self, finishing: bool) -> Vec<Outcome> {
        let mut out = Vec::new();
        while let Some(&(t, _)) = self.queues[0].front() {
            let driving_newest = self.newest[0].unwrap_or(t);
            let heard_all = (1..self.parts.len()).all(|k| self.newest[k].is_some_and(|n| n >= t));
            if !(finishing || heard_all || driving_newest - t >= PATIENCE_NS) {
                break;
            }
            let (_, driving) = self.queues[0].pop_front().expect("a front");
            out.push(self.assemble(t, driving));
        }
        out
    }

    /// The state at `t`: each other topic's latest at or before it, then
    /// the driving message.
    fn assemble(&mut self, t: i64, driving: ArmMessage) -> Outcome {
        for k in 1..self.parts.len() {
            let queue = &mut self.queues[k];
            while queue.len() >= 2 && queue[1].0 <= t {
                queue.pop_front();
            }
            if let Some((at, message)) = queue.front() {
                if *at <= t {
                    if let Err(why) = self.assembly.apply(k, &self.parts[k], message) {
                        queue.pop_front();
                        return Outcome::Unusable { part: k, why };
                    }
                }
            }
        }
        if let Err(why) = self.assembly.apply(0, &self.parts[0], &driving) {
            return Outcome::Unusable { part: 0, why };
        }
        if self.assembly.complete() {
            Outcome::State(t, Box::new(self.assembly.state().clone()))
        } else {
            Outcome::HeldBack
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::mapping::{ArmField, JointArray};
    use pwf_ros2::msg::{Header, JointState, Vector3, Wrench, WrenchStamped};

    fn parts() -> Vec<ArmPart> {
        vec![
            ArmPart::Joints {
                names: vec![],
                fields: vec![(ArmField::JointPosition, JointArray::Position, false)],
            },
            ArmPart::Wrench { sign: 1.0 },
        ]
    }

    fn joints(i: i64) -> ArmMessage {
        ArmMessage::Joints(JointState {
            header: Header::default(),
            position: vec![i as f64; 7],
            ..JointState::default()
        })
    }

    fn wrench(i: i64) -> ArmMessage {
        ArmMessage::Wrench(WrenchStamped {
            header: Header::default(),
            wrench: Wrench {
                force: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: i as f64,
                },
                torque: Vector3::default(),
            },
        })
    }

    fn states(outcomes: Vec<Outcome>) -> Vec<(i64, f64, f64)> {
        outcomes
            .into_iter()
            .map(|o| match o {
                Outcome::State(t, s) => (t, s.joint_position_rad[0], s.wrench[2]),
                other => panic!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn each_state_takes_the_others_at_its_own_time_whatever_the_arrival_order() {
        let mut sync = ArmSync::new(parts());
        // The wrench runs ahead: its 2 arrives before the joints' 1.
        assert!(sync.push(1, 0, wrench(0)).is_empty());
        assert!(sync.push(1, 1, wrench(1)).is_empty());
        assert!(sync.push(1, 2, wrench(2)).is_empty());
        assert_eq!(states(sync.push(0, 0, joints(0))), [(0, 0.0, 0.0)]);
        assert_eq!(states(sync.push(0, 1, joints(1))), [(1, 1.0, 1.0)]);
        // The joints run ahead: 3 waits for a wrench at 3 or later.
        assert!(sync.push(0, 3, joints(3)).is_empty());
        assert_eq!(states(sync.push(1, 3, wrench(3))), [(3, 3.0, 3.0)]);
    }

    #[test]
    fn a_quiet_topic_holds_states_back_no_longer_than_the_patience() {
        let mut sync = ArmSync::new(parts());
        assert!(sync.push(1, 0, wrench(7)).is_empty());
        assert!(sync.push(0, 10, joints(1)).is_empty());
        let late = sync.push(0, 10 + PATIENCE_NS, joints(2));
        assert_eq!(states(late), [(10, 1.0, 7.0)]);
        assert_eq!(states(sync.finish()), [(10 + PATIENCE_NS, 2.0, 7.0)]);
    }

    #[test]
    fn a_state_before_any_of_a_topic_is_held_back() {
        let mut sync = ArmSync::new(parts());
        assert!(sync.push(0, 5, joints(1)).is_empty());
        assert_eq!(sync.push(1, 6, wrench(1)), vec![Outcome::HeldBack]);
    }
}
