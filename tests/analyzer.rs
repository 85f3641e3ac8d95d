//! The analyzer as a researcher uses it: features live from `pwf rig up`,
//! the same features from the recording with `pwf features`, read back with
//! pandas and numpy, and a live run projecting with the fitted PCA; missing
//! data and malformed samples marked, never fatal.

use std::process::{Command, Stdio};

use crate::common::*;
use pwf_agent::runtime::encoding_of;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::Event;

const TOLERANCE: f64 = 1e-6;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOLERANCE
}

#[test]
fn live_and_offline_features_agree_and_the_fitted_pca_projects_live() {
    let dir = scratch("analyzer-live-offline");
    let protocol = [
        "--foods",
        "carrot,banana",
        "--slices",
        "1,2",
        "--speed",
        "max",
    ];
    rig_up(&dir.join("a"), &protocol, None);
    let live = live_features(&read(&dir.join("a/lab1.mcap")));
    let ids: Vec<&str> = live.iter().map(|f| f.trial.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "carrot/s01/t0",
            "carrot/s02/t0",
            "banana/s01/t0",
            "banana/s02/t0"
        ]
    );

    // The labels are the conductor's.
    let recording = read(&dir.join("a/lab1.mcap"));
    let announced: Vec<_> = decoded(&recording)["pwf/lab1/events"]
        .iter()
        .filter_map(|s| match s {
            AnySample::Event(e) => e.body.trial.clone(),
            _ => None,
        })
        .collect();
    for f in &live {
        assert!(f.missing.is_empty(), "{}: {:?}", f.trial.id, f.missing);
        assert!(announced.contains(&f.trial), "{} labels", f.trial.id);
        assert_eq!(f.a_play.as_ref().map(Vec::len), Some(2 * 3 * 2 * 20));
        let (z_f, dz, w_g) = (f.z_f_m.unwrap(), f.delta_z_m.unwrap(), f.w_g_m.unwrap());
        assert!(z_f > 0.0 && dz > 0.0 && w_g > 0.0, "{}", f.trial.id);
        // No wider than the slice can be: a cut is within 15 % of its
        // nominal thickness, an angled one a wedge to 1.5 times it, the
        // pads' yaw and the reading's noise add a little.
        let wedge = if f.trial.angle_deg == 0.0 { 1.0 } else { 1.5 };
        assert!(
            w_g < f.trial.thickness_mm * 1e-3 * 1.15 * wedge * 1.1 + 2e-3,
            "{}: grasped wider than the slice",
            f.trial.id
        );
    }

    let offline_dir = dir.join("features");
    pwf_features(&dir.join("a/lab1.mcap"), &offline_dir);
    let table = trials_csv(&offline_dir);
    let (shape, a_play) = load_npy(&offline_dir.join("a_play.npy"));
    assert_eq!(shape, [4, 240]);
    for (row, f) in live.iter().enumerate() {
        let csv = &table[&f.trial.id];
        for (column, value) in [
            ("z_f_m", f.z_f_m),
            ("delta_z_m", f.delta_z_m),
            ("w_g_m", f.w_g_m),
        ] {
            let offline: f64 = csv[column].parse().unwrap();
            assert!(close(offline, value.unwrap()), "{} {column}", f.trial.id);
        }
        assert_eq!(csv["food"], f.trial.food);
        assert_eq!(csv["hardness"], f.trial.hardness.label());
        let offline_row = &a_play[row * 240..(row + 1) * 240];
        let worst = offline_row
            .iter()
            .zip(f.a_play.as_ref().unwrap())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst <= TOLERANCE,
            "{}: A_play differs by {worst}",
            f.trial.id
        );
    }

    // pandas and numpy read the files as they are.
    let output = Command::new(python())
        .arg(python_script("read_features.py"))
        .arg(&offline_dir)
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    assert!(output.status.success(), "read_features.py failed");
    let seen: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(seen["rows"], 4);
    assert_eq!(seen["foods"], serde_json::json!(["banana", "carrot"]));
    assert_eq!(
        seen["p_dtypes"],
        serde_json::json!(["float64", "float64", "float64"])
    );
    assert_eq!(seen["a_play_shape"], serde_json::json!([4, 240]));
    assert_eq!(seen["columns"], 240);
    assert_eq!(seen["pca_shape"], serde_json::json!([4, 4]));
    assert_eq!(seen["nan_rows"], 0);
    // Under the same 10 N, soft banana gives way far more than hard carrot.
    let dz = &seen["delta_z_mm_by_food"];
    assert!(
        dz["banana"].as_f64().unwrap() > 3.0 * dz["carrot"].as_f64().unwrap(),
        "{dz}"
    );

    // The same run again, the analyzer projecting with the fitted PCA.
    let pca = offline_dir.join("a_play_pca.json");
    let mut with_pca: Vec<&str> = protocol.to_vec();
    with_pca.extend(["--pca", pca.to_str().unwrap()]);
    rig_up(&dir.join("b"), &with_pca, None);
    let projected = live_features(&read(&dir.join("b/lab1.mcap")));
    let (shape, offline_pca) = load_npy(&offline_dir.join("a_play_pca.npy"));
    assert_eq!(shape, [4, 4]);
    for (row, f) in projected.iter().enumerate() {
        let live_pca = f.a_play_pca.as_ref().expect("projected live");
        for (a, b) in live_pca.iter().zip(&offline_pca[row * 4..(row + 1) * 4]) {
            assert!(close(*a, *b), "{}: PCA {a} vs {b}", f.trial.id);
        }
    }
}

