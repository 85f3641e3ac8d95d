//! The cutting rig end to end: the knife and tong arms and their
//! microphones beside the playing rig, each its own process through a real
//! zenohd, every slice cut off before it is played; then the recording
//! checked.

mod common;

use std::collections::BTreeMap;
use std::sync::OnceLock;

use common::*;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{Action, Event, EventKind, TrialKind};
use pwf_protocol::Sample;
use pwf_recorder::read::Recording;

/// The streams the cutting rig adds to the playing rig's.
const CUTTING_TOPICS: [&str; 4] = [
    "pwf/lab1/knife/state",
    "pwf/lab1/mic-knife/audio",
    "pwf/lab1/mic-tongs/audio",
    "pwf/lab1/tongs/state",
];

/// Slice 1 of a carrot and of a tomato, each cut and then played once, at
/// `--speed max`: shared by the tests of this file.
fn cutting_run() -> &'static (Scratch, Recording) {
    static RUN: OnceLock<(Scratch, Recording)> = OnceLock::new();
    RUN.get_or_init(|| {
        let protocol = [
            "--foods",
            "carrot,tomato",
            "--slices",
            "1",
            "--trials",
            "1",
            "--cutting",
            "--speed",
            "max",
        ];
        recorded_sim_run("cutting", &protocol)
    })
}

fn events(streams: &BTreeMap<String, Vec<AnySample>>) -> Vec<Sample<Event>> {
    streams["pwf/lab1/events"]
        .iter()
        .filter_map(|s| match s {
            AnySample::Event(e) => Some(e.clone()),
            _ => None,
        })
        .collect()
}

/// The `(start, end)` of each trial's cut, by trial id.
fn cut_windows(events: &[Sample<Event>]) -> BTreeMap<String, (i64, i64)> {
    let mut windows = BTreeMap::new();
    for e in events.iter().filter(|e| e.body.action == Some(Action::Cut)) {
        let id = e.body.trial.as_ref().unwrap().id.clone();
        let window = windows.entry(id).or_insert((0, 0));
        match e.body.kind {
            EventKind::ActionStart => window.0 = e.t_ns,
            EventKind::ActionEnd => window.1 = e.t_ns,
            _ => {}
        }
    }
    windows
}

#[test]
fn every_stream_of_the_cutting_rig_is_recorded_and_nothing_missed() {
    let (_, recording) = cutting_run();
    let streams = decoded(recording);
    let mut expected: Vec<&str> = SIM_TOPICS.iter().chain(&CUTTING_TOPICS).copied().collect();
    expected.sort_unstable();
    let topics: Vec<&str> = streams.keys().map(String::as_str).collect();
    assert_eq!(topics, expected);
    assert_complete(recording, &streams);
    // The knife and tongs keep the arm's 1 kHz over the whole run.
    let arm = streams["pwf/lab1/arm/state"].len();
    for arm_topic in ["pwf/lab1/knife/state", "pwf/lab1/tongs/state"] {
        assert_eq!(streams[arm_topic].len(), arm, "{arm_topic}");
    }
}

