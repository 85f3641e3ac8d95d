//! The agent runtime: what every pwf agent is, whatever it senses.
//!
//! An [`Agent`] owns one Zenoh session. Starting it declares the agent's
//! `@info` queryable, which answers the manifest with live per-stream
//! counters, and `@time`, which answers its capture clock for offset
//! measurements ([`crate::clock`]); [`Agent::announce`] then declares its liveliness token
//! (`pwf/<rig>/@live/<agent>`) once everything it serves is up. Streams are
//! declared with [`Agent::stream`]: each is a zenoh-ext advanced publisher
//! with a history cache and sample-miss heartbeats, so an advanced subscriber
//! (the recorder) detects what it missed and recovers it from the cache
//! instead of losing it silently. Lossless streams are reliable with
//! congestion control *Block*: a slow subscriber slows the publisher rather
//! than dropping data.
//!
//! [`shutdown_signal`] resolves on SIGINT or SIGTERM; agents finish their
//! current step, drop their publishers and close the session.

use std::marker::PhantomData;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pwf_protocol::keys::{liveliness_key, AgentName, ControlKey, RigName, StreamKey};
use pwf_protocol::messages::{AgentInfo, CommandReply, Message, StreamInfo};
use pwf_protocol::{codec, schema, Sample};
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::query::{Query, Queryable};
use zenoh::Session;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

use crate::clock;
use crate::connect::ConnectArgs;
use crate::error::{Error, Result};
use crate::input::Input;

/// How much of its past a stream keeps for subscribers that missed some:
/// longer than a router restart or a short network partition.
pub const HISTORY_S: f64 = 10.0;
/// Fewest samples a stream keeps, whatever its rate (on-demand streams).
pub const MIN_HISTORY_SAMPLES: usize = 256;
/// Most samples a stream keeps: a deeper cache costs publish throughput
/// (see `pwf bench fabric`) and memory.
pub const MAX_HISTORY_SAMPLES: usize = 10_000;

/// How often publishers announce their last sequence number, so a
/// subscriber notices a loss even when no newer sample follows it.
pub const MISS_HEARTBEAT: Duration = Duration::from_millis(500);

/// How long a closing agent stays up after its last sample: two
/// heartbeats, for a subscriber to notice and recover what it missed.
pub const CLOSE_LINGER: Duration = Duration::from_millis(2 * MISS_HEARTBEAT.as_millis() as u64);

/// The Zenoh encoding of samples of type `T`: CBOR with its schema name.
pub fn encoding_of<T: Message>() -> Encoding {
    Encoding::APPLICATION_CBOR.with_schema(T::wire_schema())
}

/// What a stream promises: its nominal rate, units and whether it may drop.
#[derive(Debug, Clone)]
pub struct StreamSpec {
    /// Nominal rate in Hz, 0 for on-demand.
    pub rate_hz: f64,
    /// Units of the values, free text for the manifest.
    pub units: &'static str,
    /// Reliable + Block: never dropped (arm state, audio, events).
    pub lossless: bool,
}

impl StreamSpec {
    /// Samples of history the stream keeps: [`HISTORY_S`] at its rate,
    /// within [`MIN_HISTORY_SAMPLES`]..=[`MAX_HISTORY_SAMPLES`].
    pub fn history_samples(&self) -> usize {
        ((self.rate_hz * HISTORY_S).ceil() as usize).clamp(MIN_HISTORY_SAMPLES, MAX_HISTORY_SAMPLES)
    }
}

/// A running agent: one Zenoh session on the rig.
pub struct Agent {
    session: Session,
    rig: RigName,
    name: AgentName,
    manifest: Arc<Manifest>,
    token: Mutex<Option<zenoh::liveliness::LivelinessToken>>,
    /// The capture clock's shift from the system clock (tests only).
    clock_skew_ns: i64,
}

struct Manifest {
    info: Mutex<AgentInfo>,
    counters: Mutex<Vec<Arc<AtomicU64>>>,
    inputs: Mutex<Vec<Input>>,
}

impl Manifest {
    fn snapshot(&self) -> AgentInfo {
        let mut info = self.info.lock().expect("manifest lock").clone();
        let counters = self.counters.lock().expect("manifest lock");
        for (stream, counter) in info.streams.iter_mut().zip(counters.iter()) {
            stream.published = counter.load(Ordering::Relaxed);
        }
        info.inputs = self
            .inputs
            .lock()
            .expect("manifest lock")
            .iter()
            .map(Input::info)
            .collect();
        info
    }
}

impl Agent {
    /// Opens the session and declares `@info`; `name` is validated.
    pub async fn start(
        connect: &ConnectArgs,
        name: &str,
        kind: &str,
        backend: &str,
    ) -> Result<Self> {
        Self::start_as(connect, AgentName::new(name)?, kind, backend).await
    }

