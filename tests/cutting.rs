//! The cutting rig end to end: the knife and tong arms and their
//! microphones beside the playing rig, each its own process through a real
//! zenohd, every slice cut off before it is played; then the recording
//! checked.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use crate::common::*;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{Action, Event, EventKind, TrialFeatures, TrialKind};
use pwf_protocol::Sample;
use pwf_recorder::read::Recording;

/// The streams the cutting rig adds to the playing rig's.
const CUTTING_TOPICS: [&str; 6] = [
    "pwf/lab1/cam-knife/color",
    "pwf/lab1/cam-tongs/color",
    "pwf/lab1/knife/state",
    "pwf/lab1/mic-knife/audio",
    "pwf/lab1/mic-tongs/audio",
    "pwf/lab1/tongs/state",
];

/// The catalog's four hard foods and four of its soft ones.
const HARD: [&str; 4] = ["apple", "carrot", "celery", "potato"];
const SOFT: [&str; 4] = ["banana", "bread", "kiwi", "tomato"];

/// Slice type 2 of each food of [`HARD`] and [`SOFT`], cut and then played
/// once, at `--speed max`: shared by the tests of this file.
fn cutting_run() -> &'static CuttingRun {
    static RUN: OnceLock<CuttingRun> = OnceLock::new();
    RUN.get_or_init(|| {
        let foods = HARD
            .iter()
            .chain(&SOFT)
            .copied()
            .collect::<Vec<_>>()
            .join(",");
        let protocol = [
            "--foods",
            &foods,
            "--slices",
            "2",
            "--trials",
            "1",
            "--cutting",
            "--speed",
            "max",
        ];
        let (dir, recording) = recorded_sim_run("cutting", &protocol);
        let features = dir.join("features");
        pwf_features(&dir.join("lab1.mcap"), &features);
        CuttingRun {
            streams: decoded(&recording),
            recording,
            features,
            _dir: dir,
        }
    })
}

/// The shared run: its recording, decoded, and `pwf features` of it.
struct CuttingRun {
    recording: Recording,
    streams: BTreeMap<String, Vec<AnySample>>,
    /// `pwf features`' output folder.
    features: std::path::PathBuf,
    _dir: Scratch,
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
    let CuttingRun {
        recording, streams, ..
    } = cutting_run();
    let mut expected: Vec<&str> = SIM_TOPICS.iter().chain(&CUTTING_TOPICS).copied().collect();
    expected.sort_unstable();
    let topics: Vec<&str> = streams.keys().map(String::as_str).collect();
    assert_eq!(topics, expected);
    assert_complete(recording, streams);
    // The knife and tongs keep the arm's 1 kHz over the whole run.
    let arm = streams["pwf/lab1/arm/state"].len();
    for arm_topic in ["pwf/lab1/knife/state", "pwf/lab1/tongs/state"] {
        assert_eq!(streams[arm_topic].len(), arm, "{arm_topic}");
    }
    // The wrist cameras stream at 5 fps, a frame per 200 arm samples.
    for camera in ["pwf/lab1/cam-knife/color", "pwf/lab1/cam-tongs/color"] {
        let frames = streams[camera].len();
        assert!(
            frames.abs_diff(arm / 200) <= 1,
            "{camera}: {frames} frames for {arm} arm samples"
        );
    }
}

#[test]
fn the_knife_wrist_camera_watches_the_food_come_apart() {
    let streams = &cutting_run().streams;
    let windows = cut_windows(&events(streams));
    let (start, end) = windows["carrot/s02/cut"];
    // Mean brightness of the knife's frames as the cut goes on.
    let frames: Vec<(i64, image::RgbImage)> = streams["pwf/lab1/cam-knife/color"]
        .iter()
        .filter_map(|s| match s {
            AnySample::Image(i) if (start..end).contains(&i.t_ns) => Some((
                i.t_ns,
                image::load_from_memory(&i.body.data).unwrap().to_rgb8(),
            )),
            _ => None,
        })
        .collect();
    assert!(frames.len() >= 10, "{} frames during the cut", frames.len());
    assert!(frames.iter().all(|(_, f)| f.dimensions() == (320, 240)));
    // The carrot's orange skin fills more of the view as the knife comes
    // down onto it than while the knife waits at home.
    let orange = |img: &image::RgbImage| {
        img.pixels()
            .filter(|p| p.0[0] > 180 && p.0[1] < 140 && p.0[2] < 90)
            .count()
    };
    let first = orange(&frames[0].1);
    let most = frames.iter().map(|(_, f)| orange(f)).max().unwrap();
    println!("carrot skin in the knife's view: {first} px at the cut's start, at most {most} px");
    assert!(most > 2 * first.max(1), "{first} → {most}");
}

