//! `pwf ros2-bag RECORDING... --out BAG.mcap`: recordings as a ROS 2 bag,
//! for `ros2 bag play`, `rosbags` and the tools of a ROS lab.
//!
//! A pwf recording holds CBOR, which ROS tools do not read. This writes the
//! same samples as ROS 2 messages, on the topics and types `pwf agent ros2
//! --publish` gives them live ([`pwf_ros2::from_pwf`]), into an MCAP file of
//! the `ros2` profile: one channel per topic with message encoding `cdr`
//! and the type's `ros2msg` definition as its schema, each message at the
//! sample's receive time (log time) and capture time (publish time). Types
//! ROS has no standard message for (features, a lab's own) are left out,
//! and counted.

use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use mcap::records::MessageHeader;
use pwf_protocol::codec::AnySample;
use pwf_ros2::from_pwf::ToRos;

/// Options of `pwf ros2-bag`.
#[derive(Debug, clap::Args)]
pub struct Ros2BagArgs {
    /// Recordings, in order (a split recording's files one after another).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// The bag to write (an .mcap file; never overwritten).
    #[arg(long)]
    pub out: PathBuf,
    /// Where the topics go, as with `pwf agent ros2 --publish`.
    #[arg(long, default_value = "/pwf")]
    pub namespace: String,
}

/// What a bag holds.
#[derive(Debug, Default)]
pub struct Written {
    /// ROS messages written.
    pub messages: u64,
    /// Topics (channels).
    pub topics: usize,
    /// pwf samples of types ROS has no message for.
    pub left_out: u64,
}

struct Bag {
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, (u16, u32)>,
}

impl Bag {
    fn write(
        &mut self,
        topic: &str,
        message: &pwf_ros2::from_pwf::Message,
        times: (u64, u64),
    ) -> Result<()> {
        if !self.channels.contains_key(topic) {
            let ros_type = message.ros_type();
            let schema = match self.schemas.get(ros_type) {
                Some(id) => *id,
                None => {
                    let id = self.writer.add_schema(
                        ros_type,
                        "ros2msg",
                        message.definition().as_bytes(),
                    )?;
                    self.schemas.insert(ros_type, id);
                    id
                }
            };
            // rosbag2 reads the publishers' QoS from here; none is known.
            let metadata = BTreeMap::from([("offered_qos_profiles".to_owned(), "[]".to_owned())]);
            let channel = self.writer.add_channel(schema, topic, "cdr", &metadata)?;
            self.channels.insert(topic.to_owned(), (channel, 0));
        }
        let (channel, sequence) = self.channels.get_mut(topic).expect("added above");
        *sequence += 1;
        let header = MessageHeader {
            channel_id: *channel,
            sequence: *sequence,
            log_time: times.0,
            publish_time: times.1,
        };
        self.writer
            .write_to_known_channel(&header, &message.to_cdr())?;
        Ok(())
    }
}

/// Writes the bag.
pub fn run(args: &Ros2BagArgs) -> Result<Written> {
    let namespace = pwf_ros2::fully_qualified(&args.namespace)?;
    let file = match std::fs::File::create_new(&args.out) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            bail!(
                "{} exists: pwf never overwrites a file; give another --out",
                args.out.display()
            )
        }
        Err(e) => return Err(e).with_context(|| format!("creating {}", args.out.display())),
    };
    let writer = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("pwf ", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(file))?;
    let mut bag = Bag {
        writer,
        schemas: HashMap::new(),
        channels: HashMap::new(),
    };
    let mut to_ros = ToRos::new(&namespace);
    let mut written = Written::default();
    for path in &args.files {
        let mut failed = None;
        pwf_recorder::read::for_each_message(path, |message| {
            if failed.is_some() {
                return;
            }
            // A type this build does not know is a lab's own: left out.
            let Ok(sample) = AnySample::decode(&message.schema, &message.data) else {
                written.left_out += 1;
                return;
            };
            let outputs = to_ros.convert(&message.topic, sample);
            if outputs.is_empty() {
                written.left_out += 1;
            }
            for output in outputs {
                let times = (message.log_time_ns, message.publish_time_ns);
                match bag.write(&output.topic, &output.message, times) {
                    Ok(()) => written.messages += 1,
                    Err(e) => failed = Some(e),
                }
            }
        })
        .with_context(|| format!("reading {}", path.display()))?;
        if let Some(e) = failed {
            return Err(e).with_context(|| format!("writing {}", args.out.display()));
        }
    }
    written.topics = bag.channels.len();
    bag.writer.finish()?;
    Ok(written)
}
