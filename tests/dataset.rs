//! Datasets in the paper's layout: a recorded run exported to folders by
//! food, slice and trial, checked file by file against the recording, then
//! imported back into a recording whose features are the original's.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::*;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{Action, AudioChunk, Event, EventKind, Image, ImageEncoding};
use pwf_protocol::Sample;

/// The recorded samples of `key`, decoded, in capture order.
fn samples<T>(
    decoded: &BTreeMap<String, Vec<AnySample>>,
    key: &str,
    pick: impl Fn(&AnySample) -> Option<Sample<T>>,
) -> Vec<Sample<T>> {
    let mut out: Vec<Sample<T>> = decoded[key].iter().filter_map(pick).collect();
    out.sort_by_key(|s| s.t_ns);
    out
}

/// Each trial's action windows, `(action, start, end)`, by trial id.
fn windows(events: &[Sample<Event>]) -> BTreeMap<String, Vec<(String, i64, i64)>> {
    let mut out: BTreeMap<String, Vec<(String, i64, i64)>> = BTreeMap::new();
    let mut started = BTreeMap::new();
    for e in events {
        let (Some(trial), Some(action)) = (&e.body.trial, e.body.action) else {
            continue;
        };
        let name = serde_json::to_value(action)
            .unwrap()
            .as_str()
            .unwrap()
            .to_owned();
        match e.body.kind {
            EventKind::ActionStart => {
                started.insert((trial.id.clone(), action), e.t_ns);
            }
            EventKind::ActionEnd => {
                let start = started[&(trial.id.clone(), action)];
                out.entry(trial.id.clone())
                    .or_default()
                    .push((name, start, e.t_ns));
            }
            _ => {}
        }
    }
    out
}

/// The recorded frames `first..end` of `chunks`, as their little-endian bytes.
fn recorded_frames(chunks: &[Sample<AudioChunk>], first: u64, end: u64) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut next = first;
    for c in chunks {
        let (from, frames) = (c.body.first_frame, c.body.frames() as u64);
        if from + frames <= first || from >= end {
            continue;
        }
        assert_eq!(from, next, "the recording has a gap at frame {next}");
        bytes.extend_from_slice(&c.body.data);
        next = from + frames;
    }
    assert_eq!(next, end, "the recording ends before frame {end}");
    bytes
}

