//! `pwf agent ros2 --publish`: the rig's streams as ROS 2 topics, for
//! `ros2 topic echo`, `ros2 bag record`, RViz and a lab's own nodes.
//!
//! Every sample on `pwf/<rig>/**` of a type ROS has a standard message for
//! goes out on the topics [`pwf_ros2::from_pwf`] names (arm state as
//! JointState, WrenchStamped and PoseStamped; images; audio; events as
//! std_msgs/String JSON), under `--namespace` (`/pwf`). On rmw_zenoh each
//! topic is announced with a publisher token of node `pwf_<agent>`, so
//! `ros2 topic list` shows it from its first sample on, and each put
//! carries rmw_zenoh's attachment: sequence number from 1, source time, GID.
//! Samples of a lab's own types are left out: ROS has no message for them.

use std::collections::HashMap;

use anyhow::{anyhow, Result};
use pwf_agent::Agent;
use pwf_protocol::codec::{self, Decoded};
use pwf_ros2::from_pwf::{Output, ToRos};
use pwf_ros2::graph::{gid_of, EntityKind, Node, Qos};
use pwf_ros2::{Attachment, Gid, KeyFormat};
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

/// A ROS topic pwf publishes on.
struct RosTopic {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: Option<Gid>,
    sequence: i64,
    _token: Option<LivelinessToken>,
}

/// The ROS side: a node (on rmw_zenoh) and its topics.
struct RosSide<'a> {
    agent: &'a Agent,
    format: KeyFormat,
    node: Option<Node>,
    topics: HashMap<String, RosTopic>,
}

impl RosSide<'_> {
    /// Publishes `output` on its topic, declared on first use.
    async fn put(&mut self, output: Output) -> Result<()> {
        let Output {
            topic,
            message,
            lossless,
        } = output;
        if !self.topics.contains_key(&topic) {
            let declared = self
                .declare(&topic, message.ros_type(), message.hash(), lossless)
                .await?;
            self.topics.insert(topic.clone(), declared);
        }
        let ros = self.topics.get_mut(&topic).expect("declared above");
        ros.sequence += 1;
        let put = ros.publisher.put(message.to_cdr());
        let put = match ros.gid {
            Some(gid) => put.attachment(
                Attachment {
                    sequence: ros.sequence,
                    source_ns: pwf_protocol::time::now_ns(),
                    gid,
                }
                .to_bytes(),
            ),
            None => put,
        };
        put.await.map_err(|e| anyhow!("publishing on {topic}: {e}"))
    }

    async fn declare(
        &mut self,
        topic: &str,
        ros_type: &str,
        hash: &str,
        lossless: bool,
    ) -> Result<RosTopic> {
        let session = self.agent.session();
        let qos = Qos {
            reliable: lossless,
            ..Qos::default()
        };
        let entity = self.topics.len() as u64 + 1;
        let token = self.node.as_ref().map(|node| {
            node.entity_token(EntityKind::Publisher, entity, topic, ros_type, hash, &qos)
        });
        let publisher = session
            .declare_publisher(self.format.topic_key(topic, ros_type, hash))
            .congestion_control(if lossless {
                CongestionControl::Block
            } else {
                CongestionControl::Drop
            })
            .await
            .map_err(|e| anyhow!("declaring the publisher of {topic}: {e}"))?;
        let declared = match &token {
            Some(token) => Some(
                session
                    .liveliness()
                    .declare_token(token)
                    .await
                    .map_err(|e| anyhow!("declaring {token}: {e}"))?,
            ),
            None => None,
        };
        tracing::info!("publishing on ROS topic {topic} ({ros_type})");
        Ok(RosTopic {
            publisher,
            gid: token.as_deref().map(gid_of),
            sequence: 0,
            _token: declared,
        })
    }
}

/// Runs the publishing bridge until `agent`'s subscription ends.
pub async fn run(agent: &Agent, format: KeyFormat, namespace: &str, domain: u32) -> Result<()> {
    let namespace = pwf_ros2::fully_qualified(namespace)?;
    let node = match format {
        KeyFormat::RmwZenoh { .. } => {
            let name = pwf_ros2::graph::node_name_of(agent.name().as_str());
            Some(Node::new(
                domain,
                &agent.session().zid().to_string(),
                0,
                "/",
                &name,
            )?)
        }
        KeyFormat::Ros2Dds => None,
    };
    let _node_token = match &node {
        Some(node) => Some(
            agent
                .session()
                .liveliness()
                .declare_token(node.token())
                .await
                .map_err(|e| anyhow!("declaring the ROS node: {e}"))?,
        ),
        None => None,
    };
    let mut ros = RosSide {
        agent,
        format,
        node,
        topics: HashMap::new(),
    };
    let mut to_ros = ToRos::new(&namespace);
    let input = agent.input(&agent.rig().all_data(), "pwf samples");
    let subscriber = agent
        .session()
        .declare_subscriber(agent.rig().all_data())
        .history(HistoryConfig::default().detect_late_publishers())
        .recovery(RecoveryConfig::default().heartbeat())
        .await
        .map_err(|e| anyhow!("subscribing to the rig: {e}"))?;
    while let Ok(sample) = subscriber.recv_async().await {
        input.received();
        let key = sample.key_expr().as_str().to_owned();
        let encoding = sample.encoding().to_string();
        let decoded = codec::schema_of_encoding(&encoding)
            .and_then(|schema| codec::decode_any(schema, &sample.payload().to_bytes()));
        match decoded {
            Ok(Decoded::Known(known)) => {
                for output in to_ros.convert(&key, known) {
                    ros.put(output).await?;
                }
            }
            // A type of a lab's own: ROS has no message for it.
            Ok(Decoded::Opaque(_)) => {}
            Err(why) => input.malformed(format!("{key}: {why}")),
        }
    }
    Ok(())
}
