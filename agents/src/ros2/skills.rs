//! The playing protocol on a ROS 2 arm: pwf's skill goals carried out by
//! the robot's side of the `pwf_msgs` interface ([`pwf_ros2::pwf_msgs`]).
//!
//! A skill the conductor asks on `@cmd` becomes a call of
//! `<namespace>/skill` with its goal id; the robot answers at once whether
//! it took it, and `<namespace>/skill_status` says how it goes on, which
//! keeps the agent's goal book (`Result`) current. `Cancel`, `Stop` and
//! `Resume` are calls of `<namespace>/control`; the robot answers them
//! once the arm is at rest. A call whose answer is lost is made again with
//! the same goal id, which the robot answers as at first: pwf's goals are
//! safe to ask twice on both sides of the bridge.

use std::time::{Duration, Instant};

use pwf_agent::{BoxError, Goals, OnCommand};
use pwf_protocol::messages::{Action, Command, CommandReply, GoalState, GoalStatus};
use pwf_ros2::pwf_msgs::{
    Control, ControlRequest, Skill, SkillRequest, SkillResponse, SkillStatus,
};
use tokio::sync::mpsc;

use super::service::ServiceClient;
use super::topic::Topic;

/// How long one call of the skill service may take to be answered; it is
/// made again, with the same goal id, up to [`SKILL_CALLS`] times.
const SKILL_ANSWER: Duration = Duration::from_millis(500);
/// How many times a skill is asked before the goal fails.
const SKILL_CALLS: u32 = 3;
/// How long a `Cancel` waits for the arm to be at rest and the goal over.
const CANCEL_WAIT: Duration = Duration::from_secs(1);
/// How long a `Stop` waits for the robot: within pwf's stop answer time.
const STOP_WAIT: Duration = Duration::from_millis(200);
/// How long a `Resume` waits for the robot.
const RESUME_WAIT: Duration = Duration::from_secs(2);

/// A ROS 2 arm's skills, served on the agent's `@cmd`.
pub struct RosArm {
    skill: ServiceClient<Skill>,
    control: ServiceClient<Control>,
    goals: Goals,
    statuses: mpsc::UnboundedReceiver<GoalStatus>,
}

impl RosArm {
    /// Drives the arm through `skill` and `control`, keeping its goals from
    /// the statuses of `status`; the task that reads them is spawned here.
    pub fn new(
        skill: ServiceClient<Skill>,
        control: ServiceClient<Control>,
        mut status: Topic<SkillStatus>,
    ) -> Self {
        let (tx, statuses) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            while let Some(received) = status.next().await {
                match goal_status(&received.message) {
                    Ok(goal) => {
                        if tx.send(goal).is_err() {
                            return;
                        }
                    }
                    Err(why) => status.unusable(why),
                }
            }
        });
        Self {
            skill,
            control,
            goals: Goals::default(),
            statuses,
        }
    }

    /// Takes in every status the robot has sent.
    fn drain(&mut self) {
        while let Ok(status) = self.statuses.try_recv() {
            self.goals.end(status);
        }
    }

    /// Waits up to `within` until goal `goal` is over in the book.
    async fn until_over(&mut self, goal: &str, within: Duration) -> Result<(), BoxError> {
        let deadline = Instant::now() + within;
        loop {
            self.drain();
            if self.goals.get(goal).is_none_or(|s| s.state.is_over()) {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match tokio::time::timeout(left, self.statuses.recv()).await {
                Ok(Some(status)) => self.goals.end(status),
                Ok(None) => return Err("the robot's status topic closed".into()),
                Err(_) => {
                    return Err(format!(
                        "the robot said nothing of goal {goal}'s end within {} ms",
                        within.as_millis()
                    )
                    .into())
                }
            }
        }
    }

    /// Calls the control service; an answer of not-ok is an error with the
    /// robot's words.
    async fn control(&mut self, command: u8, goal: &str, within: Duration) -> Result<(), BoxError> {
        let request = ControlRequest {
            command,
            goal_id: goal.to_owned(),
        };
        let response = self.control.call(&request, within).await?;
        if !response.ok {
            return Err(format!("the robot refused: {}", response.detail).into());
        }
        Ok(())
    }
}

