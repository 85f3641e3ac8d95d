//! `pwf agent ros2`: a ROS 2 robot's topics as pwf streams.
//!
//! A lab whose arm, cameras and microphones run under ROS 2 joins a pwf rig
//! without changing them: ROS 2 on Zenoh (rmw_zenoh, or DDS through
//! zenoh-bridge-ros2dds) already puts every topic on a Zenoh router, as CDR
//! on a key named after the topic. This agent subscribes to the topics a
//! mapping file names ([`mapping`]), decodes them ([`pwf_ros2`]), and
//! publishes pwf streams like any agent's: an `ArmState` assembled from the
//! arm's JointState, WrenchStamped and PoseStamped topics at the rate of
//! the first, images, and audio chunks ([`convert`]).
//!
//! Capture time is each message's `header.stamp` (AudioData, which has no
//! header, takes rmw_zenoh's source timestamp). Each topic's counts are in
//! the manifest's inputs: received, malformed (with the reason), and, from
//! rmw_zenoh's per-publisher sequence numbers, missed ([`sequence`]).
//!
//! An arm whose mapping names its `[skills]` interface also takes pwf's
//! playing skills on `@cmd`, and carries them out through the robot's
//! `pwf_msgs` services ([`skills`]): the conductor drives it as any arm.
//!
//! On rmw_zenoh the agent also declares itself in the ROS graph: a node
//! `pwf_<agent>` with a subscription per topic and a client per service, so
//! `ros2 node list` and `ros2 topic info` show the bridge. rmw_zenoh's
//! router forwards only between clients: connect with `--mode client` to
//! the robot's router.

pub mod convert;
pub mod mapping;
pub mod publish;
pub mod sequence;
pub mod service;
pub mod skills;
pub mod sync;
pub mod topic;

use std::path::PathBuf;

use anyhow::{Context, Result};
use pwf_agent::{serve_free_running, Agent, ConnectArgs, Input, StatusOnly, Stream, StreamSpec};
use pwf_protocol::messages::{ArmState, AudioChunk, Image as PwfImage};
use pwf_ros2::graph::{gid_of, EntityKind, Node, Qos};
use pwf_ros2::msg::{
    AudioData, AudioDataStamped, AudioInfo, CompressedImage, Image, JointState, PoseStamped,
    WrenchStamped,
};
use pwf_ros2::pwf_msgs::{Control, RosService, Skill, SkillStatus};
use pwf_ros2::{Gid, KeyFormat, RosMessage};
use tokio::sync::mpsc;
use tokio::task::JoinSet;

use convert::{ArmMessage, AudioFormat};
use mapping::{Mapping, StreamMapping};
use service::ServiceClient;
use skills::RosArm;
use sync::{ArmSync, Outcome};
use topic::Topic;

/// Which key format the robot's ROS 2 side puts its topics on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// rmw_zenoh, ROS 2's Zenoh middleware (`RMW_IMPLEMENTATION=rmw_zenoh_cpp`).
    RmwZenoh,
    /// zenoh-bridge-ros2dds in front of a DDS middleware.
    Ros2dds,
}

/// Options of `pwf agent ros2`.
#[derive(Debug, Clone, clap::Args)]
pub struct Ros2Args {
    /// Agent name.
    #[arg(long, default_value = "arm")]
    pub name: String,
    /// The mapping file: which topics make which streams
    /// (deploy/ros2/franka.toml is franka_ros2's).
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "publish",
        conflicts_with = "publish"
    )]
    pub mapping: Option<PathBuf>,
    /// The other way: publish the rig's streams as ROS 2 topics under
    /// `--namespace` (arm state as JointState, WrenchStamped and
    /// PoseStamped; images; audio; events as std_msgs/String JSON).
    #[arg(long)]
    pub publish: bool,
    /// Where `--publish` puts the rig's topics.
    #[arg(long, default_value = "/pwf", requires = "publish")]
    pub namespace: String,
    /// The key format of the robot's side.
    #[arg(long, value_enum, default_value_t = Format::RmwZenoh)]
    pub key_format: Format,
    /// The ROS domain (`ROS_DOMAIN_ID`) of rmw_zenoh's keys.
    #[arg(long, default_value_t = 0)]
    pub domain: u32,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs the bridge until SIGINT or SIGTERM.
