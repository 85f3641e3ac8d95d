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
use crate::sources::{Source, Sources};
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
        match Prepared::new(&self.sources, topic, schema, data) {
            Some(prepared) => self.prepared(topic, publisher, prepared),
            None => Vec::new(),
        }
    }

    /// [`Trials::message`] for a message already [`Prepared`] (on another
    /// thread, say).
    pub fn prepared(&mut self, topic: &str, publisher: &str, prepared: Prepared) -> Vec<TrialData> {
        let fed = prepared.sample.and_then(|sample| {
            self.latest_capture_ns = self.latest_capture_ns.max(sample.t_ns());
            self.collector.feed(&prepared.source, publisher, sample)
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

/// A recorded message routed to the source it feeds and decoded: the part
/// of taking a message that needs no trial state, so that it can run on
/// any thread, ahead of [`Trials::prepared`].
#[derive(Debug)]
pub struct Prepared {
    source: Source,
    sample: Result<AnySample, String>,
}

impl Prepared {
    /// The message on `topic` prepared, or `None` if it feeds no source.
    pub fn new(sources: &Sources, topic: &str, schema: &str, data: &[u8]) -> Option<Self> {
        let source = sources.route(topic)?;
        let sample = AnySample::decode(schema, data).map_err(|e| e.to_string());
        Some(Self { source, sample })
    }
}

/// Features of every trial in a set of recordings.
pub struct Offline {
    trials: Trials,
    extractor: Extractor,
    /// Trials complete and waiting to be computed with the next batch.
    pending: Vec<TrialData>,
    features: Vec<TrialFeatures>,
}

impl Offline {
    /// Computes features from `sources` as `config` says.
    pub fn new(sources: Sources, config: FeatureConfig) -> Self {
        Self {
            trials: Trials::new(sources),
            extractor: Extractor::new(config),
            pending: Vec::new(),
            features: Vec::new(),
        }
    }

    /// Queues complete trials, computing them once a batch has gathered:
    /// two trials per thread keep every core on the trials' windows.
    fn compute(&mut self, trials: Vec<TrialData>) {
        self.pending.extend(trials);
        if self.pending.len() >= 2 * rayon::current_num_threads() {
            self.compute_pending();
        }
    }

    fn compute_pending(&mut self) {
        let batch = std::mem::take(&mut self.pending);
        self.features.extend(self.extractor.compute_batch(&batch));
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

    /// [`Offline::message`] for a message already [`Prepared`].
    pub fn prepared(&mut self, topic: &str, publisher: &str, prepared: Prepared) {
        let complete = self.trials.prepared(topic, publisher, prepared);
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
            mut pending,
            mut features,
        } = self;
        pending.extend(trials.finish());
        features.extend(extractor.compute_batch(&pending));
        features
    }
}
