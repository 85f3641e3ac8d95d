//! The analyzer's latency: from each trial's `TrialEnd` to its features,
//! and the wait for the features of every trial.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use pwf_protocol::keys::RigName;

use super::drain::{status, StallWatch, STALL_TIMEOUT};

/// Waits until the analyzer has published the features of `trials` trials.
pub async fn await_features(session: &zenoh::Session, rig: &RigName, trials: usize) -> Result<()> {
    let key = format!("pwf/{rig}/analyzer/features");
    let mut watch = StallWatch::new();
    loop {
        let published = status(session, rig, "analyzer")
            .await?
            .get(&key)
            .copied()
            .unwrap_or(0);
        if published as usize >= trials {
            return Ok(());
        }
        if watch.stalled(published) {
            bail!(
                "the analyzer published features for {published} of {trials} trials, \
                 and none for {STALL_TIMEOUT:?}"
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Times each trial from its `TrialEnd` event to the analyzer's features,
/// as this process receives both.
pub struct AnalyzerLatency {
    seen: std::sync::Arc<std::sync::Mutex<TrialTimes>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

#[derive(Default)]
struct TrialTimes {
    ended: BTreeMap<String, Instant>,
    latency_ms: Vec<f64>,
}

impl AnalyzerLatency {
    /// Starts watching the rig's events and the analyzer's features.
    pub async fn watch(session: &zenoh::Session, rig: &RigName) -> Result<Self> {
        use pwf_protocol::codec::decode;
        use pwf_protocol::messages::{Event, EventKind, TrialFeatures};
        let seen = std::sync::Arc::new(std::sync::Mutex::new(TrialTimes::default()));
        let ends = seen.clone();
        let events = session
            .declare_subscriber(rig.events_key())
            .callback(move |sample| {
                if let Ok(event) = decode::<Event>(&sample.payload().to_bytes()) {
                    if let (EventKind::TrialEnd, Some(trial)) = (event.body.kind, event.body.trial)
                    {
                        let mut times = ends.lock().expect("latency lock");
                        times.ended.insert(trial.id, Instant::now());
                    }
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to events: {e}"))?;
        let done = seen.clone();
        let features = session
            .declare_subscriber(format!("pwf/{rig}/analyzer/features"))
            .callback(move |sample| {
                let now = Instant::now();
                if let Ok(features) = decode::<TrialFeatures>(&sample.payload().to_bytes()) {
                    let mut times = done.lock().expect("latency lock");
                    if let Some(ended) = times.ended.remove(&features.body.trial.id) {
                        times
                            .latency_ms
                            .push(now.duration_since(ended).as_secs_f64() * 1e3);
                    }
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to features: {e}"))?;
        Ok(Self {
            seen,
            _subscribers: vec![events, features],
        })
    }

    /// Each trial's latency seen so far, ms.
    pub fn finish(self) -> Vec<f64> {
        std::mem::take(&mut self.seen.lock().expect("latency lock").latency_ms)
    }
}

/// `p50 … p99 … max … ms over N trials`, or nothing without trials.
pub fn latency_line(latency_ms: &[f64]) -> Option<String> {
    if latency_ms.is_empty() {
        return None;
    }
    let mut sorted = latency_ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let at = |q: f64| crate::bench::percentile(&sorted, q);
    Some(format!(
        "TrialEnd → features p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms over {} trials",
        at(0.5),
        at(0.99),
        sorted[sorted.len() - 1],
        sorted.len()
    ))
}