fn read_text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_run_exported_in_the_paper_s_layout_imports_back_with_the_same_features() {
    let dir = scratch("dataset");
    // 4 trials: apple and boiled apple, slices 1 and 2.
    let protocol = [
        "--foods", "apple", "--slices", "1,2", "--trials", "1", "--cooked", "--speed", "max",
    ];
    let up = rig_up(&dir.join("run"), &protocol, None);
    // Its progress, in plain lines (stdout is not a terminal here): each
    // trial as it starts, and the last one done.
    let said = String::from_utf8_lossy(&up.stdout);
    let progress: Vec<&str> = said.lines().filter(|l| l.starts_with("trials: ")).collect();
    assert!(
        progress[0].starts_with("trials: 0/4 trials (0 %)"),
        "{said}"
    );
    assert!(progress[0].contains(": apple/s01/t0"), "{said}");
    assert!(
        progress
            .iter()
            .any(|l| l.starts_with("trials: 4/4 trials (100 %)")),
        "{said}"
    );
    let original = dir.join("run/lab1.mcap");
    let dataset = dir.join("dataset");
    pwf_export(&original, &dataset, 4);
    assert!(read_text(&dataset.join("README.md")).contains("labels.json"));

    // Every trial's folder holds its samples exactly as recorded.
    let decoded = decoded(&read(&original));
    let events = samples(&decoded, "pwf/lab1/events", |s| match s {
        AnySample::Event(e) => Some(e.clone()),
        _ => None,
    });
    let windows = windows(&events);
    assert_eq!(windows.len(), 4);
    for (id, actions) in &windows {
        let (food, slice) = match id.split('/').collect::<Vec<_>>()[..] {
            [food, slice, _] => (food.replace("-boiled", "_boiled"), &slice[1..]),
            _ => panic!("trial id {id}"),
        };
        let trial_dir = dataset
            .join(food)
            .join(format!("slice_{slice}"))
            .join("trial_0");
        let labels: serde_json::Value =
            serde_json::from_str(&read_text(&trial_dir.join("labels.json"))).unwrap();
        assert_eq!(labels["trial"]["id"], id.as_str());
        assert_eq!(labels["trial"]["cooked"], id.contains("boiled"));
        let labelled: Vec<(String, i64, i64)> = labels["actions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| {
                let action = w["action"].as_str().unwrap().to_owned();
                (
                    action,
                    w["start_ns"].as_i64().unwrap(),
                    w["end_ns"].as_i64().unwrap(),
                )
            })
            .collect();
        assert_eq!(&labelled, actions, "{id}");

        // Audio: a WAV per microphone and action, the recorded frames bit
        // for bit, from the chunk the action starts in.
        for mic in ["mic-board", "mic-hand"] {
            let chunks = samples(&decoded, &format!("pwf/lab1/{mic}/audio"), |s| match s {
                AnySample::AudioChunk(c) => Some(c.clone()),
                _ => None,
            });
            for (action, start, end) in actions {
                let path = trial_dir.join(format!("audio/{mic}_{action}.wav"));
                let mut wav = hound::WavReader::open(&path).unwrap();
                assert_eq!(wav.spec().sample_rate, 48_000);
                assert_eq!(wav.spec().sample_format, hound::SampleFormat::Float);
                let samples: Vec<f32> = wav.samples::<f32>().map(Result::unwrap).collect();
                let seconds = samples.len() as f64 / 48_000.0;
                let window = (end - start) as f64 * 1e-9;
                assert!(
                    seconds >= window && seconds <= window + 0.021,
                    "{path:?}: {seconds} s for a {window} s window"
                );
                let entry = labels["microphones"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|m| m["agent"] == mic)
                    .unwrap()["wavs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|w| w["action"] == action.as_str())
                    .unwrap()
                    .clone();
                assert_eq!(entry["missing_frames"], 0);
                let first = entry["first_frame"].as_u64().unwrap();
                let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
                assert!(
                    bytes == recorded_frames(&chunks, first, first + samples.len() as u64),
                    "{path:?} differs from the recording"
                );
            }
        }

        // The arm at 1 kHz from the first action to the last.
        let mut arm_csv = csv::Reader::from_path(trial_dir.join("arm_state.csv")).unwrap();
        assert_eq!(arm_csv.headers().unwrap().len(), 37);
        let rows = arm_csv.records().count();
        let span_ms = (actions.last().unwrap().2 - actions[0].1) as f64 * 1e-6;
        assert!(
            (rows as f64 - span_ms).abs() <= 2.0,
            "{id}: {rows} arm rows over {span_ms} ms"
        );

        // The overhead frames before and after, colour as recorded, depth
        // 16-bit millimetres.
        for (name, stream, action) in [
            ("overhead_before", "color", Action::CaptureBefore),
            ("overhead_after", "color", Action::CaptureAfter),
            ("depth_before", "depth", Action::CaptureBefore),
            ("depth_after", "depth", Action::CaptureAfter),
        ] {
            let action_name = serde_json::to_value(action).unwrap();
            let (_, start, end) = actions
                .iter()
                .find(|(a, _, _)| *a == action_name.as_str().unwrap())
                .unwrap();
            let frames: Vec<Sample<Image>> = samples(
                &decoded,
                &format!("pwf/lab1/cam-overhead/{stream}"),
                |s| match s {
                    AnySample::Image(i) if (*start..=*end).contains(&i.t_ns) => Some(i.clone()),
                    _ => None,
                },
            );
            assert_eq!(frames.len(), 1, "{id} {name}");
            let recorded = &frames[0].body;
            let png = image::open(trial_dir.join(format!("{name}.png"))).unwrap();
            let format = match recorded.encoding {
                ImageEncoding::Jpeg => image::ImageFormat::Jpeg,
                _ => image::ImageFormat::Png,
            };
            let original = image::load_from_memory_with_format(&recorded.data, format).unwrap();
            assert_eq!(png, original, "{id} {name}");
            if stream == "depth" {
                assert!(matches!(png, image::DynamicImage::ImageLuma16(_)));
            }
        }
    }

    // Back into a recording: complete, viewable, and with the features of
    // the original, to the last bit.
    let imported = dir.join("imported.mcap");
    pwf_import(&dataset, &imported, 4);
    let summary = pwf_recorder::read::summarize(&imported).unwrap();
    assert!(summary.stats().values().all(|s| s.missed == 0));
    assert!(summary
        .views
        .keys()
        .any(|t| t.ends_with("cam-overhead/color")));
    assert!(summary.views.keys().any(|t| t.ends_with("mic-board/audio")));
    for (recording, out) in [
        (&original, "features-original"),
        (&imported, "features-imported"),
    ] {
        pwf_features(recording, &dir.join(out));
    }
    for file in [
        "trials.csv",
        "a_play.npy",
        "a_play_pca.json",
        "a_play_pca.npy",
    ] {
        let a = std::fs::read(dir.join("features-original").join(file)).unwrap();
        let b = std::fs::read(dir.join("features-imported").join(file)).unwrap();
        assert!(a == b, "{file} differs after the round trip");
    }
    let table = read_text(&dir.join("features-imported/trials.csv"));
    assert_eq!(table.lines().count(), 5);
    assert!(
        table.lines().skip(1).all(|row| row.contains(",true,")),
        "every trial has complete A_play:\n{table}"
    );
}

#[test]
fn bad_input_to_export_and_import_is_one_clear_line() {
    let dir = scratch("dataset-bad");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(dir.join("not.mcap"), b"hello").unwrap();
    std::fs::write(empty.join("labels.json"), b"{\"format\": 3}").unwrap();
    let taken = dir.join("taken");
    std::fs::create_dir_all(&taken).unwrap();
    std::fs::write(taken.join("notes.txt"), b"mine").unwrap();
    for (args, says) in [
        (
            vec![
                "export".into(),
                dir.join("not.mcap"),
                "--out".into(),
                dir.join("x"),
            ],
            "not.mcap",
        ),
        (
            vec![
                "export".into(),
                dir.join("not.mcap"),
                "--out".into(),
                taken.clone(),
            ],
            "is not empty",
        ),
        (
            vec![
                "import".into(),
                dir.join("nothing-here"),
                "--out".into(),
                dir.join("y.mcap"),
            ],
            "nothing-here",
        ),
        (
            vec![
                "import".into(),
                empty.clone(),
                "--out".into(),
                dir.join("z.mcap"),
            ],
            "is not a pwf labels file",
        ),
    ] {
        let output = pwf().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
    assert_eq!(
        std::fs::read(taken.join("notes.txt")).unwrap(),
        b"mine",
        "a refused export leaves the folder alone"
    );
}
