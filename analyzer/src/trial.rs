//! Gathering one trial's samples, bracketed by the conductor's events.
//!
//! A [`Collector`] is fed samples in the order they arrive — live from the
//! fabric or from a recording in log order — and hands out a
//! [`TrialData`] for each trial once its `TrialEnd` event is in and every
//! source it reads (for a playing trial the arm and the playing
//! microphones, for a cutting trial the cutting microphones) has delivered
//! data past the trial's last feature window. A playing trial is handed out
//! after the cutting trial it names, so its slice's `A_cut` is known.
//! What a trial holds depends only on the samples'
//! capture times, never on when they arrived, so the live analyzer and
//! `pwf features` on the recording compute the same features.
//!
//! Memory is bounded: samples before the last handed-out trial are dropped,
//! and each publisher instance of a source keeps at most [`MAX_BUFFER_NS`]
//! behind its newest sample (a rig without a conductor never ends a
//! trial), for at most [`MAX_INSTANCES`] instances. Kept per instance, the
//! samples of an agent restarted mid-trial are read beside the first
//! instance's, and a forged sample stamped far ahead neither pushes a
//! genuine one out nor makes a trial look complete.

use std::collections::{BTreeMap, VecDeque};

use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{
    Action, ActionWindow, ArmState, AudioChunk, Event, EventKind, MissingFeature, Trial, TrialKind,
};
use pwf_protocol::Sample;

use crate::sources::{Source, Sources};

/// The actions whose windows a playing trial's features read.
pub const FEATURE_ACTIONS: [Action; 3] = [Action::Push, Action::Grasp, Action::Release];

/// The actions whose windows a cutting trial's features read.
pub const CUT_FEATURE_ACTIONS: [Action; 1] = [Action::Cut];

/// The actions whose windows the features of a trial of `kind` read.
pub fn feature_actions(kind: TrialKind) -> &'static [Action] {
    match kind {
        TrialKind::Play => &FEATURE_ACTIONS,
        TrialKind::Cut => &CUT_FEATURE_ACTIONS,
    }
}

/// Longest span of samples kept per source while no trial ends, ns.
pub const MAX_BUFFER_NS: i64 = 120_000_000_000;

/// Everything one trial's features are computed from.
#[derive(Debug, Clone)]
pub struct TrialData {
    /// The trial and its labels.
    pub trial: Trial,
    /// Capture time of the trial's `TrialEnd` event, ns.
    pub end_ns: i64,
    /// Action windows, in protocol order, as the events bracketed them.
    pub windows: Vec<ActionWindow>,
    /// What the events themselves lacked (an action that never ended, …).
    pub problems: Vec<MissingFeature>,
    /// Arm states from the trial's first window to its last, by capture time.
    pub arm: Vec<Sample<ArmState>>,
    /// Audio chunks overlapping the trial, per microphone of its kind
    /// (playing or cutting) in the sources' order, by capture time. Every
    /// expected microphone has an entry, empty if it sent nothing.
    pub audio: Vec<(String, Vec<Sample<AudioChunk>>)>,
}

/// One ended feature window of a trial that has not ended yet, with its
/// data: what the analyzer works ahead on.
#[derive(Debug, Clone)]
pub struct WindowData {
    /// The trial's id.
    pub trial_id: String,
    /// The window.
    pub window: ActionWindow,
    /// Arm states in the window, by capture time.
    pub arm: Vec<Sample<ArmState>>,
    /// Audio chunks overlapping the window, per microphone, as in [`TrialData`].
    pub audio: Vec<(String, Vec<Sample<AudioChunk>>)>,
}

impl TrialData {
    /// The window of `action`, if the events bracketed it.
    pub fn window(&self, action: Action) -> Option<&ActionWindow> {
        self.windows.iter().find(|w| w.action == action)
    }
}