    /// [`Agent::start`] under an already-validated (or reserved) name.
    pub async fn start_as(
        connect: &ConnectArgs,
        name: AgentName,
        kind: &str,
        backend: &str,
    ) -> Result<Self> {
        let rig = connect.rig.clone();
        let session = zenoh::open(connect.zenoh_config()?)
            .await
            .map_err(Error::zenoh(format!(
                "opening Zenoh session for agent {name}"
            )))?;
        let manifest = Arc::new(Manifest {
            info: Mutex::new(AgentInfo {
                name: name.to_string(),
                kind: kind.to_owned(),
                backend: backend.to_owned(),
                version: env!("CARGO_PKG_VERSION").to_owned(),
                host: host_name(),
                pid: std::process::id(),
                session: session.zid().to_string(),
                streams: Vec::new(),
                inputs: Vec::new(),
                calibration: Default::default(),
            }),
            counters: Mutex::new(Vec::new()),
            inputs: Mutex::new(Vec::new()),
        });
        let info_manifest = manifest.clone();
        let info_key = ControlKey::Info.key(&rig, &name);
        let reply_key = info_key.clone();
        session
            .declare_queryable(&info_key)
            .callback(move |query| {
                let info = info_manifest.snapshot();
                let payload = codec::encode(&Sample {
                    seq: 0,
                    t_ns: pwf_protocol::time::now_ns(),
                    body: info,
                });
                reply_in_background(
                    query,
                    reply_key.clone(),
                    payload,
                    encoding_of::<AgentInfo>(),
                );
            })
            .background()
            .await
            .map_err(Error::zenoh(format!("declaring {info_key}")))?;
        let clock_skew_ns = connect.clock_skew_ns();
        clock::serve(&session, ControlKey::Time.key(&rig, &name), clock_skew_ns).await?;
        Ok(Self {
            session,
            rig,
            name,
            manifest,
            token: Mutex::new(None),
            clock_skew_ns,
        })
    }

    /// Declares the liveliness token: the agent is up and serving. Call it
    /// once every stream and queryable is declared, so whoever waits for
    /// the token (the conductor, `pwf ls`) finds them all answering.
    pub async fn announce(&self) -> Result<()> {
        let token = self
            .session
            .liveliness()
            .declare_token(liveliness_key(&self.rig, &self.name))
            .await
            .map_err(Error::zenoh(format!(
                "declaring liveliness of {}",
                self.name
            )))?;
        *self.token.lock().expect("token lock") = Some(token);
        Ok(())
    }

    /// The agent's Zenoh session, for what the runtime does not wrap.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The rig this agent is part of.
    pub fn rig(&self) -> &RigName {
        &self.rig
    }

    /// The agent's name.
    pub fn name(&self) -> &AgentName {
        &self.name
    }

    /// Adds a calibration or configuration entry to the manifest.
    pub fn calibrate(&self, key: &str, value: impl ToString) {
        let mut info = self.manifest.info.lock().expect("manifest lock");
        info.calibration.insert(key.to_owned(), value.to_string());
    }

    /// Declares a stream `pwf/<rig>/<agent>/<stream>` of samples of type `T`.
    pub async fn stream<T: Message>(&self, stream: &str, spec: StreamSpec) -> Result<Stream<T>> {
        let key = StreamKey::new(self.rig.clone(), self.name.clone(), stream)?.to_string();
        self.stream_on_key(key, spec).await
    }

    /// Declares a stream on a rig-level key such as `pwf/<rig>/events`.
    pub async fn stream_on_key<T: Message>(
        &self,
        key: String,
        spec: StreamSpec,
    ) -> Result<Stream<T>> {
        Ok(Stream {
            raw: self
                .raw_stream(
                    key,
                    &T::wire_schema(),
                    Some(schema::json_schema::<T>()),
                    spec,
                )
                .await?,
            last_len: AtomicUsize::new(0),
            clock_skew_ns: self.clock_skew_ns,
            _type: PhantomData,
        })
    }

    /// Declares a stream of already-encoded samples of schema `schema`
    /// (`pwf.<Type>/<major>`), whose JSON Schema, if known, the manifest
    /// gives: what replay uses to republish recorded bytes.
    pub async fn raw_stream(
        &self,
        key: String,
        schema: &str,
        json_schema: Option<String>,
        spec: StreamSpec,
    ) -> Result<RawStream> {
        let congestion = if spec.lossless {
            CongestionControl::Block
        } else {
            CongestionControl::Drop
        };
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .encoding(Encoding::APPLICATION_CBOR.with_schema(schema))
            .reliability(Reliability::Reliable)
            .congestion_control(congestion)
            .cache(CacheConfig::default().max_samples(spec.history_samples()))
            .sample_miss_detection(MissDetectionConfig::default().heartbeat(MISS_HEARTBEAT))
            .publisher_detection()
            .await
            .map_err(Error::zenoh(format!("declaring publisher on {key}")))?;
        let published = Arc::new(AtomicU64::new(0));
        let mut info = self.manifest.info.lock().expect("manifest lock");
        info.streams.push(StreamInfo {
            key: key.clone(),
            schema: schema.to_owned(),
            rate_hz: spec.rate_hz,
            units: spec.units.to_owned(),
            lossless: spec.lossless,
            published: 0,
            json_schema,
        });
        self.manifest
            .counters
            .lock()
            .expect("manifest lock")
            .push(published.clone());
        Ok(RawStream {
            publisher,
            key,
            published,
        })
    }

