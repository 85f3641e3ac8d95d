use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Number of joints of the 7-DoF arms pwf drives (Franka Panda, KUKA iiwa).
pub const JOINTS: usize = 7;

/// One proprioceptive sample of an arm, published at 1 kHz on `…/<arm>/state`.
///
/// Positions are in the rig's base frame: x forward, y left, z up, metres,
/// with z = 0 at the cutting board's surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ArmState {
    /// Joint angles, rad.
    pub joint_position_rad: [f64; JOINTS],
    /// Joint velocities, rad/s.
    pub joint_velocity_rad_s: [f64; JOINTS],
    /// Measured joint torques, N·m.
    pub joint_torque_nm: [f64; JOINTS],
    /// End-effector (fingertip centre) position, m.
    pub ee_position_m: [f64; 3],
    /// End-effector orientation as a unit quaternion, x y z w.
    pub ee_orientation_xyzw: [f64; 4],
    /// External wrench at the end effector: force x y z (N), torque x y z (N·m).
    /// A push down on food reads as positive `wrench[2]`.
    pub wrench: [f64; 6],
    /// Distance between the gripper fingers, m.
    pub gripper_width_m: f64,
    /// Grasp force the fingers apply, N.
    pub gripper_force_n: f64,
}