/// A trial whose events are still arriving, or that waits for its data.
#[derive(Debug)]
struct PendingTrial {
    trial: Trial,
    /// Action starts seen, waiting for their ends.
    started: BTreeMap<Action, i64>,
    windows: Vec<ActionWindow>,
    problems: Vec<MissingFeature>,
    end_ns: Option<i64>,
    /// Windows already handed out to work ahead on.
    ahead: Vec<Action>,
}

impl PendingTrial {
    fn new(trial: Trial) -> Self {
        Self {
            trial,
            started: BTreeMap::new(),
            windows: Vec::new(),
            problems: Vec::new(),
            end_ns: None,
            ahead: Vec::new(),
        }
    }

    /// Marks the trial ended at `t_ns`; actions still open are reported.
    fn end(&mut self, t_ns: i64) {
        self.end_ns = Some(t_ns);
        for action in std::mem::take(&mut self.started).into_keys() {
            self.problems.push(MissingFeature {
                feature: format!("window/{}", action_name(action)),
                reason: format!("{} started but never ended", action_name(action)),
            });
        }
        self.windows.sort_by_key(|w| w.start_ns);
    }

    /// Where the trial's data starts and ends, ns, from its windows.
    fn span(&self) -> Option<(i64, i64)> {
        let start = self.windows.iter().map(|w| w.start_ns).min()?;
        let end = self.windows.iter().map(|w| w.end_ns).max()?;
        Some((start, end))
    }

    /// The capture time every source must have passed before the trial is
    /// complete: the end of its last feature window.
    fn data_end_ns(&self) -> i64 {
        self.windows
            .iter()
            .filter(|w| feature_actions(self.trial.kind).contains(&w.action))
            .map(|w| w.end_ns)
            .max()
            .or(self.end_ns)
            .unwrap_or(i64::MIN)
    }
}

/// Samples of one source, kept in capture order per publisher instance
/// (its Zenoh session id, or the recording's `pwf.publisher`).
///
/// Each instance is trimmed and covers time on its own, so a peer that
/// publishes on a source's key (a restarted agent, or a forger stamping a
/// sample far in the future) never makes the collector drop another
/// instance's samples. A trial reads the samples of every instance.
#[derive(Debug)]
struct Buffer<T> {
    instances: BTreeMap<String, Instance<T>>,
}

/// One publisher instance's samples of a source.
#[derive(Debug)]
struct Instance<T> {
    samples: VecDeque<Sample<T>>,
    /// Capture time up to which this instance has delivered, ns.
    covered_ns: i64,
}

/// Most publisher instances a source keeps samples of at once: a restarted
/// agent is one more, and instances whose samples are all done with go.
pub const MAX_INSTANCES: usize = 16;

impl<T: Clone> Buffer<T> {
    fn new() -> Self {
        Self {
            instances: BTreeMap::new(),
        }
    }

    /// Inserts in capture order; a sample seen before (same `seq` and time,
    /// as after recovery or a replayed duplicate) is ignored. A new
    /// instance past [`MAX_INSTANCES`] is refused with the reason.
    fn insert(
        &mut self,
        publisher: &str,
        sample: Sample<T>,
        covers_until_ns: i64,
    ) -> Result<(), String> {
        if !self.instances.contains_key(publisher) {
            if self.instances.len() >= MAX_INSTANCES {
                return Err(format!(
                    "a sample of a publisher beyond the {MAX_INSTANCES} this source already has"
                ));
            }
            self.instances.insert(
                publisher.to_owned(),
                Instance {
                    samples: VecDeque::new(),
                    covered_ns: i64::MIN,
                },
            );
        }
        let instance = self.instances.get_mut(publisher).expect("just inserted");
        let samples = &mut instance.samples;
        let at = samples.partition_point(|s| (s.t_ns, s.seq) < (sample.t_ns, sample.seq));
        if samples
            .get(at)
            .is_some_and(|s| s.t_ns == sample.t_ns && s.seq == sample.seq)
        {
            return Ok(());
        }
        samples.insert(at, sample);
        instance.covered_ns = instance.covered_ns.max(covers_until_ns);
        // Each instance keeps at most MAX_BUFFER_NS of its own past.
        let newest = samples.back().map_or(i64::MIN, |s| s.t_ns);
        let keep_from = newest.saturating_sub(MAX_BUFFER_NS);
        while samples.front().is_some_and(|s| s.t_ns < keep_from) {
            samples.pop_front();
        }
        Ok(())
    }