#[test]
fn each_slice_is_cut_through_before_it_is_played_and_its_trials_name_the_cut() {
    let streams = &cutting_run().streams;
    let events = events(streams);
    let started: Vec<(String, TrialKind, Option<String>)> = events
        .iter()
        .filter(|e| e.body.kind == EventKind::TrialStart)
        .map(|e| {
            let t = e.body.trial.clone().unwrap();
            (t.id, t.kind, t.cut_trial)
        })
        .collect();
    let expected: Vec<(String, TrialKind, Option<String>)> = HARD
        .iter()
        .chain(&SOFT)
        .flat_map(|food| {
            let cut = format!("{food}/s02/cut");
            [
                (cut.clone(), TrialKind::Cut, None),
                (format!("{food}/s02/t0"), TrialKind::Play, Some(cut)),
            ]
        })
        .collect();
    assert_eq!(started, expected);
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
        // The edge comes down to the board (z = 0) and no further, within
        // the position reading's noise (0.1 mm).
        let lowest = during.iter().map(|k| k.1[2]).fold(f64::MAX, f64::min);
        assert!(
            lowest.abs() < 1e-3,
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
        peak_push["carrot/s02/cut"] > 2.0 * peak_push["tomato/s02/cut"],
        "{peak_push:?}"
    );
}

#[test]
fn the_knife_microphone_hears_the_cut() {
    let streams = &cutting_run().streams;
    let windows = cut_windows(&events(streams));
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
    let (start, end) = windows["carrot/s02/cut"];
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

#[test]
fn a_cut_is_computed_live_and_offline_and_each_played_slice_carries_its_cut() {
    let CuttingRun {
        recording,
        features: offline_dir,
        ..
    } = cutting_run();
    let live = live_features(recording);
    assert_eq!(
        live.len(),
        2 * (HARD.len() + SOFT.len()),
        "a cut and a play per food"
    );
    let by_id: BTreeMap<&str, &TrialFeatures> =
        live.iter().map(|f| (f.trial.id.as_str(), f)).collect();
    for f in &live {
        assert!(f.missing.is_empty(), "{}: {:?}", f.trial.id, f.missing);
        let a_cut = f.a_cut.as_ref().expect("every slice here was cut");
        // Three cutting microphones, 20 MFCC means and 20 spreads each.
        assert_eq!(f.a_cut_mics, ["mic-board", "mic-knife", "mic-tongs"]);
        assert_eq!(a_cut.len(), 120, "{}", f.trial.id);
        match f.trial.kind {
            TrialKind::Cut => assert!(f.a_play.is_none() && f.z_f_m.is_none()),
            TrialKind::Play => {
                assert!(f.a_play.is_some() && f.w_g_m.is_some());
                let cut = by_id[f.trial.cut_trial.as_deref().unwrap()];
                assert_eq!(f.a_cut, cut.a_cut, "{} carries its cut's A_cut", f.trial.id);
            }
        }
    }

    let table = trials_csv(offline_dir);
    let (shape, offline) = load_npy(&offline_dir.join("a_cut.npy"));
    assert_eq!(shape, [live.len() as u64, 120]);
    for (row, f) in live.iter().enumerate() {
        assert_eq!(table[&f.trial.id]["a_cut_complete"], "true");
        let worst = offline[row * 120..(row + 1) * 120]
            .iter()
            .zip(f.a_cut.as_ref().unwrap())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-6, "{}: A_cut differs by {worst}", f.trial.id);
    }
}

