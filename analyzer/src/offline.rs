//! Features from recordings: the live analyzer's pipeline run over recorded
//! messages in log order, so that `pwf features` on a run's MCAP gives the
//! features the analyzer published during it.
//!
//! Recordings are taken in the order given. A file whose capture times
//! continue the previous one (a split recording) continues its trials; one
//! that starts earlier (another run) starts afresh, after the previous
//! file's unfinished trials are handed out with what they have.

use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::TrialFeatures;

use crate::features::{Extractor, FeatureConfig};
use crate::sources::Sources;
use crate::trial::Collector;

/// Features of every trial in a set of recordings.
pub struct Offline {
    sources: Sources,
    collector: Collector,
    extractor: Extractor,
    latest_capture_ns: i64,
    features: Vec<TrialFeatures>,
    /// Messages of the sources that could not be decoded or were of the
    /// wrong type, with the reason of the first.
    pub refused: (u64, Option<String>),
}

impl Offline {
    /// Computes features from `sources` as `config` says.
    pub fn new(sources: Sources, config: FeatureConfig) -> Self {
        Self {
            collector: Collector::new(sources.mics.clone()),
            sources,
            extractor: Extractor::new(config),
            latest_capture_ns: i64::MIN,
            features: Vec::new(),
            refused: (0, None),
        }
    }

    /// Starts a file whose first message was captured at `first_capture_ns`.
    pub fn begin_file(&mut self, first_capture_ns: i64) {
        if first_capture_ns < self.latest_capture_ns {
            self.flush();
            self.collector = Collector::new(self.sources.mics.clone());
        }
    }

    /// Takes one recorded message; channels that are not sources are skipped.
    pub fn message(&mut self, topic: &str, schema: &str, data: &[u8]) {
        let Some(source) = self.sources.route(topic) else {
            return;
        };
        let fed = AnySample::decode(schema, data)
            .map_err(|e| e.to_string())
            .and_then(|sample| {
                self.latest_capture_ns = self.latest_capture_ns.max(sample.t_ns());
                self.collector.feed(&source, sample)
            });
        match fed {
            Ok(()) => {
                for data in self.collector.take_complete() {
                    self.features.push(self.extractor.compute(&data));
                }
            }
            Err(reason) => {
                self.refused.0 += 1;
                self.refused.1.get_or_insert(format!("{topic}: {reason}"));
            }
        }
    }

    /// Hands out the trials that ended but whose data never completed.
    fn flush(&mut self) {
        for data in self.collector.take_complete() {
            self.features.push(self.extractor.compute(&data));
        }
        for id in self.collector.waiting() {
            if let Some(data) = self.collector.take_now(&id) {
                self.features.push(self.extractor.compute(&data));
            }
        }
    }

    /// Every trial's features, in the order the trials ended.
    pub fn finish(mut self) -> Vec<TrialFeatures> {
        self.flush();
        self.features
    }
}