    /// Samples of every instance with capture time in `[from_ns, until_ns]`,
    /// in capture order.
    fn between(&self, from_ns: i64, until_ns: i64) -> Vec<Sample<T>> {
        let mut out: Vec<Sample<T>> = self
            .instances
            .values()
            .flat_map(|instance| {
                let first = instance.samples.partition_point(|s| s.t_ns < from_ns);
                instance
                    .samples
                    .range(first..)
                    .take_while(|s| s.t_ns <= until_ns)
                    .cloned()
            })
            .collect();
        if self.instances.len() > 1 {
            out.sort_by_key(|s| (s.t_ns, s.seq));
        }
        out
    }

    /// Whether the source has delivered past `until_ns`: some instance has,
    /// one that also holds a sample from before it (a forged sample stamped
    /// far ahead, alone, covers nothing).
    fn covers(&self, until_ns: i64) -> bool {
        self.instances.values().any(|instance| {
            instance.covered_ns >= until_ns
                && instance.samples.front().is_some_and(|s| s.t_ns <= until_ns)
        })
    }

    /// Drops every instance's samples captured before `t_ns`, and the
    /// instances left with none.
    fn drop_before(&mut self, t_ns: i64) {
        for instance in self.instances.values_mut() {
            while instance.samples.front().is_some_and(|s| s.t_ns < t_ns) {
                instance.samples.pop_front();
            }
        }
        self.instances.retain(|_, i| !i.samples.is_empty());
    }
}

/// Longest audio chunk the collector expects, ns: chunks that start this
/// long before a window may still overlap it.
const MAX_CHUNK_NS: i64 = 1_000_000_000;

/// Turns a stream of samples into complete trials. See the module docs.
#[derive(Debug)]
pub struct Collector {
    sources: Sources,
    /// Trials by id, in the order they were first heard of.
    pending: Vec<PendingTrial>,
    arm: Buffer<ArmState>,
    audio: BTreeMap<String, Buffer<AudioChunk>>,
    /// Samples before this capture time belong to trials already handed out.
    done_until_ns: i64,
    /// Wait for every window's data before handing a trial out, not only
    /// the feature windows'.
    whole_trials: bool,
}

impl Collector {
    /// A collector of the trials of `sources`.
    pub fn new(sources: Sources) -> Self {
        let audio = sources
            .all_mics()
            .into_iter()
            .map(|m| (m, Buffer::new()))
            .collect();
        Self {
            sources,
            pending: Vec::new(),
            arm: Buffer::new(),
            audio,
            done_until_ns: i64::MIN,
            whole_trials: false,
        }
    }

    /// A collector that hands a trial out only once every source has
    /// delivered past its last window (the capture after the play too):
    /// for copying whole trials out, where the features need not wait.
    pub fn whole_trials(sources: Sources) -> Self {
        Self {
            whole_trials: true,
            ..Self::new(sources)
        }
    }

    fn pending_mut(&mut self, trial: &Trial) -> Option<&mut PendingTrial> {
        if let Some(i) = self.pending.iter().position(|p| p.trial.id == trial.id) {
            return Some(&mut self.pending[i]);
        }
        self.pending.push(PendingTrial::new(trial.clone()));
        self.pending.last_mut()
    }

