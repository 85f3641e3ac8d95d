//! The live analyzer agent: `pwf agent analyzer`.
//!
//! It subscribes to the conductor's events, the arm's state and each
//! microphone's audio through zenoh-ext advanced subscribers (so it gets
//! publishers' history when it joins late and recovers what it missed),
//! feeds them to a [`Collector`], and publishes each trial's
//! [`TrialFeatures`] on `pwf/<rig>/analyzer/features` as soon as the trial
//! has ended and its data is in. The features are computed on a
//! [`Worker`] thread (a long cut's MFCC takes seconds), so the loop keeps
//! taking samples and commands meanwhile. A trial whose data is still incomplete
//! `--settle-ms` after its end is published anyway, the missing parts
//! marked. Malformed samples are counted and logged, never fatal.
//!
//! Given trained models (`--models DIR`, written by `pwf eval`), it also
//! embeds every image of the overhead camera on a worker thread
//! ([`crate::embedding`]) and publishes each embedding on
//! `pwf/<rig>/analyzer/embedding/<modality>` as soon as it is computed, and
//! each trial's food, hardness and juiciness predictions on
//! `pwf/<rig>/analyzer/predictions` once its image is paired with it
//! ([`crate::captures`]).

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use pwf_agent::connect::ConnectArgs;
use pwf_agent::serve::query_body;
use pwf_agent::{shutdown_signal, Agent, Stream, StreamSpec};
use pwf_embed::live::{Card, LiveModels};
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::keys::{AgentName, ControlKey};
use pwf_protocol::messages::{
    Command, CommandReply, Embedding, Prediction, Trial, TrialFeatures, TrialKind, TrialPredictions,
};
use tokio::sync::mpsc;
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

use crate::captures::{Paired, Pairing};
use crate::embedding::{self, Embedded, EncodedImage};
use crate::features::{Extractor, FeatureConfig};
use crate::pca::Pca;
use crate::sources::{Source, SourceArgs};
use crate::trial::{Collector, TrialData, WindowData};
use crate::worker::Worker;

/// Options of `pwf agent analyzer`.
#[derive(Debug, Clone, clap::Args)]
pub struct AnalyzerArgs {
    #[command(flatten)]
    pub sources: SourceArgs,
    /// A PCA model (from `pwf features`) to project `A_play` with.
    #[arg(long, value_name = "FILE")]
    pub pca: Option<PathBuf>,
    /// A PCA model (from `pwf features`) to project `A_cut` with.
    #[arg(long, value_name = "FILE")]
    pub cut_pca: Option<PathBuf>,
    /// How long after a trial ends to wait for late data before publishing
    /// it with the missing parts marked, ms.
    #[arg(long, default_value_t = 2000)]
    pub settle_ms: u64,
    /// Trained models (a directory `pwf eval` wrote): embed every overhead
    /// image and predict each trial's food, hardness and juiciness.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// The overhead camera agent whose images are embedded.
    #[arg(long, default_value = "cam-overhead")]
    pub camera: String,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// One received payload, on its way from a subscriber callback to the loop.
struct Received {
    source: Source,
    /// The publisher instance: its Zenoh session id, if the sample says.
    publisher: String,
    key: String,
    encoding: String,
    payload: Vec<u8>,
}

/// The live embeddings' outputs and the images waiting for their trials.
struct LiveOutputs {
    camera: String,
    trunk: String,
    input_size: u32,
    /// Each head's metric and stream, in the card's order.
    heads: Vec<(String, Stream<Embedding>)>,
    predictions: Stream<TrialPredictions>,
    pairing: Pairing<Embedded>,
    /// Trials paired with their image, to publish.
    paired: Vec<(Trial, Embedded)>,
    embedded: u64,
}

/// A lossless stream of a sample now and then (per trial, per image).
fn per_trial(units: &'static str) -> StreamSpec {
    StreamSpec {
        rate_hz: 0.0,
        units,
        lossless: true,
    }
}

impl LiveOutputs {
    /// Declares a stream per head of `card` and the predictions' stream.
    async fn declare(agent: &Agent, card: &Card, camera: &str) -> Result<Self> {
        agent.calibrate("trunk", format!("{} at {} px", card.trunk, card.input_size));
        let mut heads = Vec::new();
        for head in &card.heads {
            let key = format!("embedding/{}", head.key);
            let stream = agent
                .stream::<Embedding>(&key, per_trial("embedding (unitless)"))
                .await?;
            heads.push((head.metric.clone(), stream));
        }
        let predictions = agent
            .stream::<TrialPredictions>("predictions", per_trial("class and softmax probability"))
            .await?;
        Ok(Self {
            camera: camera.to_owned(),
            trunk: card.trunk.to_string(),
            input_size: card.input_size,
            heads,
            predictions,
            pairing: Pairing::default(),
            paired: Vec::new(),
            embedded: 0,
        })
    }

