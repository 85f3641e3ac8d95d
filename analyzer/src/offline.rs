//! Features from recordings: the live analyzer's pipeline run over recorded
//! messages in log order, so that `pwf features` on a run's MCAP gives the
//! features the analyzer published during it.
//!
//! Recordings are taken in the order given. A file whose capture times
//! continue the previous one (a split recording) continues its trials; one
//! that starts earlier (another run) starts afresh, after the previous
//! file's unfinished trials are handed out with what they have.
//!
//! Two layers: [`Trials`] cuts the recorded sources into each trial's data
//! (what `pwf export` writes out), and [`Offline`] computes the features of
//! each.

use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::TrialFeatures;

use crate::features::{Extractor, FeatureConfig};
use crate::sources::Sources;
use crate::trial::{Collector, TrialData};

/// Each trial's data from a set of recordings, as the live analyzer would
/// have gathered it.
pub struct Trials {
    sources: Sources,
    /// Makes a fresh collector (each run of the recordings gets one).
    new_collector: fn(Sources) -> Collector,
    collector: Collector,
    latest_capture_ns: i64,
    refused: (u64, Option<String>),
}

impl Trials {
    /// Gathers the trials of `sources`, each as soon as its features can
    /// be computed.
    pub fn new(sources: Sources) -> Self {
        Self::with(sources, Collector::new)
    }

    /// Gathers the trials of `sources`, each once all of its data is in
    /// (see [`Collector::whole_trials`]).
    pub fn whole(sources: Sources) -> Self {
        Self::with(sources, Collector::whole_trials)
    }

    fn with(sources: Sources, new_collector: fn(Sources) -> Collector) -> Self {
        Self {
            collector: new_collector(sources.clone()),
            new_collector,
            sources,
            latest_capture_ns: i64::MIN,
            refused: (0, None),
        }
    }

    /// Starts a file whose first message was captured at `first_capture_ns`;
    /// returns the previous run's trials if this file starts another.
    pub fn begin_file(&mut self, first_capture_ns: i64) -> Vec<TrialData> {
        if first_capture_ns >= self.latest_capture_ns {
            return Vec::new();
        }
        let unfinished = self.flush();
        self.collector = (self.new_collector)(self.sources.clone());
        unfinished
    }

    /// Takes one recorded message of publisher instance `publisher`
    /// (channels that are not sources are skipped) and returns the trials
    /// it completed.
    pub fn message(
        &mut self,
        topic: &str,
        publisher: &str,
        schema: &str,
        data: &[u8],
    ) -> Vec<TrialData> {
        let Some(source) = self.sources.route(topic) else {
            return Vec::new();
        };
        let fed = AnySample::decode(schema, data)
            .map_err(|e| e.to_string())
            .and_then(|sample| {
                self.latest_capture_ns = self.latest_capture_ns.max(sample.t_ns());
                self.collector.feed(&source, publisher, sample)
            });
        if let Err(reason) = fed {
            self.refused.0 += 1;
            self.refused.1.get_or_insert(format!("{topic}: {reason}"));
        }
        self.collector.take_complete()
    }

    /// The trials that ended but whose data never completed.
    fn flush(&mut self) -> Vec<TrialData> {
        let mut out = self.collector.take_complete();
        for id in self.collector.waiting() {
            out.extend(self.collector.take_now(&id));
        }
        out
    }

    /// How many source messages could not be used (undecodable, or of the
    /// wrong type), with the reason of the first.
    pub fn refused(&self) -> &(u64, Option<String>) {
        &self.refused
    }

    /// The trials still open when the recordings end, with what they have.
    pub fn finish(mut self) -> Vec<TrialData> {
        self.flush()
    }
}

/// Features of every trial in a set of recordings.
pub struct Offline {
    trials: Trials,
    extractor: Extractor,
    features: Vec<TrialFeatures>,
}

impl Offline {
    /// Computes features from `sources` as `config` says.
    pub fn new(sources: Sources, config: FeatureConfig) -> Self {
        Self {
            trials: Trials::new(sources),
            extractor: Extractor::new(config),
            features: Vec::new(),
        }
    }

    fn compute(&mut self, trials: Vec<TrialData>) {
        for data in trials {
            self.features.push(self.extractor.compute(&data));
        }
    }

    /// Starts a file whose first message was captured at `first_capture_ns`.
    pub fn begin_file(&mut self, first_capture_ns: i64) {
        let unfinished = self.trials.begin_file(first_capture_ns);
        self.compute(unfinished);
    }

    /// Takes one recorded message; channels that are not sources are skipped.
    pub fn message(&mut self, topic: &str, publisher: &str, schema: &str, data: &[u8]) {
        let complete = self.trials.message(topic, publisher, schema, data);
        self.compute(complete);
    }

    /// See [`Trials::refused`].
    pub fn refused(&self) -> &(u64, Option<String>) {
        self.trials.refused()
    }

    /// Every trial's features, in the order the trials ended.
    pub fn finish(self) -> Vec<TrialFeatures> {
        let Offline {
            trials,
            mut extractor,
            mut features,
        } = self;
        features.extend(trials.finish().iter().map(|data| extractor.compute(data)));
        features
    }
}