    /// Takes a conductor event. Repeated events (a replay, a recovered
    /// duplicate) change nothing.
    pub fn event(&mut self, sample: &Sample<Event>) {
        if sample.body.kind == EventKind::RunEnd {
            self.abandon_unended(self.pending.len());
        }
        let Some(trial) = &sample.body.trial else {
            return;
        };
        let t_ns = sample.t_ns;
        let Some(pending) = self.pending_mut(trial) else {
            return;
        };
        match (sample.body.kind, sample.body.action) {
            (EventKind::ActionStart, Some(action))
                if !pending.windows.iter().any(|w| w.action == action) =>
            {
                pending.started.insert(action, t_ns);
            }
            (EventKind::ActionEnd, Some(action)) => match pending.started.remove(&action) {
                Some(start_ns) => pending.windows.push(ActionWindow {
                    action,
                    start_ns,
                    end_ns: t_ns,
                }),
                None if pending.windows.iter().any(|w| w.action == action) => {}
                None => pending.problems.push(MissingFeature {
                    feature: format!("window/{}", action_name(action)),
                    reason: format!(
                        "{} ended but its start event never arrived",
                        action_name(action)
                    ),
                }),
            },
            (EventKind::TrialEnd, _) if pending.end_ns.is_none() => {
                pending.end(t_ns);
                let id = trial.id.clone();
                if let Some(i) = self.pending.iter().position(|p| p.trial.id == id) {
                    self.abandon_unended(i);
                }
            }
            _ => {}
        }
    }

    /// Ends the first `before` pending trials that have not ended: a later
    /// trial (or the run) ended, so their `TrialEnd` was lost.
    fn abandon_unended(&mut self, before: usize) {
        for pending in self.pending[..before].iter_mut() {
            if pending.end_ns.is_none() {
                pending.problems.push(MissingFeature {
                    feature: "window/trial".into(),
                    reason: "its TrialEnd event never arrived".into(),
                });
                let end = pending.span().map_or(i64::MIN, |s| s.1);
                pending.end(end);
            }
        }
    }

    /// Takes one arm state of publisher instance `publisher`.
    pub fn arm(&mut self, publisher: &str, sample: Sample<ArmState>) -> Result<(), String> {
        if sample.t_ns < self.done_until_ns {
            return Ok(());
        }
        let t = sample.t_ns;
        self.arm.insert(publisher, sample, t)
    }

    /// Takes one audio chunk of microphone `mic` from publisher instance
    /// `publisher`; other microphones' chunks are ignored.
    pub fn audio(
        &mut self,
        mic: &str,
        publisher: &str,
        sample: Sample<AudioChunk>,
    ) -> Result<(), String> {
        let Some(buffer) = self.audio.get_mut(mic) else {
            return Ok(());
        };
        if sample.t_ns.saturating_add(MAX_CHUNK_NS) < self.done_until_ns {
            return Ok(());
        }
        let rate = i64::from(sample.body.sample_rate_hz.max(1));
        let length_ns = (sample.body.frames() as i64).saturating_mul(1_000_000_000) / rate;
        let end = sample.t_ns.saturating_add(length_ns);
        buffer.insert(publisher, sample, end)
    }

    /// Takes a decoded sample of publisher instance `publisher` from
    /// `source`; a sample of another type than the source carries is
    /// refused with the reason.
    pub fn feed(
        &mut self,
        source: &Source,
        publisher: &str,
        sample: AnySample,
    ) -> Result<(), String> {
        match (source, sample) {
            (Source::Events, AnySample::Event(s)) => {
                self.event(&s);
                Ok(())
            }
            (Source::Arm, AnySample::ArmState(s)) => self.arm(publisher, s),
            (Source::Mic(mic), AnySample::AudioChunk(s)) => self.audio(mic, publisher, s),
            (source, other) => Err(format!(
                "a {} sample where {source:?} data belongs",
                other.type_name()
            )),
        }
    }

    /// Whether every source a trial of `kind` reads has delivered past
    /// `until_ns`.
    fn covers(&self, kind: TrialKind, until_ns: i64) -> bool {
        let arm = kind != TrialKind::Play || self.arm.covers(until_ns);
        arm && self
            .sources
            .mics_of(kind)
            .iter()
            .all(|mic| self.audio[mic].covers(until_ns))
    }