pub async fn run(args: Ros2Args) -> Result<()> {
    let format = match args.key_format {
        Format::RmwZenoh => KeyFormat::RmwZenoh {
            domain: args.domain,
        },
        Format::Ros2dds => KeyFormat::Ros2Dds,
    };
    let backend = match args.key_format {
        Format::RmwZenoh => "rmw_zenoh",
        Format::Ros2dds => "ros2dds",
    };
    let Some(mapping_file) = &args.mapping else {
        let agent = Agent::start(&args.connect, &args.name, "ros2-publish", backend).await?;
        agent.calibrate("ros2.namespace", &args.namespace);
        let bridging = publish::run(&agent, format, &args.namespace, args.domain);
        serve_free_running(&agent, bridging, &mut StatusOnly).await?;
        agent.close().await?;
        return Ok(());
    };
    let mapping = Mapping::load(mapping_file)?;
    let agent = Agent::start(&args.connect, &args.name, "ros2", backend).await?;
    agent.calibrate("ros2.mapping", mapping_file.display());
    if let KeyFormat::RmwZenoh { domain } = format {
        agent.calibrate("ros2.domain", domain);
    }
    let mut bridges = JoinSet::new();
    for stream in &mapping.streams {
        match stream {
            StreamMapping::Arm {
                stream,
                rate_hz,
                parts,
            } => {
                let out = agent
                    .stream::<ArmState>(stream, spec(*rate_hz, "SI (m, rad, N, N·m)", true))
                    .await?;
                let (tx, rx) = mpsc::channel(1024);
                let mut inputs = Vec::new();
                for (index, (topic, _)) in parts.iter().enumerate() {
                    let feed = Feed {
                        agent: &agent,
                        format,
                        topic: &topic.name,
                        index,
                        tx: tx.clone(),
                    };
                    let input = match topic.ros_type {
                        t if t == JointState::TYPE => {
                            feed.spawn(&mut bridges, |m: JointState| {
                                (m.header.stamp, ArmMessage::Joints(m))
                            })
                            .await?
                        }
                        t if t == WrenchStamped::TYPE => {
                            feed.spawn(&mut bridges, |m: WrenchStamped| {
                                (m.header.stamp, ArmMessage::Wrench(m))
                            })
                            .await?
                        }
                        _ => {
                            feed.spawn(&mut bridges, |m: PoseStamped| {
                                (m.header.stamp, ArmMessage::Pose(m))
                            })
                            .await?
                        }
                    };
                    inputs.push(input);
                }
                let sync = ArmSync::new(parts.iter().map(|(_, p)| p.clone()).collect());
                bridges.spawn(assemble_arm(out, sync, inputs, rx));
            }
            StreamMapping::Image {
                stream,
                rate_hz,
                topic,
            } => {
                let out = agent
                    .stream::<PwfImage>(
                        stream,
                        spec(*rate_hz, "sRGB, or mm for 16-bit depth", false),
                    )
                    .await?;
                if topic.ros_type == CompressedImage::TYPE {
                    let t =
                        Topic::<CompressedImage>::subscribe(&agent, format, &topic.name).await?;
                    bridges.spawn(bridge_images(t, out, |m| {
                        (m.header.stamp, convert::compressed_image(m))
                    }));
                } else {
                    let t = Topic::<Image>::subscribe(&agent, format, &topic.name).await?;
                    bridges.spawn(bridge_images(t, out, |m| {
                        (m.header.stamp, convert::raw_image(m))
                    }));
                }
            }
            StreamMapping::Audio {
                stream,
                rate_hz,
                topic,
                info,
            } => {
                let out = agent
                    .stream::<AudioChunk>(stream, spec(*rate_hz, "PCM", true))
                    .await?;
                let info = Topic::<AudioInfo>::subscribe(&agent, format, &info.name).await?;
                if topic.ros_type == AudioDataStamped::TYPE {
                    let t =
                        Topic::<AudioDataStamped>::subscribe(&agent, format, &topic.name).await?;
                    bridges.spawn(bridge_audio(t, info, out, |m| {
                        (Some(m.header.stamp), m.audio.data)
                    }));
                } else {
                    let t = Topic::<AudioData>::subscribe(&agent, format, &topic.name).await?;
                    bridges.spawn(bridge_audio(t, info, out, |m| (None, m.data)));
                }
            }
        }
    }
    let mut entities: Vec<Entity> = mapping
        .topics()
        .map(|t| Entity {
            kind: EntityKind::Subscription,
            name: t.name.clone(),
            ros_type: t.ros_type,
            hash: t.hash,
        })
        .collect();
    if let Some(skills) = &mapping.skills {
        entities.extend([
            Entity::client::<Skill>(&skills.skill),
            Entity::client::<Control>(&skills.control),
            Entity {
                kind: EntityKind::Subscription,
                name: skills.status.clone(),
                ros_type: SkillStatus::TYPE,
                hash: SkillStatus::HASH,
            },
        ]);
    }
    // Declared while the streams are: kept until the agent closes.
    let (_graph, gids) = match format {
        KeyFormat::RmwZenoh { domain } => declare_in_graph(&agent, domain, &entities).await?,
        KeyFormat::Ros2Dds => (Vec::new(), Vec::new()),
    };
    let gid_of_entity = |name: &str| {
        entities
            .iter()
            .position(|e| e.name == name && e.kind == EntityKind::Client)
            .and_then(|i| gids.get(i).copied())
    };
    let arm = match &mapping.skills {
        Some(skills) => {
            let session = agent.session();
            agent.calibrate("ros2.skills", &skills.skill);
            Some(RosArm::new(
                ServiceClient::new(session, format, &skills.skill, gid_of_entity(&skills.skill)),
                ServiceClient::new(
                    session,
                    format,
                    &skills.control,
                    gid_of_entity(&skills.control),
                ),
                Topic::subscribe(&agent, format, &skills.status).await?,
            ))
        }
        None => None,
    };
    let bridging = async move {
        while let Some(done) = bridges.join_next().await {
            done.context("a bridge task failed")??;
        }
        anyhow::Ok(())
    };
    match arm {
        Some(mut arm) => serve_free_running(&agent, bridging, &mut arm).await?,
        None => serve_free_running(&agent, bridging, &mut StatusOnly).await?,
    }
    agent.close().await?;
    Ok(())
}