#[test]
fn missing_audio_is_marked_and_malformed_samples_do_not_stop_the_analyzer() {
    let dir = scratch("analyzer-missing");
    rig_up(
        &dir.join("a"),
        &[
            "--foods", "apple", "--slices", "1", "--trials", "2", "--speed", "max",
        ],
        None,
    );
    let original = live_features(&read(&dir.join("a/lab1.mcap")));

    let zenohd = Zenohd::start();
    let session = zenoh_client(&zenohd.endpoint);
    let log = std::fs::File::create(dir.join("analyzer.log")).unwrap();
    let mut analyzer = pwf()
        .args(["agent", "analyzer", "--settle-ms", "300"])
        .args(on_router(&zenohd.endpoint))
        .stdin(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let mut recorder = start_recorder(&dir.join("b.mcap"), &zenohd.endpoint, "recorder");
    wait_until("the analyzer and recorder", || {
        status(&session, "analyzer").is_some() && status(&session, "recorder").is_some()
    });

    // Garbage on the events key, then the run without the hand microphone.
    zenoh::Wait::wait(
        session
            .put("pwf/lab1/events", vec![0xff, 0x00, 0x13])
            .encoding(encoding_of::<Event>()),
    )
    .unwrap();
    run_ok(
        pwf()
            .arg("play")
            .arg(dir.join("a/lab1.mcap"))
            .args([
                "--max",
                "--topics",
                "pwf/lab1/{events,arm/state,mic-board/audio}",
            ])
            .args(on_router(&zenohd.endpoint)),
    );
    wait_until("features of both trials", || {
        status(&session, "recorder")
            .is_some_and(|c| c.get("pwf/lab1/analyzer/features") == Some(&2))
    });
    assert!(
        status(&session, "analyzer").is_some(),
        "the analyzer still answers"
    );
    assert_eq!(terminate(&mut recorder).code(), Some(0));
    assert_eq!(terminate(&mut analyzer).code(), Some(0));

    let marked = live_features(&read(&dir.join("b.mcap")));
    assert_eq!(marked.len(), 2);
    for (f, full) in marked.iter().zip(&original) {
        assert_eq!(f.trial, full.trial);
        // Proprioception does not need the microphone: unchanged.
        assert_eq!(
            (f.z_f_m, f.delta_z_m, f.w_g_m),
            (full.z_f_m, full.delta_z_m, full.w_g_m)
        );
        assert_eq!(f.a_play, None);
        let missing: Vec<(&str, &str)> = f
            .missing
            .iter()
            .map(|m| (m.feature.as_str(), m.reason.as_str()))
            .collect();
        assert_eq!(
            missing,
            [
                ("a_play/mic-hand/push", "no audio arrived"),
                ("a_play/mic-hand/grasp", "no audio arrived"),
                ("a_play/mic-hand/release", "no audio arrived"),
            ]
        );
    }
    let log = std::fs::read_to_string(dir.join("analyzer.log")).unwrap();
    assert!(
        log.contains("ignoring a sample on pwf/lab1/events (1 so far)"),
        "{log}"
    );
}