    /// Whether the trial can be handed out: every source it reads has
    /// delivered past its data, and the cutting trial it names (if still
    /// pending) has been handed out before it.
    fn complete(&self, pending: &PendingTrial) -> bool {
        let until = match (self.whole_trials, pending.span()) {
            (true, Some((_, end))) => end,
            _ => pending.data_end_ns(),
        };
        let cut_pending = pending
            .trial
            .cut_trial
            .as_ref()
            .is_some_and(|cut| self.pending.iter().any(|p| p.trial.id == *cut));
        !cut_pending && self.covers(pending.trial.kind, until)
    }

    /// The arm states in `[from_ns, until_ns]` a trial of `kind` reads: none
    /// for a cut (its features are audio only, and a long cut holds tens of
    /// thousands of states).
    fn arm_between(&self, kind: TrialKind, from_ns: i64, until_ns: i64) -> Vec<Sample<ArmState>> {
        match kind {
            TrialKind::Play => self.arm.between(from_ns, until_ns),
            TrialKind::Cut => Vec::new(),
        }
    }

    /// The chunks of each microphone of a trial of `kind` that may overlap
    /// `[from_ns, until_ns]`.
    fn audio_between(
        &self,
        kind: TrialKind,
        from_ns: i64,
        until_ns: i64,
    ) -> Vec<(String, Vec<Sample<AudioChunk>>)> {
        self.sources
            .mics_of(kind)
            .iter()
            .map(|mic| {
                let chunks = self.audio[mic].between(from_ns - MAX_CHUNK_NS, until_ns);
                (mic.clone(), chunks)
            })
            .collect()
    }

    /// Feature windows of unended trials whose data is complete, each
    /// once: the analyzer can work on them before their trial ends.
    pub fn take_complete_windows(&mut self) -> Vec<WindowData> {
        let mut out = Vec::new();
        for i in 0..self.pending.len() {
            let pending = &self.pending[i];
            if pending.end_ns.is_some() {
                continue;
            }
            let kind = pending.trial.kind;
            let ready: Vec<ActionWindow> = pending
                .windows
                .iter()
                .filter(|w| {
                    feature_actions(kind).contains(&w.action)
                        && !pending.ahead.contains(&w.action)
                        && self.covers(kind, w.end_ns)
                })
                .cloned()
                .collect();
            for window in ready {
                self.pending[i].ahead.push(window.action);
                out.push(WindowData {
                    trial_id: self.pending[i].trial.id.clone(),
                    arm: self.arm_between(kind, window.start_ns, window.end_ns),
                    audio: self.audio_between(kind, window.start_ns, window.end_ns),
                    window,
                });
            }
        }
        out
    }

    /// Ended trials whose data is complete, oldest first.
    pub fn take_complete(&mut self) -> Vec<TrialData> {
        let mut out = Vec::new();
        while let Some(i) = self
            .pending
            .iter()
            .position(|p| p.end_ns.is_some() && self.complete(p))
        {
            out.push(self.hand_out(i));
        }
        out
    }

    /// Ids of ended trials still waiting for data, oldest first.
    pub fn waiting(&self) -> Vec<String> {
        self.pending
            .iter()
            .filter(|p| p.end_ns.is_some())
            .map(|p| p.trial.id.clone())
            .collect()
    }

    /// Hands out an ended trial with whatever data has arrived, for when
    /// waiting longer is pointless: a deadline passed, the recording ended.
    pub fn take_now(&mut self, id: &str) -> Option<TrialData> {
        let i = self
            .pending
            .iter()
            .position(|p| p.end_ns.is_some() && p.trial.id == id)?;
        Some(self.hand_out(i))
    }

