//! `pwf_msgs`: the interface by which pwf's playing protocol drives a ROS 2
//! arm (deploy/ros2/pwf_msgs holds its package for colcon).
//!
//! - service [`Skill`]: run one skill as a goal; the answer says at once
//!   whether it was taken;
//! - service [`Control`]: cancel a goal, stop every motion, resume;
//! - topic [`SkillStatus`]: how each goal stands, on every change.
//!
//! A service call on Zenoh is a query on the service's key (its type and
//! hash are the service's, not its request's) with the request's CDR, and
//! its reply carries the response's CDR.

use serde::{Deserialize, Serialize};

use crate::msg::{uses, RosMessage, Time};

/// A ROS 2 service type: its name and hash, and what it is asked and answers.
pub trait RosService {
    /// The ROS name, `pkg/srv/Name`.
    const TYPE: &'static str;
    /// The service's RIHS01 hash: of its request, response and event.
    const HASH: &'static str;
    /// What a call sends.
    type Request: RosMessage;
    /// What the server answers.
    type Response: RosMessage;
}

/// `pwf_msgs/srv/Skill`.
#[derive(Debug, Clone, Copy)]
pub struct Skill;

impl RosService for Skill {
    const TYPE: &'static str = "pwf_msgs/srv/Skill";
    const HASH: &'static str =
        "RIHS01_9b74d1879f08f861729ba4d9d94c20935308441d36d998795f90b6ba1ca382ab";
    type Request = SkillRequest;
    type Response = SkillResponse;
}

/// A skill asked as a goal: a goal asked again is answered as at first.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkillRequest {
    /// Unique to the commander.
    pub goal_id: String,
    /// `push`, `reset`, `grasp` or `release`.
    pub skill: String,
    /// The trial whose item is on the board.
    pub trial: String,
}

impl RosMessage for SkillRequest {
    const TYPE: &'static str = "pwf_msgs/srv/Skill_Request";
    const DEFINITION: &'static str = "string goal_id\nstring skill\nstring trial\n";
    const HASH: &'static str =
        "RIHS01_438d86aa686c798698d70c749b274e3eb830d3ccb7795d7d860a810b2639cd88";
}

/// Whether the robot took the goal.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkillResponse {
    /// The motion has begun.
    pub accepted: bool,
    /// Why not, or a note.
    pub detail: String,
}

impl RosMessage for SkillResponse {
    const TYPE: &'static str = "pwf_msgs/srv/Skill_Response";
    const DEFINITION: &'static str = "bool accepted\nstring detail\n";
    const HASH: &'static str =
        "RIHS01_1a965b40e269a525a3358719ad657c955b8b38393d3567b16ebb6dad47c6e41f";
}

/// `pwf_msgs/srv/Control`.
#[derive(Debug, Clone, Copy)]
pub struct Control;

impl RosService for Control {
    const TYPE: &'static str = "pwf_msgs/srv/Control";
    const HASH: &'static str =
        "RIHS01_c495f97b3aa1c477e9c5d8ca4a72079c2a0b5e93f02aea5bd160522b6ba4e84b";
    type Request = ControlRequest;
    type Response = ControlResponse;
}

/// A cancel, stop or resume.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControlRequest {
    /// [`ControlRequest::CANCEL`], [`ControlRequest::STOP`] or
    /// [`ControlRequest::RESUME`].
    pub command: u8,
    /// The goal a cancel stops; empty otherwise.
    pub goal_id: String,
}

impl ControlRequest {
    /// Stop goal `goal_id` where it is.
    pub const CANCEL: u8 = 1;
    /// Halt every motion now; refuse skills until resumed.
    pub const STOP: u8 = 2;
    /// Take skills again.
    pub const RESUME: u8 = 3;
}

impl RosMessage for ControlRequest {
    const TYPE: &'static str = "pwf_msgs/srv/Control_Request";
    const DEFINITION: &'static str =
        "uint8 CANCEL=1\nuint8 STOP=2\nuint8 RESUME=3\nuint8 command\nstring goal_id\n";
    const HASH: &'static str =
        "RIHS01_cb9a231f32a0cb2f5c161ef965e0cf24d65e6e33fe0614867ffdf00d2111a8c0";
}

/// Whether the control was carried out.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControlResponse {
    /// Carried out: the arm is at rest (cancel, stop) or ready (resume).
    pub ok: bool,
    /// Why not, or a note.
    pub detail: String,
}

impl RosMessage for ControlResponse {
    const TYPE: &'static str = "pwf_msgs/srv/Control_Response";
    const DEFINITION: &'static str = "bool ok\nstring detail\n";
    const HASH: &'static str =
        "RIHS01_8d26f18257c43ed93d0266b62de102033d267717cc8416f3a3815d5222f82597";
}

/// `pwf_msgs/msg/SkillStatus`: how one goal stands.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkillStatus {
    /// When the state began: for an end, when the motion ended.
    pub stamp: Time,
    /// The goal.
    pub goal_id: String,
    /// One of the state constants, [`SkillStatus::RUNNING`] to
    /// [`SkillStatus::FAILED`].
    pub state: u8,
    /// Why it failed, or a note.
    pub detail: String,
}

impl SkillStatus {
    /// Under way.
    pub const RUNNING: u8 = 0;
    /// Done as asked.
    pub const SUCCEEDED: u8 = 1;
    /// Stopped by a cancel.
    pub const CANCELLED: u8 = 2;
    /// Halted by a stop.
    pub const STOPPED: u8 = 3;
    /// Failed under way.
    pub const FAILED: u8 = 4;
}

impl RosMessage for SkillStatus {
    const TYPE: &'static str = "pwf_msgs/msg/SkillStatus";
    const DEFINITION: &'static str = concat!(
        "uint8 RUNNING=0\nuint8 SUCCEEDED=1\nuint8 CANCELLED=2\nuint8 STOPPED=3\nuint8 FAILED=4\n",
        "builtin_interfaces/Time stamp\nstring goal_id\nuint8 state\nstring detail\n",
        uses!("builtin_interfaces/Time"),
        "int32 sec\nuint32 nanosec\n"
    );
    const HASH: &'static str =
        "RIHS01_471daf10514c4a209bb4fa1ddf48a7c272573a62c18ef44bea07581c0ffbe743";
}
