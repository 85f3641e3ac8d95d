//! Goals: commands to move that are safe to ask twice.
//!
//! A skill or a capture carries a goal id, unique to its commander. An
//! agent that takes goals keeps them in [`Goals`], and the runtime answers
//! from it: a goal asked again (its answer lost on the way) gets the answer
//! of its first execution and is never carried out twice; `Result` is
//! answered from the book; after an emergency `Stop` no goal is taken until
//! `Resume`. The agent records each goal's end as it comes ([`Goals::finish`]).

use std::collections::{HashMap, VecDeque};

use pwf_protocol::messages::{GoalState, GoalStatus};

/// Goals remembered per agent: far more than a protocol has in flight, so
/// that a late duplicate always finds its first answer.
pub const REMEMBERED_GOALS: usize = 4096;

/// The goals an agent has been given, and how each stands.
#[derive(Debug, Default)]
pub struct Goals {
    book: HashMap<String, GoalStatus>,
    /// Ids in the order first seen: the oldest are forgotten first.
    order: VecDeque<String>,
    stopped: bool,
}

impl Goals {
    /// How goal `goal` stands, if it was ever given.
    pub fn get(&self, goal: &str) -> Option<&GoalStatus> {
        self.book.get(goal)
    }

    /// Records `status`: the answer to a goal's first asking, or a change.
    /// A goal over already keeps its ending: an agent may book a quick
    /// goal's end before the runtime books the answer that took it.
    pub fn record(&mut self, status: GoalStatus) {
        match self.book.get(&status.goal) {
            Some(entry) if entry.state.is_over() => return,
            Some(_) => {}
            None => {
                self.order.push_back(status.goal.clone());
                if self.order.len() > REMEMBERED_GOALS {
                    if let Some(oldest) = self.order.pop_front() {
                        self.book.remove(&oldest);
                    }
                }
            }
        }
        self.book.insert(status.goal.clone(), status);
    }

    /// Marks running goal `goal` over in `state` at `end_ns`; a goal over
    /// already keeps its first ending.
    pub fn finish(&mut self, goal: &str, state: GoalState, end_ns: Option<i64>) {
        self.end(GoalStatus::over(goal, state, end_ns));
    }

    /// Records `status`, a running goal's end with its detail (why it
    /// failed); a goal over already keeps its first ending.
    pub fn end(&mut self, status: GoalStatus) {
        if let Some(entry) = self.book.get_mut(&status.goal) {
            if !entry.state.is_over() {
                *entry = status;
            }
        }
    }

    /// Whether an emergency stop holds: no goal is taken.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Latches the emergency stop, or releases it.
    pub(crate) fn set_stopped(&mut self, stopped: bool) {
        self.stopped = stopped;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_goal_ends_once_and_the_oldest_are_forgotten_first() {
        let mut goals = Goals::default();
        goals.record(GoalStatus::running("g0", Some(5)));
        goals.finish("g0", GoalState::Cancelled, Some(3));
        goals.finish("g0", GoalState::Succeeded, Some(5));
        assert_eq!(goals.get("g0").unwrap().state, GoalState::Cancelled);
        assert_eq!(goals.get("g0").unwrap().end_ns, Some(3));
        // The answer that took it, booked after its end, does not undo it.
        goals.record(GoalStatus::running("g0", Some(9)));
        assert_eq!(goals.get("g0").unwrap().state, GoalState::Cancelled);
        for n in 1..=REMEMBERED_GOALS {
            goals.record(GoalStatus::running(&format!("g{n}"), None));
        }
        assert!(goals.get("g0").is_none() && goals.get("g1").is_some());
        let running = (1..=REMEMBERED_GOALS)
            .filter(|n| {
                goals
                    .get(&format!("g{n}"))
                    .is_some_and(|s| !s.state.is_over())
            })
            .count();
        assert_eq!(running, REMEMBERED_GOALS);
    }
}