    fn hand_out(&mut self, i: usize) -> TrialData {
        let pending = self.pending.remove(i);
        let end_ns = pending.end_ns.unwrap_or(i64::MIN);
        let kind = pending.trial.kind;
        let (arm, audio) = match pending.span() {
            Some((from, until)) => (
                self.arm_between(kind, from, until),
                self.audio_between(kind, from, until),
            ),
            None => (
                Vec::new(),
                self.sources
                    .mics_of(kind)
                    .iter()
                    .map(|m| (m.clone(), Vec::new()))
                    .collect(),
            ),
        };
        // Later trials start after this one ends: its samples are done with,
        // unless an older trial is still waiting for them.
        let oldest_pending = self
            .pending
            .iter()
            .filter_map(|p| p.span().map(|s| s.0))
            .min()
            .unwrap_or(i64::MAX);
        let done = pending.data_end_ns().min(oldest_pending - MAX_CHUNK_NS);
        if done > self.done_until_ns {
            self.done_until_ns = done;
            self.arm.drop_before(done);
            for buffer in self.audio.values_mut() {
                buffer.drop_before(done - MAX_CHUNK_NS);
            }
        }
        TrialData {
            trial: pending.trial,
            end_ns,
            windows: pending.windows,
            problems: pending.problems,
            arm,
            audio,
        }
    }
}