/// One entity of the bridge's node in the ROS graph.
struct Entity {
    kind: EntityKind,
    name: String,
    ros_type: &'static str,
    hash: &'static str,
}

impl Entity {
    /// A client of service `name` of type `S`.
    fn client<S: RosService>(name: &str) -> Self {
        Self {
            kind: EntityKind::Client,
            name: name.to_owned(),
            ros_type: S::TYPE,
            hash: S::HASH,
        }
    }
}

fn spec(rate_hz: f64, units: &'static str, lossless: bool) -> StreamSpec {
    StreamSpec {
        rate_hz,
        units,
        lossless,
    }
}

/// One decoded message for an arm stream: its topic's index, capture time.
type ArmInput = (usize, i64, ArmMessage);

/// One topic of an arm stream, to be subscribed and fed to its assembly.
struct Feed<'a> {
    agent: &'a Agent,
    format: KeyFormat,
    topic: &'a str,
    index: usize,
    tx: mpsc::Sender<ArmInput>,
}

impl Feed<'_> {
    /// Subscribes, and spawns the task that passes each message, with its
    /// capture time, to the assembly; the topic's counters.
    async fn spawn<T: RosMessage + Send + 'static>(
        self,
        bridges: &mut JoinSet<Result<()>>,
        split: fn(T) -> (pwf_ros2::msg::Time, ArmMessage),
    ) -> Result<Input> {
        let mut topic = Topic::<T>::subscribe(self.agent, self.format, self.topic).await?;
        let input = topic.input();
        let (index, tx) = (self.index, self.tx);
        bridges.spawn(async move {
            while let Some(received) = topic.next().await {
                let (stamp, message) = split(received.message);
                let t_ns = topic::capture_ns(Some(stamp), received.source_ns);
                if tx.send((index, t_ns, message)).await.is_err() {
                    break;
                }
            }
            Ok(())
        });
        Ok(input)
    }
}

/// Publishes one state per message of the stream's first topic, with the
/// other topics as they were at its capture time ([`sync`]).
async fn assemble_arm(
    out: Stream<ArmState>,
    mut sync: ArmSync,
    inputs: Vec<Input>,
    mut rx: mpsc::Receiver<ArmInput>,
) -> Result<()> {
    let mut held_back = 0u64;
    loop {
        let ready = match tokio::time::timeout(QUIET, rx.recv()).await {
            Ok(Some((index, t_ns, message))) => sync.push(index, t_ns, message),
            // The topics went quiet: what waits for them goes out as it stands.
            Err(_) => sync.finish(),
            Ok(None) => {
                emit(&out, &inputs, &mut held_back, sync.finish()).await?;
                return Ok(());
            }
        };
        emit(&out, &inputs, &mut held_back, ready).await?;
    }
}

