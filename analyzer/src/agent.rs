//! The live analyzer agent: `pwf agent analyzer`.
//!
//! It subscribes to the conductor's events, the arm's state and each
//! microphone's audio through zenoh-ext advanced subscribers (so it gets
//! publishers' history when it joins late and recovers what it missed),
//! feeds them to a [`Collector`], and publishes each trial's
//! [`TrialFeatures`] on `pwf/<rig>/analyzer/features` as soon as the trial
//! has ended and its data is in. A trial whose data is still incomplete
//! `--settle-ms` after its end is published anyway, the missing parts
//! marked. Malformed samples are counted and logged, never fatal.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use pwf_agents::connect::ConnectArgs;
use pwf_agents::runtime::{self, query_body, Agent, Stream, StreamSpec};
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::keys::{AgentName, ControlKey};
use pwf_protocol::messages::{Command, CommandReply, TrialFeatures};
use tokio::sync::mpsc;
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};

use crate::features::{Extractor, FeatureConfig};
use crate::pca::Pca;
use crate::sources::{Source, SourceArgs};
use crate::trial::{Collector, TrialData};

/// Options of `pwf agent analyzer`.
#[derive(Debug, Clone, clap::Args)]
pub struct AnalyzerArgs {
    #[command(flatten)]
    pub sources: SourceArgs,
    /// A PCA model (from `pwf features`) to project `A_play` with.
    #[arg(long, value_name = "FILE")]
    pub pca: Option<PathBuf>,
    /// How long after a trial ends to wait for late data before publishing
    /// it with the missing parts marked, ms.
    #[arg(long, default_value_t = 2000)]
    pub settle_ms: u64,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// One received payload, on its way from a subscriber callback to the loop.
struct Received {
    source: Source,
    key: String,
    encoding: String,
    payload: Vec<u8>,
}

/// The analyzer's state between samples.
struct Analyzer {
    collector: Collector,
    extractor: Extractor,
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
            .and_then(|sample| self.collector.feed(&received.source, sample));
        if let Err(e) = fed {
            self.malformed += 1;
            tracing::warn!(
                "ignoring a sample on {} ({} so far): {e}",
                received.key,
                self.malformed
            );
        }
    }

    /// Publishes every trial that is complete, or has waited long enough.
    async fn publish_ready(&mut self) -> Result<()> {
        let now = Instant::now();
        for id in self.collector.waiting() {
            self.ended_at.entry(id).or_insert(now);
        }
        for window in self.collector.take_complete_windows() {
            self.extractor.work_ahead(&window);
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
            let started = Instant::now();
            let features = self.extractor.compute(&data);
            tracing::info!(
                "trial {}: features in {:.1} ms",
                data.trial.id,
                started.elapsed().as_secs_f64() * 1e3
            );
            for gap in &features.missing {
                tracing::warn!(
                    "trial {}: {} missing: {}",
                    data.trial.id,
                    gap.feature,
                    gap.reason
                );
            }
            self.features.publish(data.end_ns, &features).await?;
        }
        Ok(())
    }
}

/// Runs the analyzer until SIGINT/SIGTERM.
pub async fn run(args: AnalyzerArgs) -> Result<()> {
    let sources = args.sources.sources()?;
    let pca = match &args.pca {
        Some(path) => Some(Pca::load(path)?),
        None => None,
    };
    let agent = Agent::start_as(&args.connect, AgentName::analyzer(), "analyzer", "pwf").await?;
    agent.calibrate("arm", &sources.arm);
    agent.calibrate("mics", sources.mics.join(","));
    agent.calibrate(
        "a_play",
        "MFCC mean and std over frames, per mic × push/grasp/release",
    );
    if let Some(path) = &args.pca {
        agent.calibrate("pca", path.display());
    }
    let features = agent
        .stream::<TrialFeatures>(
            "features",
            StreamSpec {
                rate_hz: 0.0,
                units: "m (P), dB-scaled MFCC (A_play)",
                lossless: true,
            },
        )
        .await?;

    let (tx, mut rx) = mpsc::unbounded_channel::<Received>();
    let mut subscribers = Vec::new();
    for (key, source) in sources.keys(agent.rig()) {
        let tx = tx.clone();
        let subscriber = agent
            .session()
            .declare_subscriber(&key)
            .history(HistoryConfig::default().detect_late_publishers())
            .recovery(RecoveryConfig::default().heartbeat())
            .subscriber_detection()
            .callback(move |sample| {
                let _ = tx.send(Received {
                    source: source.clone(),
                    key: sample.key_expr().as_str().to_owned(),
                    encoding: sample.encoding().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                });
            })
            .await
            .map_err(|e| anyhow!("subscribing to {key}: {e}"))?;
        subscribers.push(subscriber);
    }
    drop(tx);
    let commands = agent.control(ControlKey::Cmd).await?;
    agent.announce().await?;

    let mut analyzer = Analyzer {
        collector: Collector::new(sources.mics.clone()),
        extractor: Extractor::new(FeatureConfig {
            pca,
            ..FeatureConfig::default()
        }),
        features,
        ended_at: HashMap::new(),
        settle: Duration::from_millis(args.settle_ms),
        malformed: 0,
    };
    let mut deadline_check = tokio::time::interval(Duration::from_millis(50));
    let shutdown = runtime::shutdown_signal();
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
                analyzer.publish_ready().await?;
            }
            _ = deadline_check.tick() => analyzer.publish_ready().await?,
            query = commands.recv_async() => {
                let query = query.map_err(|e| anyhow!("command queryable closed: {e}"))?;
                let reply = match query_body::<Command>(&query) {
                    Ok(Command::Status) => {
                        let mut status = agent.status();
                        status.detail = Some(format!(
                            "{} trials waiting for data, {} malformed samples",
                            analyzer.ended_at.len(),
                            analyzer.malformed
                        ));
                        status
                    }
                    Ok(other) => CommandReply::refused(format!("the analyzer does not take {other:?}")),
                    Err(e) => CommandReply::refused(format!("{e:#}")),
                };
                agent.reply(&query, ControlKey::Cmd, &reply).await?;
            }
        }
    }
    drop(subscribers);
    agent.close().await.context("closing the analyzer")
}