/// An action's name as in keys and feature names: `push`, `capture_before`.
pub fn action_name(action: Action) -> &'static str {
    match action {
        Action::CaptureBefore => "capture_before",
        Action::Cut => "cut",
        Action::Push => "push",
        Action::Reset => "reset",
        Action::Grasp => "grasp",
        Action::Release => "release",
        Action::CaptureAfter => "capture_after",
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use pwf_protocol::messages::{Hardness, Juiciness, SampleFormat};

    const MS: i64 = 1_000_000;
    /// The publisher instance of the tests' samples.
    const P: &str = "p";

    /// A raw apple trial of id `id`, for tests.
    pub(crate) fn trial(id: &str) -> Trial {
        Trial {
            id: id.into(),
            kind: pwf_protocol::messages::TrialKind::Play,
            cut_trial: None,
            food: "apple".into(),
            cooked: false,
            slice_type: 1,
            trial: 0,
            hardness: Hardness::Hard,
            juiciness: Juiciness::Medium,
            thickness_mm: 10.0,
            angle_deg: 0.0,
            in_hand: false,
        }
    }

    /// Sources with playing microphones `play` and cutting ones `cut`.
    pub(crate) fn sources(play: &[&str], cut: &[&str]) -> Sources {
        let names = |mics: &[&str]| mics.iter().map(|m| m.to_string()).collect();
        Sources {
            arm: pwf_protocol::keys::AgentName::new("arm").unwrap(),
            mics: names(play),
            cut_mics: names(cut),
        }
    }

    fn event(t_ns: i64, kind: EventKind, trial: &Trial, action: Option<Action>) -> Sample<Event> {
        Sample {
            seq: 0,
            t_ns,
            body: Event {
                kind,
                trial: Some(trial.clone()),
                action,
                detail: None,
            },
        }
    }

    /// Events of one trial of its kind's actions starting at `t0`: every
    /// action 100 ms long.
    fn events_of(t0: i64, trial: &Trial) -> Vec<Sample<Event>> {
        let mut events = vec![event(t0, EventKind::TrialStart, trial, None)];
        let actions = trial.kind.actions();
        for (i, &action) in actions.iter().enumerate() {
            let start = t0 + i as i64 * 100 * MS;
            events.push(event(start, EventKind::ActionStart, trial, Some(action)));
            events.push(event(
                start + 100 * MS,
                EventKind::ActionEnd,
                trial,
                Some(action),
            ));
        }
        let end = t0 + actions.len() as i64 * 100 * MS;
        events.push(event(end, EventKind::TrialEnd, trial, None));
        events
    }

    /// Events of the playing trial `id` starting at `t0`.
    fn trial_events(t0: i64, id: &str) -> Vec<Sample<Event>> {
        events_of(t0, &trial(id))
    }

    fn arm(seq: u64) -> Sample<ArmState> {
        Sample {
            seq,
            t_ns: seq as i64 * MS,
            body: ArmState {
                joint_position_rad: [0.0; 7],
                joint_velocity_rad_s: [0.0; 7],
                joint_torque_nm: [0.0; 7],
                ee_position_m: [0.0; 3],
                ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
                wrench: [0.0; 6],
                gripper_width_m: 0.0,
                gripper_force_n: 0.0,
            },
        }
    }

    fn chunk(n: u64) -> Sample<AudioChunk> {
        Sample {
            seq: n,
            t_ns: n as i64 * 10 * MS,
            body: AudioChunk {
                sample_rate_hz: 1000,
                channels: 1,
                format: SampleFormat::F32le,
                first_frame: n * 10,
                data: vec![0; 40],
            },
        }
    }

    #[test]
    fn a_trial_is_handed_out_once_every_source_has_passed_its_windows() {
        let mut c = Collector::new(sources(&["mic"], &[]));
        for e in trial_events(0, "a") {
            c.event(&e);
        }
        for seq in 0..=500 {
            c.arm(P, arm(seq)).unwrap();
        }
        assert!(c.take_complete().is_empty(), "no audio yet");
        assert_eq!(c.waiting(), ["a"]);
        for n in 0..50 {
            c.audio("mic", P, chunk(n)).unwrap();
        }
        let done = c.take_complete();
        assert_eq!(done.len(), 1);
        let t = &done[0];
        assert_eq!(t.windows.len(), 6);
        assert!(t.problems.is_empty());
        assert_eq!(t.window(Action::Grasp).unwrap().start_ns, 300 * MS);
        assert_eq!(t.arm.len(), 501, "0..=500 ms, inclusive of the span's end");
        assert_eq!(t.audio[0].0, "mic");
        assert_eq!(t.audio[0].1.len(), 50);
        assert!(c.waiting().is_empty());
    }

    #[test]
    fn a_cutting_trial_reads_the_cutting_mics_and_goes_out_before_its_slice_plays() {
        let mut c = Collector::new(sources(
            &["mic-board", "mic-hand"],
            &["mic-board", "mic-knife"],
        ));
        let mut cut = trial("a/cut");
        cut.kind = TrialKind::Cut;
        let mut play = trial("a/0");
        play.cut_trial = Some(cut.id.clone());
        // The cut from 0 to 300 ms (its window 100..200 ms), the play from 300 ms.
        for e in events_of(0, &cut).iter().chain(&events_of(300 * MS, &play)) {
            c.event(e);
        }
        for seq in 0..=900 {
            c.arm(P, arm(seq)).unwrap();
        }
        for n in 0..90 {
            c.audio("mic-board", P, chunk(n)).unwrap();
            c.audio("mic-hand", P, chunk(n)).unwrap();
        }
        // The play's sources are all in, but its slice's cut is not.
        assert!(c.take_complete().is_empty());
        for n in 0..20 {
            c.audio("mic-knife", P, chunk(n)).unwrap();
        }
        let done = c.take_complete();
        let ids: Vec<&str> = done.iter().map(|t| t.trial.id.as_str()).collect();
        assert_eq!(ids, ["a/cut", "a/0"]);
        let (cut, play) = (&done[0], &done[1]);
        assert_eq!(cut.window(Action::Cut).unwrap().start_ns, 100 * MS);
        assert!(cut.arm.is_empty(), "a cut's features read no arm");
        let mics = |t: &TrialData| t.audio.iter().map(|(m, _)| m.clone()).collect::<Vec<_>>();
        assert_eq!(mics(cut), ["mic-board", "mic-knife"]);
        assert_eq!(cut.audio[1].1.len(), 20);
        assert_eq!(mics(play), ["mic-board", "mic-hand"]);
        assert_eq!(play.arm.len(), 601);
    }

    #[test]
    fn a_rig_that_does_not_cut_is_not_held_up_by_cutting_mics() {
        let mut c = Collector::new(sources(&["mic"], &["mic-knife"]));
        let events = trial_events(0, "a");
        let (end, before_end) = events.split_last().unwrap();
        for e in before_end {
            c.event(e);
        }
        for seq in 0..=600 {
            c.arm(P, arm(seq)).unwrap();
        }
        for n in 0..60 {
            c.audio("mic", P, chunk(n)).unwrap();
        }
        assert_eq!(c.take_complete_windows().len(), 3, "worked ahead on");
        c.event(end);
        assert_eq!(c.take_complete().len(), 1);
    }

    #[test]
    fn without_trials_a_source_keeps_only_its_recent_past() {
        let mut c = Collector::new(sources(&[], &[]));
        // 200 s of arm state at 10 Hz, and no events.
        for seq in 0..2000 {
            let mut s = arm(seq);
            s.t_ns = seq as i64 * 100 * MS;
            c.arm(P, s).unwrap();
        }
        let kept = &c.arm.instances[P].samples;
        assert_eq!(
            kept.back().unwrap().t_ns - kept.front().unwrap().t_ns,
            MAX_BUFFER_NS
        );
        assert_eq!(kept.len(), 1201);
    }

    #[test]
    fn duplicates_change_nothing_and_lost_events_are_reported() {
        let mut c = Collector::new(sources(&[], &[]));
        let events = trial_events(0, "a");
        for e in events.iter().chain(&events) {
            // The grasp's end is lost.
            if !(e.body.kind == EventKind::ActionEnd && e.body.action == Some(Action::Grasp)) {
                c.event(e);
            }
        }
        for seq in (0..=600).chain(0..=600) {
            c.arm(P, arm(seq)).unwrap();
        }
        let t = c.take_complete().pop().unwrap();
        assert_eq!(t.windows.len(), 5);
        assert_eq!(t.arm.len(), 601);
        assert_eq!(t.problems.len(), 1);
        assert_eq!(t.problems[0].reason, "grasp started but never ended");
    }

    #[test]
    fn a_trial_whose_end_is_lost_is_ended_by_the_next_one() {
        let mut c = Collector::new(sources(&[], &[]));
        let first = trial_events(0, "a");
        for e in &first[..first.len() - 1] {
            c.event(e);
        }
        for e in trial_events(1000 * MS, "b") {
            c.event(&e);
        }
        for seq in 0..=1600 {
            c.arm(P, arm(seq)).unwrap();
        }
        let done = c.take_complete();
        let ids: Vec<&str> = done.iter().map(|t| t.trial.id.as_str()).collect();
        assert_eq!(ids, ["a", "b"]);
        assert_eq!(
            done[0].problems[0].reason,
            "its TrialEnd event never arrived"
        );
        assert!(done[1].problems.is_empty());
    }

    #[test]
    fn a_forged_sample_far_ahead_drops_no_genuine_sample_and_covers_nothing() {
        let mut c = Collector::new(sources(&[], &[]));
        // A forger's arm state a year ahead, before the genuine ones.
        let mut forged = arm(0);
        forged.t_ns = 365 * 24 * 3600 * 1000 * MS;
        c.arm("forger", forged).unwrap();
        let events = trial_events(0, "a");
        for e in &events {
            c.event(e);
        }
        assert!(c.take_complete().is_empty(), "the forger covers nothing");
        for seq in 0..=600 {
            c.arm(P, arm(seq)).unwrap();
        }
        let t = c
            .take_complete()
            .pop()
            .expect("complete with the genuine arm");
        assert_eq!(t.arm.len(), 601, "every genuine state kept");
    }

    #[test]
    fn a_restarted_publisher_is_read_beside_the_first() {
        let mut c = Collector::new(sources(&[], &[]));
        for e in trial_events(0, "a") {
            c.event(&e);
        }
        // The first instance dies at 300 ms; the second counts from 0 again.
        for seq in 0..300 {
            c.arm(P, arm(seq)).unwrap();
        }
        for seq in 300..=600 {
            let mut s = arm(seq);
            s.seq -= 300;
            c.arm("restarted", s).unwrap();
        }
        let t = c.take_complete().pop().unwrap();
        let times: Vec<i64> = t.arm.iter().map(|s| s.t_ns).collect();
        assert_eq!(times, (0..=600).map(|ms| ms * MS).collect::<Vec<_>>());
        assert!(
            !c.arm.instances.contains_key(P),
            "the first instance is done with"
        );
    }
}