/// How long an arm stream's topics may all be silent before the states
/// waiting for one of them go out: the robot stopped publishing.
const QUIET: std::time::Duration = std::time::Duration::from_millis(100);

/// Publishes the states that are ready, and counts the rest.
async fn emit(
    out: &Stream<ArmState>,
    inputs: &[Input],
    held_back: &mut u64,
    outcomes: Vec<Outcome>,
) -> Result<()> {
    for outcome in outcomes {
        match outcome {
            Outcome::State(t_ns, state) => out.publish(t_ns, &state).await?,
            Outcome::Unusable { part, why } => inputs[part].malformed(why),
            Outcome::HeldBack => {
                *held_back += 1;
                inputs[0].note(format!(
                    "{held_back} states held back before every topic of the stream had spoken"
                ));
            }
        }
    }
    Ok(())
}

/// Publishes each image of `topic`.
async fn bridge_images<T: RosMessage>(
    mut topic: Topic<T>,
    out: Stream<PwfImage>,
    convert: impl Fn(T) -> (pwf_ros2::msg::Time, Result<PwfImage, String>),
) -> Result<()> {
    while let Some(received) = topic.next().await {
        let source_ns = received.source_ns;
        let (stamp, image) = convert(received.message);
        match image {
            Ok(image) => {
                let t_ns = topic::capture_ns(Some(stamp), source_ns);
                out.publish(t_ns, &image).await?;
            }
            Err(why) => topic.unusable(why),
        }
    }
    Ok(())
}

/// Publishes each audio chunk of `topic` in the format `info` last gave.
async fn bridge_audio<T: RosMessage>(
    mut topic: Topic<T>,
    mut info: Topic<AudioInfo>,
    out: Stream<AudioChunk>,
    split: impl Fn(T) -> (Option<pwf_ros2::msg::Time>, Vec<u8>),
) -> Result<()> {
    let mut format: Option<AudioFormat> = None;
    let mut next_frame = 0u64;
    loop {
        tokio::select! {
            received = info.next() => {
                let Some(received) = received else { return Ok(()) };
                match convert::audio_format(&received.message) {
                    Ok(f) => format = Some(f),
                    Err(why) => info.unusable(why),
                }
            }
            received = topic.next() => {
                let Some(received) = received else { return Ok(()) };
                let source_ns = received.source_ns;
                let (stamp, data) = split(received.message);
                let Some(f) = format else {
                    topic.unusable(format!("no AudioInfo on {} yet: its format is unknown", info.name()));
                    continue;
                };
                match convert::audio_chunk(f, next_frame, data) {
                    Ok(chunk) => {
                        next_frame += chunk.frames() as u64;
                        let t_ns = topic::capture_ns(stamp, source_ns);
                        out.publish(t_ns, &chunk).await?;
                    }
                    Err(why) => topic.unusable(why),
                }
            }
        }
    }
}

/// The bridge in the ROS graph: node `pwf_<agent>` and its `entities`;
/// the tokens, and each entity's GID.
async fn declare_in_graph(
    agent: &Agent,
    domain: u32,
    entities: &[Entity],
) -> Result<(Vec<zenoh::liveliness::LivelinessToken>, Vec<Gid>)> {
    let name = pwf_ros2::graph::node_name_of(agent.name().as_str());
    let zid = agent.session().zid().to_string();
    let node = Node::new(domain, &zid, 0, "/", &name)?;
    let entity_tokens: Vec<String> = entities
        .iter()
        .enumerate()
        .map(|(id, e)| {
            node.entity_token(
                e.kind,
                id as u64 + 1,
                &e.name,
                e.ros_type,
                e.hash,
                &Qos::default(),
            )
        })
        .collect();
    let gids = entity_tokens.iter().map(|t| gid_of(t)).collect();
    let mut declared = Vec::new();
    for token in std::iter::once(node.token()).chain(entity_tokens) {
        tracing::debug!("graph token {token} (gid {:02x?})", gid_of(&token));
        declared.push(
            agent
                .session()
                .liveliness()
                .declare_token(&token)
                .await
                .map_err(|e| anyhow::anyhow!("declaring {token}: {e}"))?,
        );
    }
    Ok((declared, gids))
}
