//! How rmw_zenoh nodes learn of each other: liveliness tokens under
//! `@ros2_lv/<domain>/…`, one per node and one per publisher, subscription,
//! service or client. `ros2 topic list`, `ros2 node list` and a client's
//! wait for its service read them; data flows on the data keys alone.
//!
//! ```text
//! @ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>
//! @ros2_lv/<domain>/<zid>/<node id>/<entity id>/<MP|MS|SS|SC>/<enclave>/<namespace>/<node>/<topic>/<dds type>/<hash>/<qos>
//! ```
//!
//! Every `/` in a name becomes `%`, and the root namespace and the default
//! enclave are `%`. An entity's GID, which its samples' attachments carry,
//! is the XXH3-128 of its token.

use crate::attachment::Gid;
use crate::keys::{fully_qualified, NameError};
use crate::msg::dds_type_name;

/// What kind of graph entity a token declares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
    /// A service server (`SS`).
    Service,
    /// A service client (`SC`).
    Client,
}

impl EntityKind {
    fn code(self) -> &'static str {
        match self {
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::Service => "SS",
            EntityKind::Client => "SC",
        }
    }
}

/// The QoS a token announces; what rmw_zenoh matches publishers and
/// subscriptions by, and what `ros2 topic info -v` shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable, or best effort.
    pub reliable: bool,
    /// Transient local (late joiners get the last `depth`), or volatile.
    pub transient_local: bool,
    /// History depth (keep last).
    pub depth: u32,
}

impl Default for Qos {
    /// rclcpp's `QoS(10)`: reliable, volatile, keep last 10.
    fn default() -> Self {
        Self {
            reliable: true,
            transient_local: false,
            depth: 10,
        }
    }
}

impl Qos {
    /// The token's QoS chunk: `reliability:durability:history,depth:
    /// deadline:lifespan:liveliness`, each left empty at rmw_zenoh's default
    /// (reliable, volatile, keep last, depth 42, infinite, automatic).
    pub fn to_chunk(&self) -> String {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "1" } else { "" };
        let depth = if self.depth == 42 {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{reliability}:{durability}:,{depth}:,:,:,,")
    }
}

/// A ROS node as the graph knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Node {
    domain: u32,
    zid: String,
    id: u64,
    namespace: String,
    name: String,
}

fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

impl Node {
    /// Node `name` in `namespace` (`/` for the root) of session `zid`
    /// (Zenoh's own string form), with an id unique within the session.
    pub fn new(
        domain: u32,
        zid: &str,
        id: u64,
        namespace: &str,
        name: &str,
    ) -> Result<Self, NameError> {
        let namespace = if namespace == "/" || namespace.is_empty() {
            "/".to_owned()
        } else {
            fully_qualified(namespace)?
        };
        if name.contains('/') {
            return Err(NameError {
                name: name.to_owned(),
                why: "a node name has no `/`",
            });
        }
        fully_qualified(name)?;
        Ok(Self {
            domain,
            zid: zid.to_owned(),
            id,
            namespace,
            name: name.to_owned(),
        })
    }

    fn prefix(&self, entity: u64, code: &str) -> String {
        format!(
            "@ros2_lv/{}/{}/{}/{entity}/{code}/%/{}/{}",
            self.domain,
            self.zid,
            self.id,
            mangle(&self.namespace),
            self.name
        )
    }

    /// The node's own token.
    pub fn token(&self) -> String {
        self.prefix(self.id, "NN")
    }

    /// The token of entity `id` of this node on `topic` (fully qualified).
    pub fn entity_token(
        &self,
        kind: EntityKind,
        id: u64,
        topic: &str,
        ros_type: &str,
        hash: &str,
        qos: &Qos,
    ) -> String {
        format!(
            "{}/{}/{}/{}/{}",
            self.prefix(id, kind.code()),
            mangle(topic),
            dds_type_name(ros_type),
            hash,
            qos.to_chunk()
        )
    }
}

/// The ROS node a pwf agent is in the graph: `pwf_<agent>`, `-` made `_`
/// (ROS names hold `[A-Za-z0-9_]` only).
pub fn node_name_of(agent: &str) -> String {
    format!("pwf_{}", agent.replace('-', "_"))
}

/// The GID rmw_zenoh gives the entity of `token`.
pub fn gid_of(token: &str) -> Gid {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{JointState, RosMessage};

    #[test]
    fn tokens_and_gid_as_rmw_zenoh_makes_them() {
        let node = Node::new(
            0,
            "aac3178e146ba6f1fc6e6a4085e77f21",
            0,
            "/franka",
            "state_broadcaster",
        )
        .unwrap();
        assert_eq!(
            node.token(),
            "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%franka/state_broadcaster"
        );
        let publisher = node.entity_token(
            EntityKind::Publisher,
            10,
            "/joint_states",
            JointState::TYPE,
            JointState::HASH,
            &Qos::default(),
        );
        assert_eq!(
            publisher,
            "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MP/%/%franka/state_broadcaster/%joint_states/\
             sensor_msgs::msg::dds_::JointState_/\
             RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e/::,10:,:,:,,"
        );
        // rmw_zenoh 0.2.10's simplified_xxhash3.cpp, compiled, on the token above.
        let gid: String = gid_of(&publisher)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(gid, "4356b8e3312dc31c6eb98980c6fa669c");
        let root = Node::new(2, "ab", 3, "/", "listener").unwrap();
        assert_eq!(root.token(), "@ros2_lv/2/ab/3/3/NN/%/%/listener");
    }

    #[test]
    fn qos_chunks() {
        assert_eq!(Qos::default().to_chunk(), "::,10:,:,:,,");
        let status = Qos {
            reliable: true,
            transient_local: true,
            depth: 1,
        };
        assert_eq!(status.to_chunk(), ":1:,1:,:,:,,");
        let sensor = Qos {
            reliable: false,
            transient_local: false,
            depth: 5,
        };
        assert_eq!(sensor.to_chunk(), "2::,5:,:,:,,");
        assert_eq!(
            Qos {
                depth: 42,
                ..Qos::default()
            }
            .to_chunk(),
            "::,:,:,:,,"
        );
    }

    #[test]
    fn bad_node_names() {
        assert!(Node::new(0, "ab", 0, "/", "a/b").is_err());
        assert!(Node::new(0, "ab", 0, "/x//y", "n").is_err());
    }
}
