//! Where ROS 2 topics are on Zenoh: the two key formats in use.
//!
//! - **rmw_zenoh**, ROS 2's own Zenoh middleware:
//!   `<domain>/<topic>/<dds type>/<type hash>`, for example
//!   `0/franka/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e…`.
//!   The topic loses its leading `/` and keeps the others. Humble writes
//!   `TypeHashNotSupported` for the hash, so a subscriber matches any hash.
//! - **ros2dds**, `zenoh-bridge-ros2dds` between DDS and Zenoh: the topic
//!   alone, `franka/joint_states` (the bridge's `namespace` option, if set,
//!   is part of the name you give).
//!
//! The two do not interoperate; a rig names the one its robot uses.

use crate::msg::dds_type_name;

/// A ROS name (topic, node, namespace) that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{name:?} is not a ROS 2 name: {why}")]
pub struct NameError {
    /// The name given.
    pub name: String,
    /// What is wrong with it.
    pub why: &'static str,
}

/// The fully qualified form of a ROS topic name (`/a/b`): a relative name
/// is taken in the root namespace. Tokens are `[A-Za-z0-9_]`, never empty
/// and never starting with a digit, as `rcl` requires.
pub fn fully_qualified(name: &str) -> Result<String, NameError> {
    let error = |why| NameError {
        name: name.to_owned(),
        why,
    };
    let relative = name.strip_prefix('/').unwrap_or(name);
    if relative.is_empty() {
        return Err(error("it is empty"));
    }
    for token in relative.split('/') {
        if token.is_empty() {
            return Err(error("it has an empty token (`//` or a trailing `/`)"));
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(error("only letters, digits, `_` and `/` are allowed"));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(error("a token starts with a digit"));
        }
    }
    Ok(format!("/{relative}"))
}

/// Which key format the robot's ROS 2 side uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyFormat {
    /// rmw_zenoh, in ROS domain `domain` (`ROS_DOMAIN_ID`).
    RmwZenoh {
        /// The ROS domain id.
        domain: u32,
    },
    /// zenoh-bridge-ros2dds.
    Ros2Dds,
}

impl KeyFormat {
    /// The key a publisher of `topic` with type `ros_type` (`pkg/msg/Name`,
    /// hash `hash`) puts on. `topic` must be fully qualified.
    pub fn topic_key(&self, topic: &str, ros_type: &str, hash: &str) -> String {
        let topic = topic.trim_start_matches('/');
        match self {
            KeyFormat::RmwZenoh { domain } => {
                format!("{domain}/{topic}/{}/{hash}", dds_type_name(ros_type))
            }
            KeyFormat::Ros2Dds => topic.to_owned(),
        }
    }

    /// What a subscriber of `topic` listens on: [`KeyFormat::topic_key`]
    /// with any hash, so publishers of every distribution match.
    pub fn subscription_key(&self, topic: &str, ros_type: &str) -> String {
        self.topic_key(topic, ros_type, "*")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_of_both_formats() {
        let rmw = KeyFormat::RmwZenoh { domain: 0 };
        assert_eq!(
            rmw.topic_key(
                "/franka/joint_states",
                "sensor_msgs/msg/JointState",
                "RIHS01_ab"
            ),
            "0/franka/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_ab"
        );
        assert_eq!(
            KeyFormat::RmwZenoh { domain: 7 }.subscription_key("/chatter", "std_msgs/msg/String"),
            "7/chatter/std_msgs::msg::dds_::String_/*"
        );
        assert_eq!(
            KeyFormat::Ros2Dds
                .subscription_key("/franka/joint_states", "sensor_msgs/msg/JointState"),
            "franka/joint_states"
        );
    }

    #[test]
    fn names_are_checked_and_qualified() {
        assert_eq!(fully_qualified("joint_states").unwrap(), "/joint_states");
        assert_eq!(fully_qualified("/a/b_1").unwrap(), "/a/b_1");
        for bad in ["", "/", "/a//b", "/a/", "/a/*", "/a b", "/1a", "/a/$x"] {
            assert!(fully_qualified(bad).is_err(), "{bad:?}");
        }
    }
}