/// A status of the robot's, as pwf's goal book holds it.
fn goal_status(status: &SkillStatus) -> Result<GoalStatus, String> {
    let state = match status.state {
        SkillStatus::RUNNING => GoalState::Running,
        SkillStatus::SUCCEEDED => GoalState::Succeeded,
        SkillStatus::CANCELLED => GoalState::Cancelled,
        SkillStatus::STOPPED => GoalState::Stopped,
        SkillStatus::FAILED => GoalState::Failed,
        other => {
            return Err(format!(
                "goal {}: state {other} is not one of SkillStatus's",
                status.goal_id
            ))
        }
    };
    let at = Some(status.stamp.to_ns()).filter(|t| *t != 0);
    Ok(GoalStatus {
        goal: status.goal_id.clone(),
        state,
        expected_end_ns: None,
        end_ns: if state.is_over() { at } else { None },
        detail: Some(status.detail.clone()).filter(|d| !d.is_empty()),
    })
}

/// The skill's name in `pwf_msgs/srv/Skill`, for the skills a ROS arm takes.
fn skill_name(action: Action) -> Option<&'static str> {
    match action {
        Action::Push => Some("push"),
        Action::Reset => Some("reset"),
        Action::Grasp => Some("grasp"),
        Action::Release => Some("release"),
        Action::CaptureBefore | Action::Cut | Action::CaptureAfter => None,
    }
}

impl OnCommand for RosArm {
    async fn on_command(&mut self, command: Command) -> Result<CommandReply, BoxError> {
        let Command::Skill {
            action,
            trial,
            goal,
            ..
        } = command
        else {
            return Ok(CommandReply::refused(format!(
                "a ROS 2 arm does not take {command:?}"
            )));
        };
        let Some(skill) = skill_name(action) else {
            return Ok(CommandReply::refused(format!(
                "a ROS 2 arm takes push, reset, grasp and release, not {action:?}"
            )));
        };
        let request = SkillRequest {
            goal_id: goal.clone(),
            skill: skill.to_owned(),
            trial: trial.id,
        };
        let mut last_error = String::new();
        for _ in 0..SKILL_CALLS {
            match self.skill.call(&request, SKILL_ANSWER).await {
                Ok(SkillResponse { accepted: true, .. }) => {
                    // Booked now, so that the robot's statuses of it (a
                    // quick skill may already be over) find it.
                    let running = GoalStatus::running(&goal, None);
                    self.goals.record(running.clone());
                    return Ok(CommandReply::of_goal(running));
                }
                Ok(SkillResponse { detail, .. }) => {
                    return Ok(CommandReply::of_goal(GoalStatus::failed(
                        &goal,
                        format!("the robot refused {skill}: {detail}"),
                    )))
                }
                Err(why) => last_error = why,
            }
        }
        Ok(CommandReply::of_goal(GoalStatus::failed(
            &goal,
            format!("{} ({SKILL_CALLS} calls)", last_error),
        )))
    }

    fn goals(&mut self) -> Option<&mut Goals> {
        self.drain();
        Some(&mut self.goals)
    }

    async fn on_cancel(&mut self, goal: String) -> Result<(), BoxError> {
        self.control(ControlRequest::CANCEL, &goal, CANCEL_WAIT)
            .await?;
        self.until_over(&goal, CANCEL_WAIT).await
    }

    async fn on_stop(&mut self) -> Result<(), BoxError> {
        self.control(ControlRequest::STOP, "", STOP_WAIT).await
    }

    async fn on_resume(&mut self) -> Result<(), BoxError> {
        self.control(ControlRequest::RESUME, "", RESUME_WAIT).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_ros2::msg::Time;

    #[test]
    fn the_robots_statuses_become_goal_states_and_bad_ones_are_named() {
        let status = |state, sec| SkillStatus {
            stamp: Time { sec, nanosec: 5 },
            goal_id: "g1".into(),
            state,
            detail: String::new(),
        };
        let running = goal_status(&status(SkillStatus::RUNNING, 3)).unwrap();
        assert_eq!((running.state, running.end_ns), (GoalState::Running, None));
        let done = goal_status(&status(SkillStatus::SUCCEEDED, 3)).unwrap();
        assert_eq!(
            (done.state, done.end_ns),
            (GoalState::Succeeded, Some(3_000_000_005))
        );
        // An unset stamp is no time.
        let mut failed = status(SkillStatus::FAILED, 0);
        failed.stamp = Time::default();
        failed.detail = "reflex".into();
        let failed = goal_status(&failed).unwrap();
        assert_eq!(
            (failed.state, failed.end_ns, failed.detail.as_deref()),
            (GoalState::Failed, None, Some("reflex"))
        );
        let error = goal_status(&status(9, 1)).unwrap_err();
        assert!(error.contains("state 9"), "{error}");
        assert_eq!(skill_name(Action::Grasp), Some("grasp"));
        assert_eq!(skill_name(Action::Cut), None);
    }
}
