//! `pwf-ros2`: what pwf needs to speak ROS 2 over Zenoh without ROS.
//!
//! ROS 2 nodes on Zenoh (rmw_zenoh, or DDS through zenoh-bridge-ros2dds)
//! put each message as its CDR bytes on a key named after the topic. This
//! crate holds the pieces of that contract, each in its own module:
//!
//! - [`cdr`]: the 4-byte encapsulation header and the CDR body, both byte
//!   orders, with errors (never panics) on bad input;
//! - [`msg`]: the standard messages pwf maps (JointState, WrenchStamped,
//!   PoseStamped, Image, CompressedImage, audio, String), with their
//!   `ros2msg` definitions and RIHS01 type hashes;
//! - [`keys`]: the data keys of rmw_zenoh and of the ros2dds bridge;
//! - [`attachment`]: rmw_zenoh's per-sample sequence number, source time
//!   and publisher GID;
//! - [`graph`]: rmw_zenoh's liveliness tokens, by which `ros2 topic list`
//!   sees an entity;
//! - [`from_pwf`]: pwf's samples as ROS messages, and their topics;
//! - [`pwf_msgs`]: the services and topic by which pwf drives a ROS 2 arm.
//!
//! It opens no session: the agent (`pwf agent ros2`) and the ROS 2 bags of
//! recordings (`pwf ros2-bag`) use it.

#![warn(missing_docs)]

pub mod attachment;
pub mod cdr;
pub mod from_pwf;
pub mod graph;
pub mod keys;
pub mod msg;
pub mod pwf_msgs;

pub use attachment::{Attachment, AttachmentError, Gid};
pub use cdr::{decode, encode, CdrError, Endianness};
pub use keys::{fully_qualified, KeyFormat, NameError};
pub use msg::RosMessage;
