//! One ROS 2 topic, subscribed on Zenoh: decoded messages with their
//! capture time, and the topic's counts in the agent's manifest.
//!
//! The subscriber is zenoh-ext's advanced one with history: a ROS
//! publisher whose QoS is transient local (an AudioInfo, say) keeps its
//! last messages in a cache, which rmw_zenoh serves the way zenoh-ext
//! does, so a bridge started after it still gets them.

use anyhow::Result;
use pwf_agent::{Agent, Input};
use pwf_ros2::{Attachment, KeyFormat, RosMessage};
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::sample::Sample;
use zenoh_ext::{AdvancedSubscriber, AdvancedSubscriberBuilderExt, HistoryConfig};

use super::sequence::{Seen, Sequences};

/// Messages a topic's subscriber holds for the bridge: 10 s of a 1 kHz
/// topic. When it is full, Zenoh waits rather than drop.
const QUEUE: usize = 10_000;

/// What the manifest says of a ros2dds topic's counts.
const NO_SEQUENCE: &str = "zenoh-bridge-ros2dds sends no sequence numbers: \
                           losses before pwf cannot be counted";

/// A decoded message and when it was captured.
#[derive(Debug)]
pub struct Received<T> {
    /// The message.
    pub message: T,
    /// The rmw_zenoh publisher's source time, ns since the epoch.
    pub source_ns: Option<i64>,
}

/// Capture time: `stamp` (a header's; 0 is unset), else the publisher's
/// source time, else now.
pub fn capture_ns(stamp: Option<pwf_ros2::msg::Time>, source_ns: Option<i64>) -> i64 {
    stamp
        .map(|s| s.to_ns())
        .filter(|t| *t != 0)
        .or(source_ns)
        .unwrap_or_else(pwf_protocol::time::now_ns)
}

/// A subscription to one topic of type `T`.
pub struct Topic<T> {
    name: String,
    subscriber: AdvancedSubscriber<FifoChannelHandler<Sample>>,
    input: Input,
    sequences: Option<Sequences>,
    _type: std::marker::PhantomData<fn() -> T>,
}

impl<T: RosMessage> Topic<T> {
    /// Subscribes to `name` (fully qualified) in `format`, counted in
    /// `agent`'s manifest.
    pub async fn subscribe(agent: &Agent, format: KeyFormat, name: &str) -> Result<Self> {
        let key = format.subscription_key(name, T::TYPE);
        let subscriber = agent
            .session()
            .declare_subscriber(&key)
            .history(HistoryConfig::default().detect_late_publishers())
            .with(FifoChannel::new(QUEUE))
            .await
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
        let input = agent.input(name, T::TYPE);
        let sequences = match format {
            KeyFormat::RmwZenoh { .. } => Some(Sequences::default()),
            KeyFormat::Ros2Dds => {
                input.note(NO_SEQUENCE);
                None
            }
        };
        Ok(Self {
            name: name.to_owned(),
            subscriber,
            input,
            sequences,
            _type: std::marker::PhantomData,
        })
    }

    /// The topic's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The topic's counters.
    pub fn input(&self) -> Input {
        self.input.clone()
    }

    /// Counts a message that decoded but could not be used.
    pub fn unusable(&self, why: impl ToString) {
        self.input.malformed(why);
    }

    /// The next message that decodes; malformed ones are counted and
    /// skipped. `None` once the subscription is closed.
    pub async fn next(&mut self) -> Option<Received<T>> {
        loop {
            let sample = self.subscriber.recv_async().await.ok()?;
            self.input.received();
            let source_ns = self.account(&sample);
            match pwf_ros2::decode::<T>(&sample.payload().to_bytes(), T::TYPE) {
                Ok(message) => return Some(Received { message, source_ns }),
                Err(e) => self.input.malformed(e),
            }
        }
    }

    /// Counts what the attachment says was lost; its source time.
    fn account(&mut self, sample: &Sample) -> Option<i64> {
        let sequences = self.sequences.as_mut()?;
        let Some(bytes) = sample.attachment() else {
            self.input
                .note("a sample came without rmw_zenoh's attachment");
            return None;
        };
        match Attachment::from_bytes(&bytes.to_bytes()) {
            Ok(attachment) => {
                match sequences.see(attachment.gid, attachment.sequence) {
                    Seen::InOrder => {}
                    Seen::Gap(n) => self.input.missed(n),
                    Seen::Repeat => self.input.note(format!(
                        "sequence number {} came again or late",
                        attachment.sequence
                    )),
                }
                Some(attachment.source_ns)
            }
            Err(e) => {
                self.input.note(e);
                None
            }
        }
    }
}