    /// Counters for what the agent receives from `source` (of type `kind`)
    /// outside the fabric, listed in the manifest.
    pub fn input(&self, source: &str, kind: &str) -> Input {
        let input = Input::new(source, kind);
        self.manifest
            .inputs
            .lock()
            .expect("manifest lock")
            .push(input.clone());
        input
    }

    /// Declares one of the agent's control queryables (`@cmd`, `@tick`).
    pub async fn control(
        &self,
        control: ControlKey,
    ) -> Result<Queryable<FifoChannelHandler<Query>>> {
        let key = control.key(&self.rig, &self.name);
        self.session
            .declare_queryable(&key)
            .await
            .map_err(Error::zenoh(format!("declaring {key}")))
    }

    /// Replies to a query on one of this agent's control queryables. The
    /// reply carries the agent's own key, so a caller that asked many agents
    /// at once (`pwf/<rig>/*/@tick`) knows who answered.
    pub async fn reply(
        &self,
        query: &Query,
        control: ControlKey,
        body: &CommandReply,
    ) -> Result<()> {
        let key = control.key(&self.rig, &self.name);
        query
            .reply(key.clone(), codec::encode(body))
            .encoding(encoding_of::<CommandReply>())
            .await
            .map_err(Error::zenoh(format!("replying on {key}")))
    }

    /// The `Status` reply: samples published so far, per stream key.
    pub fn status(&self) -> CommandReply {
        let info = self.manifest.snapshot();
        CommandReply {
            ok: true,
            end_ns: None,
            counts: info
                .streams
                .into_iter()
                .map(|s| (s.key, s.published))
                .collect(),
            detail: None,
            instances: Default::default(),
            goal: None,
            backlog: None,
        }
    }

    /// Closes the session: the liveliness token and every declaration go.
    /// An agent that published lingers [`CLOSE_LINGER`] first, so that a
    /// subscriber still missing its last samples (which the next heartbeat
    /// tells it) recovers them from the history cache: without it, the
    /// samples published in the instant before a stop are lost.
    pub async fn close(self) -> Result<()> {
        let published = {
            let counters = self.manifest.counters.lock().expect("manifest lock");
            counters.iter().any(|c| c.load(Ordering::Relaxed) > 0)
        };
        if published {
            tokio::time::sleep(CLOSE_LINGER).await;
        }
        self.session
            .close()
            .await
            .map_err(Error::zenoh(format!("closing session of {}", self.name)))
    }
}

/// Replies to a query with a CBOR payload on `key` (the queryable's own
/// key, so a query to `pwf/<rig>/*/@info` learns who answered), from a
/// task, so callbacks never block.
pub fn reply_in_background(query: Query, key: String, payload: Vec<u8>, encoding: Encoding) {
    let send = async move {
        if let Err(e) = query.reply(key, payload).encoding(encoding).await {
            tracing::warn!("reply failed: {e}");
        }
    };
    match tokio::runtime::Handle::try_current() {
        Ok(handle) => {
            handle.spawn(send);
        }
        Err(_) => tracing::warn!("no runtime to reply on"),
    }
}

/// One stream of typed samples with its own sequence counter.
pub struct Stream<T> {
    raw: RawStream,
    /// Size of the last encoded sample: the next buffer's capacity.
    last_len: AtomicUsize,
    /// Added to every capture time (the agent's clock skew, tests only).
    clock_skew_ns: i64,
    _type: PhantomData<fn(&T)>,
}

impl<T: Message> Stream<T> {
    /// Publishes `body` captured at `t_ns`, with the next sequence number.
    pub async fn publish(&self, t_ns: i64, body: &T) -> Result<()> {
        let seq = self.raw.published();
        let capacity = self.last_len.load(Ordering::Relaxed) + 64;
        let t_ns = t_ns + self.clock_skew_ns;
        let payload = codec::encode_with_capacity(&Sample { seq, t_ns, body }, capacity);
        self.last_len.store(payload.len(), Ordering::Relaxed);
        self.raw.put(payload).await
    }

    /// Samples published so far.
    pub fn published(&self) -> u64 {
        self.raw.published()
    }

    /// The stream's key.
    pub fn key(&self) -> &str {
        &self.raw.key
    }
}

/// A stream of pre-encoded payloads, published as they are.
pub struct RawStream {
    publisher: AdvancedPublisher<'static>,
    key: String,
    published: Arc<AtomicU64>,
}

impl RawStream {
    /// Publishes one encoded sample.
    pub async fn put(&self, payload: Vec<u8>) -> Result<()> {
        self.publisher
            .put(payload)
            .await
            .map_err(Error::zenoh(format!("publishing on {}", self.key)))?;
        self.published.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// Payloads published so far.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }
}

/// Resolves when the process receives SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).expect("installing SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("installing SIGINT handler");
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
}

/// This machine's host name, as agents report it in their manifest.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_owned())
        .unwrap_or_else(|_| "unknown".to_owned())
}