    fn take_paired(&mut self, paired: Paired<Embedded>) {
        for id in paired.unmatched {
            tracing::warn!(
                "trial {id}: no {} image within capture_before; no predictions",
                self.camera
            );
        }
        self.paired.extend(paired.pairs);
    }

    /// Publishes an image's embeddings, and pairs it with its trial.
    async fn embedded(&mut self, embedded: Embedded) -> Result<()> {
        for ((metric, stream), values) in self.heads.iter().zip(&embedded.embeddings) {
            let body = Embedding {
                metric: metric.clone(),
                camera: self.camera.clone(),
                image_seq: embedded.seq,
                trunk: self.trunk.clone(),
                input_size: self.input_size,
                values: values.clone(),
                inference_ms: embedded.inference_ms,
            };
            stream.publish(embedded.t_ns, &body).await?;
        }
        self.embedded += 1;
        tracing::debug!(
            "image {}: embedded in {:.1} ms",
            embedded.seq,
            embedded.inference_ms
        );
        let paired = self.pairing.image(embedded.t_ns, embedded);
        self.take_paired(paired);
        self.publish_paired().await
    }

    async fn publish_paired(&mut self) -> Result<()> {
        for (trial, embedded) in std::mem::take(&mut self.paired) {
            let predictions = embedded
                .predictions
                .iter()
                .map(|p| Prediction {
                    task: p.task.clone(),
                    metric: p.metric.clone(),
                    class: p.class.clone(),
                    probability: p.probability,
                })
                .collect();
            let body = TrialPredictions {
                trial,
                image_seq: embedded.seq,
                predictions,
            };
            self.predictions.publish(embedded.t_ns, &body).await?;
        }
        Ok(())
    }
}

/// What the features' worker is given.
enum FeatureJob {
    /// An ended window of a trial still under way, to work out ahead.
    Ahead(WindowData),
    /// A trial to compute the features of.
    Trial(TrialData),
}

/// One trial's features, as the worker computed them.
struct Computed {
    trial_id: String,
    end_ns: i64,
    features: TrialFeatures,
    compute_ms: f64,
}

/// The features' worker: an [`Extractor`] on a thread of its own.
fn feature_worker(
    config: FeatureConfig,
    results: mpsc::UnboundedSender<Computed>,
) -> Worker<FeatureJob> {
    Worker::spawn("features", results, move || {
        let mut extractor = Extractor::new(config);
        move |job| match job {
            FeatureJob::Ahead(window) => {
                extractor.work_ahead(&window);
                None
            }
            FeatureJob::Trial(data) => {
                let started = Instant::now();
                let features = extractor.compute(&data);
                Some(Computed {
                    trial_id: data.trial.id,
                    end_ns: data.end_ns,
                    features,
                    compute_ms: started.elapsed().as_secs_f64() * 1e3,
                })
            }
        }
    })
}

/// Publishes a trial's features, with a warning per missing part.
async fn publish_features(stream: &Stream<TrialFeatures>, done: Computed) -> Result<()> {
    tracing::info!(
        "trial {}: features in {:.1} ms",
        done.trial_id,
        done.compute_ms
    );
    for gap in &done.features.missing {
        tracing::warn!(
            "trial {}: {} missing: {}",
            done.trial_id,
            gap.feature,
            gap.reason
        );
    }
    Ok(stream.publish(done.end_ns, &done.features).await?)
}

/// The analyzer's state between samples.
struct Analyzer {
    collector: Collector,
    live: Option<LiveOutputs>,
    worker: Worker<FeatureJob>,
    features: Stream<TrialFeatures>,
    /// When each waiting trial was first seen ended, for `--settle-ms`.
    ended_at: HashMap<String, Instant>,
    settle: Duration,
    malformed: u64,
}

impl Analyzer {
    fn take(&mut self, received: Received) {
        let fed = codec::schema_of_encoding(&received.encoding)
            .and_then(|schema| AnySample::decode(schema, &received.payload))
            .map_err(|e| e.to_string())
            .and_then(|sample| {
                if let (AnySample::Event(event), Some(live)) = (&sample, &mut self.live) {
                    // Embeddings are of the slices played, not of the cuts.
                    let cutting = event.body.trial.as_ref().map(|t| t.kind) == Some(TrialKind::Cut);
                    if !cutting {
                        let paired = live.pairing.event(event.t_ns, &event.body);
                        live.take_paired(paired);
                    }
                }
                self.collector
                    .feed(&received.source, &received.publisher, sample)
            });
        if let Err(e) = fed {
            self.malformed += 1;
            tracing::warn!(
                "ignoring a sample on {} ({} so far): {e}",
                received.key,
                self.malformed
            );
        }
    }