#[test]
fn each_slice_is_cut_through_before_it_is_played_and_its_trials_name_the_cut() {
    let (_, recording) = cutting_run();
    let streams = decoded(recording);
    let events = events(&streams);
    let started: Vec<(String, TrialKind, Option<String>)> = events
        .iter()
        .filter(|e| e.body.kind == EventKind::TrialStart)
        .map(|e| {
            let t = e.body.trial.clone().unwrap();
            (t.id, t.kind, t.cut_trial)
        })
        .collect();
    assert_eq!(
        started,
        [
            ("carrot/s01/cut".into(), TrialKind::Cut, None),
            (
                "carrot/s01/t0".into(),
                TrialKind::Play,
                Some("carrot/s01/cut".into())
            ),
            ("tomato/s01/cut".into(), TrialKind::Cut, None),
            (
                "tomato/s01/t0".into(),
                TrialKind::Play,
                Some("tomato/s01/cut".into())
            ),
        ]
    );
    let knife: Vec<(i64, [f64; 3], f64)> = streams["pwf/lab1/knife/state"]
        .iter()
        .map(|s| match s {
            AnySample::ArmState(s) => (s.t_ns, s.body.ee_position_m, s.body.wrench[2]),
            _ => unreachable!(),
        })
        .collect();
    let arm_z: Vec<(i64, f64)> = streams["pwf/lab1/arm/state"]
        .iter()
        .map(|s| match s {
            AnySample::ArmState(s) => (s.t_ns, s.body.ee_position_m[2]),
            _ => unreachable!(),
        })
        .collect();
    let mut peak_push = BTreeMap::new();
    for (id, (start, end)) in cut_windows(&events) {
        assert!(start < end, "{id}: cut window {start}..{end}");
        let during: Vec<_> = knife
            .iter()
            .filter(|k| (start..=end).contains(&k.0))
            .collect();
        // The edge comes down to the board (z = 0) and no further.
        let lowest = during.iter().map(|k| k.1[2]).fold(f64::MAX, f64::min);
        assert!(
            lowest.abs() < 1e-9,
            "{id}: the knife got down to {lowest} m"
        );
        // The knife waits at home, away from the board, outside its cuts.
        let before = knife.iter().rfind(|k| k.0 < start).unwrap();
        assert!(
            before.1[2] > 0.15,
            "{id}: knife at {:?} before the cut",
            before.1
        );
        // The playing arm stays home while the knife cuts.
        let arm_during = arm_z.iter().filter(|a| (start..=end).contains(&a.0));
        assert!(
            arm_during.clone().all(|a| a.1 > 0.15),
            "{id}: the arm moved"
        );
        // The food's push, before the board's knock at cut-through.
        let in_food = during.iter().filter(|k| k.1[2] > 0.001);
        let push = in_food.map(|k| k.2).fold(f64::MIN, f64::max);
        peak_push.insert(id, push);
    }
    println!("peak push of the food on the knife, N: {peak_push:?}");
    // The carrot is tougher: the knife feels it more than the tomato.
    assert!(
        peak_push["carrot/s01/cut"] > 2.0 * peak_push["tomato/s01/cut"],
        "{peak_push:?}"
    );
    // Features are the playing trials'.
    assert_eq!(streams["pwf/lab1/analyzer/features"].len(), 2);
}

#[test]
fn the_knife_microphone_hears_the_cut() {
    let (_, recording) = cutting_run();
    let streams = decoded(recording);
    let windows = cut_windows(&events(&streams));
    let rms_over = |topic: &str, from: i64, to: i64| {
        let samples: Vec<f32> = streams[topic]
            .iter()
            .filter_map(|s| match s {
                AnySample::AudioChunk(c) if (from..to).contains(&c.t_ns) => {
                    Some(c.body.samples_f32())
                }
                _ => None,
            })
            .flatten()
            .collect();
        (samples.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>() / samples.len() as f64).sqrt()
    };
    let (start, end) = windows["carrot/s01/cut"];
    let quiet = rms_over("pwf/lab1/mic-knife/audio", start, start + 500_000_000);
    let cutting = rms_over(
        "pwf/lab1/mic-knife/audio",
        start + 1_500_000_000,
        end - 2_000_000_000,
    );
    println!("knife microphone RMS: {quiet:.4} before the blade touches, {cutting:.4} cutting");
    assert!(cutting > 3.0 * quiet, "cutting {cutting}, before {quiet}");
    let tongs = rms_over(
        "pwf/lab1/mic-tongs/audio",
        start + 1_500_000_000,
        end - 2_000_000_000,
    );
    println!("tong microphone RMS while cutting: {tongs:.4}");
    assert!(cutting > tongs, "knife {cutting}, tongs {tongs}");
}
