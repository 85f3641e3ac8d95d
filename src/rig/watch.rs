//! What `rig up` shows while the protocol runs: the trial it is on, of how
//! many, with the time taken and an estimate of what is left (from the
//! conductor's events); the recorder's backlog; and every sample the
//! recorder finds missing, the moment it counts it (from its `Status`).
//!
//! A sample found missing may still be recovered from its publisher's
//! history; the report after the run says what was lost in the end.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, Result};
use pwf_agent::ask;
use pwf_agent::runtime::encoding_of;
use pwf_protocol::codec;
use pwf_protocol::keys::{AgentName, ControlKey, RigName};
use pwf_protocol::messages::{Command, CommandReply, Event, EventKind};

use crate::progress::{Progress, Unit};

/// How long one look at the recorder may wait: a busy recorder is asked
/// again at the next look, not waited for.
const LOOK_TIMEOUT: Duration = Duration::from_millis(500);

/// The run's progress; see the [module docs](self).
pub struct RunWatch {
    progress: Arc<Progress>,
    _events: zenoh::pubsub::Subscriber<()>,
    recorder: Option<AgentName>,
    /// What the recorder has found missing so far, by stream.
    missing: BTreeMap<String, u64>,
}

impl RunWatch {
    /// Starts watching a run of `trials` trials (cuts included) on `rig`,
    /// recorded by `recorder`.
    pub async fn start(
        session: &zenoh::Session,
        rig: &RigName,
        trials: usize,
        recorder: Option<&str>,
    ) -> Result<Self> {
        let progress = Arc::new(Progress::new(
            "trials",
            trials as u64,
            Unit::Items("trials"),
        ));
        let shown = progress.clone();
        let ended = AtomicU64::new(0);
        let events = session
            .declare_subscriber(rig.events_key())
            .callback(move |sample| {
                let Ok(event) = codec::decode::<Event>(&sample.payload().to_bytes()) else {
                    return;
                };
                match (event.body.kind, event.body.trial) {
                    (EventKind::TrialStart, Some(trial)) => {
                        shown.set(ended.load(Ordering::Relaxed), Some(&trial.id));
                    }
                    (EventKind::TrialEnd, Some(_)) => {
                        shown.set(ended.fetch_add(1, Ordering::Relaxed) + 1, None);
                    }
                    _ => {}
                }
            })
            .await
            .map_err(|e| anyhow!("subscribing to the rig's events: {e}"))?;
        Ok(Self {
            progress,
            _events: events,
            recorder: recorder.map(AgentName::lookup).transpose()?,
            missing: BTreeMap::new(),
        })
    }

    /// Asks the recorder how it stands: its backlog goes on the progress
    /// line, and samples newly found missing are printed at once.
    pub async fn look(&mut self, session: &zenoh::Session, rig: &RigName) {
        let Some(recorder) = &self.recorder else {
            return;
        };
        let key = ControlKey::Cmd.key(rig, recorder);
        let request = (codec::encode(&Command::Status), encoding_of::<Command>());
        let Ok(sample) = ask(session, recorder, &key, Some(request), LOOK_TIMEOUT).await else {
            return;
        };
        let Ok(reply) = codec::decode_message::<CommandReply>(&sample.payload().to_bytes()) else {
            return;
        };
        if let Some(backlog) = reply.backlog {
            self.progress.set_detail(format!(
                "recorder {:.1} MiB behind ({} ms)",
                backlog.bytes as f64 / f64::from(1 << 20),
                backlog.oldest_ms
            ));
        }
        for line in newly_missing(&mut self.missing, &reply) {
            self.progress.note(&line);
        }
    }

    /// The run is over: the progress line goes, the report follows.
    pub fn finish(&self) {
        self.progress.finish();
    }
}

/// Lines for each stream the recorder finds more samples missing of than
/// when last asked; `seen` is updated.
fn newly_missing(seen: &mut BTreeMap<String, u64>, reply: &CommandReply) -> Vec<String> {
    let mut lines = Vec::new();
    for (key, instances) in &reply.instances {
        let missing: u64 = instances.values().map(|c| c.missed).sum();
        let before = seen.insert(key.clone(), missing).unwrap_or(0);
        if missing > before {
            lines.push(format!(
                "recorder: {} samples of {key} missing ({missing} now; the publisher's history may fill them in)",
                missing - before
            ));
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_protocol::messages::InstanceCounts;

    fn reply(missed: &[(&str, &str, u64)]) -> CommandReply {
        let mut reply = CommandReply::done(0);
        for (key, instance, missed) in missed {
            reply.instances.entry(key.to_string()).or_default().insert(
                instance.to_string(),
                InstanceCounts {
                    received: 10,
                    missed: *missed,
                },
            );
        }
        reply
    }

    #[test]
    fn a_loss_is_told_once_when_it_happens_and_not_again() {
        let mut seen = BTreeMap::new();
        assert!(newly_missing(&mut seen, &reply(&[("pwf/lab1/arm/state", "a", 0)])).is_empty());
        let lines = newly_missing(
            &mut seen,
            &reply(&[
                ("pwf/lab1/arm/state", "a", 2),
                ("pwf/lab1/arm/state", "b", 1),
            ]),
        );
        assert_eq!(
            lines,
            ["recorder: 3 samples of pwf/lab1/arm/state missing (3 now; the publisher's history may fill them in)"]
        );
        assert!(newly_missing(&mut seen, &reply(&[("pwf/lab1/arm/state", "a", 3)])).is_empty());
        assert_eq!(
            newly_missing(&mut seen, &reply(&[("pwf/lab1/arm/state", "a", 4)])).len(),
            1
        );
    }
}