#[test]
fn a_cut_tells_hard_foods_from_soft_ones() {
    let offline_dir = &cutting_run().features;
    // The cuts in A_cut's PCA space (fitted on the cuts), with hardness.
    let table = trials_csv(offline_dir);
    let (shape, projected) = load_npy(&offline_dir.join("a_cut_pca.npy"));
    let k = shape[1] as usize;
    let cuts: Vec<(String, bool, &[f64])> = projected
        .chunks_exact(k)
        .zip(trial_ids(offline_dir))
        .filter(|(_, id)| table[id]["kind"] == "cut")
        .map(|(row, id)| {
            let hardness = &table[&id]["hardness"];
            assert!(hardness == "hard" || hardness == "soft", "{id}: {hardness}");
            (id.clone(), hardness == "hard", row)
        })
        .collect();
    assert_eq!(cuts.len(), HARD.len() + SOFT.len());
    // Leave one cut out, and label it as its nearest other cut: with one
    // cut per food, the neighbour is always another food.
    let distance =
        |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum() };
    let right = cuts
        .iter()
        .filter(|(id, hard, row)| {
            let (nearest, ..) = cuts
                .iter()
                .filter(|(other, ..)| other != id)
                .map(|c| (c, distance(row, c.2)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            println!("{id}: nearest cut {}", nearest.0);
            nearest.1 == *hard
        })
        .count();
    let accuracy = right as f64 / cuts.len() as f64;
    println!("A_cut nearest-neighbour hardness (hard vs soft), leave one out: {right}/{} = {accuracy:.3}", cuts.len());
    // Chance is 1/2 (four foods of each); the margin asked is 3/8 above it.
    assert!(accuracy >= 0.5 + 0.375, "{right} of {} right", cuts.len());
}

#[test]
fn cuts_export_with_their_tools_mics_and_wrist_frames_and_import_back_with_the_same_a_cut() {
    let CuttingRun {
        streams,
        features,
        _dir: dir,
        ..
    } = cutting_run();
    let dataset = dir.join("dataset");
    let trials = 2 * (HARD.len() + SOFT.len());
    pwf_export(&dir.join("lab1.mcap"), &dataset, trials);

    // Each cut's folder holds the tools' states over the cut, each cutting
    // microphone over each of its actions, and every wrist frame exactly
    // as recorded.
    let windows = cut_windows(&events(streams));
    for (id, (cut_start, cut_end)) in &windows {
        // One slice per food here, in the folder of its slice type.
        let food = id.split('/').next().unwrap();
        let slice = std::fs::read_dir(dataset.join(food))
            .unwrap()
            .next()
            .unwrap()
            .unwrap();
        let cut_dir = slice.path().join("cut");
        let labels: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cut_dir.join("labels.json")).unwrap())
                .unwrap();
        assert_eq!(labels["format"], "pwf-dataset/2");
        assert_eq!(labels["trial"]["kind"], "cut");
        let arms: Vec<&str> = labels["arms"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["agent"].as_str().unwrap())
            .collect();
        assert_eq!(arms, ["knife", "tongs"], "{id}");
        let knife_rows = csv::Reader::from_path(cut_dir.join("knife_state.csv"))
            .unwrap()
            .records()
            .filter(|row| {
                let t: i64 = row.as_ref().unwrap()[0].parse().unwrap();
                (*cut_start..=*cut_end).contains(&t)
            })
            .count() as i64;
        // 1 kHz over the cut window.
        assert!(
            (knife_rows - (cut_end - cut_start) / 1_000_000).abs() <= 1,
            "{id}: {knife_rows} knife states over the cut"
        );
        let wavs: Vec<String> = labels["microphones"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|m| m["wavs"].as_array().unwrap().iter())
            .map(|w| w["file"].as_str().unwrap().to_owned())
            .collect();
        for mic in ["mic-board", "mic-knife", "mic-tongs"] {
            let file = format!("audio/{mic}_cut.wav");
            assert!(
                wavs.contains(&file) && cut_dir.join(&file).exists(),
                "{id}: {file}"
            );
        }
        let wrist: Vec<&serde_json::Value> = labels["images"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|i| i["agent"] == "cam-knife")
            .collect();
        assert!(wrist.len() > 10, "{id}: {} knife wrist frames", wrist.len());
        for image in wrist {
            let t_ns = image["t_ns"].as_i64().unwrap();
            let recorded = streams["pwf/lab1/cam-knife/color"]
                .iter()
                .find_map(|s| match s {
                    AnySample::Image(i) if i.t_ns == t_ns => Some(i.body.data.clone()),
                    _ => None,
                })
                .expect("the frame was recorded");
            let file = cut_dir.join(image["file"].as_str().unwrap());
            assert!(
                std::fs::read(&file).unwrap() == recorded,
                "{}",
                file.display()
            );
        }
    }
    assert_eq!(windows.len(), HARD.len() + SOFT.len());

    // Back into a recording: the same A_cut, to the last bit, and the
    // tools and wrist cameras again.
    let imported = dir.join("imported.mcap");
    pwf_import(&dataset, &imported, trials);
    let again = decoded(&read(&imported));
    for topic in CUTTING_TOPICS {
        assert!(!again[topic].is_empty(), "{topic} imported");
    }
    let features_again = dir.join("features-imported");
    pwf_features(&imported, &features_again);
    for file in [
        "trials.csv",
        "a_cut.npy",
        "a_cut_pca.json",
        "a_cut_pca.npy",
        "a_play.npy",
    ] {
        let a = std::fs::read(features.join(file)).unwrap();
        let b = std::fs::read(features_again.join(file)).unwrap();
        assert!(a == b, "{file} differs after the round trip");
    }
}