    /// Hands the worker every trial that is complete, or has waited long
    /// enough, and publishes the predictions paired since.
    async fn hand_out_ready(&mut self) -> Result<()> {
        let now = Instant::now();
        for id in self.collector.waiting() {
            self.ended_at.entry(id).or_insert(now);
        }
        for window in self.collector.take_complete_windows() {
            self.worker.send(FeatureJob::Ahead(window));
        }
        let mut ready: Vec<TrialData> = self.collector.take_complete();
        // Oldest first, so features go out in the order the trials ran.
        let overdue: Vec<String> = self
            .collector
            .waiting()
            .into_iter()
            .filter(|id| now.duration_since(self.ended_at[id]) >= self.settle)
            .collect();
        for id in overdue {
            if let Some(data) = self.collector.take_now(&id) {
                tracing::warn!("trial {id}: data still incomplete after {:?}", self.settle);
                ready.push(data);
            }
        }
        for data in ready {
            self.ended_at.remove(&data.trial.id);
            self.worker.send(FeatureJob::Trial(data));
        }
        if let Some(live) = &mut self.live {
            live.publish_paired().await?;
        }
        Ok(())
    }

    /// Takes what the embedding worker made of an image.
    async fn embedded(&mut self, result: Result<Embedded, String>) -> Result<()> {
        let live = self.live.as_mut().expect("a worker runs only with models");
        match result {
            Ok(embedded) => live.embedded(embedded).await?,
            Err(e) => {
                self.malformed += 1;
                tracing::warn!(
                    "ignoring an image of {} ({} malformed so far): {e}",
                    live.camera,
                    self.malformed
                );
            }
        }
        Ok(())
    }
}

/// An advanced subscriber to `key`: the publishers' history when the
/// analyzer joins late, and recovery of what it missed.
async fn subscribe(
    agent: &Agent,
    key: &str,
    callback: impl Fn(zenoh::sample::Sample) + Send + Sync + 'static,
) -> Result<zenoh_ext::AdvancedSubscriber<()>> {
    agent
        .session()
        .declare_subscriber(key)
        .history(HistoryConfig::default().detect_late_publishers())
        .recovery(RecoveryConfig::default().heartbeat())
        .subscriber_detection()
        .callback(callback)
        .await
        .map_err(|e| anyhow!("subscribing to {key}: {e}"))
}

/// Runs the analyzer until SIGINT/SIGTERM.
pub async fn run(args: AnalyzerArgs) -> Result<()> {
    let sources = args.sources.sources()?;
    let pca = args.pca.as_deref().map(Pca::load).transpose()?;
    let cut_pca = args.cut_pca.as_deref().map(Pca::load).transpose()?;
    let models = match &args.models {
        Some(dir) => Some(
            LiveModels::load(dir)
                .with_context(|| format!("loading models from {}", dir.display()))?,
        ),
        None => None,
    };
    let agent = Agent::start_as(&args.connect, AgentName::analyzer(), "analyzer", "pwf").await?;
    agent.calibrate("arm", &sources.arm);
    agent.calibrate("mics", sources.mics.join(","));
    agent.calibrate("cut_mics", sources.cut_mics.join(","));
    agent.calibrate(
        "a_play",
        "MFCC mean and std over frames, per mic × push/grasp/release",
    );
    agent.calibrate(
        "a_cut",
        "MFCC mean and std over frames, per cutting mic × cut",
    );
    for (name, path) in [("pca", &args.pca), ("cut_pca", &args.cut_pca)] {
        if let Some(path) = path {
            agent.calibrate(name, path.display());
        }
    }
    let features = agent
        .stream::<TrialFeatures>(
            "features",
            per_trial("m (P), dB-scaled MFCC (A_play, A_cut)"),
        )
        .await?;

    let (embedded_tx, mut embedded_rx) = mpsc::unbounded_channel();
    let (live, worker) = match (models, &args.models) {
        (Some(models), Some(dir)) => {
            agent.calibrate("models", dir.display());
            let live = LiveOutputs::declare(&agent, models.card(), &args.camera).await?;
            let worker = Worker::spawn("embedding", embedded_tx, move || {
                models.warm_up();
                move |image: EncodedImage| Some(embedding::embed(&models, &image))
            });
            (Some(live), Some(worker))
        }
        _ => (None, None),
    };

    let (tx, mut rx) = mpsc::unbounded_channel::<Received>();
    let mut subscribers = Vec::new();
    if let Some(worker) = &worker {
        let inbox = worker.inbox();
        let key = format!("pwf/{}/{}/color", agent.rig(), args.camera);
        subscribers.push(
            subscribe(&agent, &key, move |sample| {
                let _ = inbox.send(EncodedImage {
                    encoding: sample.encoding().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                });
            })
            .await?,
        );
    }
    for (key, source) in sources.keys(agent.rig()) {
        let tx = tx.clone();
        subscribers.push(
            subscribe(&agent, &key, move |sample| {
                let _ = tx.send(Received {
                    source: source.clone(),
                    publisher: sample
                        .source_info()
                        .map(|info| info.source_id().zid().to_string())
                        .unwrap_or_default(),
                    key: sample.key_expr().as_str().to_owned(),
                    encoding: sample.encoding().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                });
            })
            .await?,
        );
    }
    drop(tx);
    let commands = agent.control(ControlKey::Cmd).await?;
    agent.announce().await?;

    let (computed_tx, mut computed_rx) = mpsc::unbounded_channel();
    let config = FeatureConfig {
        pca,
        cut_pca,
        ..FeatureConfig::default()
    };
    let mut analyzer = Analyzer {
        collector: Collector::new(sources.clone()),
        live,
        worker: feature_worker(config, computed_tx),
        features,
        ended_at: HashMap::new(),
        settle: Duration::from_millis(args.settle_ms),
        malformed: 0,
    };
    let mut deadline_check = tokio::time::interval(Duration::from_millis(50));
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            received = rx.recv() => {
                let Some(received) = received else { break };
                analyzer.take(received);
                // Drain what else is queued before computing, so a burst
                // of samples costs one readiness check.
                while let Ok(more) = rx.try_recv() {
                    analyzer.take(more);
                }
                analyzer.hand_out_ready().await?;
            }
            _ = deadline_check.tick() => analyzer.hand_out_ready().await?,
            Some(done) = computed_rx.recv() => publish_features(&analyzer.features, done).await?,
            Some(result) = embedded_rx.recv() => analyzer.embedded(result).await?,
            query = commands.recv_async() => {
                let query = query.map_err(|e| anyhow!("command queryable closed: {e}"))?;
                let reply = match query_body::<Command>(&query) {
                    Ok(Command::Status) => {
                        let mut status = agent.status();
                        let embedded = analyzer
                            .live
                            .as_ref()
                            .map_or(String::new(), |live| format!(", {} images embedded", live.embedded));
                        status.detail = Some(format!(
                            "{} trials waiting for data, {} malformed samples{embedded}",
                            analyzer.ended_at.len(),
                            analyzer.malformed
                        ));
                        status
                    }
                    // An emergency stop is answered by every agent: nothing of the analyzer's moves.
                    Ok(Command::Stop | Command::Resume) => CommandReply::done(pwf_protocol::time::now_ns()),
                    Ok(other) => CommandReply::refused(format!("the analyzer does not take {other:?}")),
                    Err(e) => CommandReply::refused(format!("{e:#}")),
                };
                agent.reply(&query, ControlKey::Cmd, &reply).await?;
            }
        }
    }
    // What the workers have queued still goes out before the session closes.
    drop(subscribers);
    if let Some(worker) = worker {
        worker.finish();
        while let Ok(result) = embedded_rx.try_recv() {
            analyzer.embedded(result).await?;
        }
    }
    let Analyzer {
        worker, features, ..
    } = analyzer;
    worker.finish();
    while let Ok(done) = computed_rx.try_recv() {
        publish_features(&features, done).await?;
    }
    agent.close().await.context("closing the analyzer")
}
