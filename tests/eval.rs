//! `pwf eval` on a small simulated set recorded through the fabric: both
//! tables and both figures come out, and triplet training buys something;
//! then the live analyzer runs the models it wrote on a new run.

use std::path::Path;

use crate::common::*;
use pwf_embed::live::LiveModels;
use pwf_protocol::codec::AnySample;
use serde_json::Value;

/// A row's score on a task in `results.json`.
fn score(table: &Value, row: &str, task: &str) -> f64 {
    let row = table
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == row)
        .unwrap_or_else(|| panic!("no row {row:?}"));
    row["scores"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s[0] == task)
        .unwrap_or_else(|| panic!("{row} has no {task}"))[1]["value"]
        .as_f64()
        .unwrap()
}

fn is_png(path: &std::path::Path) -> bool {
    std::fs::read(path).is_ok_and(|bytes| bytes.starts_with(b"\x89PNG\r\n\x1a\n"))
}

/// The margin, in accuracy, by which P embeddings must beat the untrained
/// network on leave-one-food-out hardness, averaged over the two
/// evaluation seeds. The untrained embedding of a held-out food says little
/// about its hardness (it only knows how foods look); the P-trained one
/// places it near foods that pushed back alike. With 8 folds of one food
/// each, 0.10 is about one food more right; in the varied world, where a
/// slice's stiffness is drawn around its food's, one seed alone moves by
/// more than that (measured: P 0.27 and 0.35, untrained 0.00 and 0.31).
const HARDNESS_MARGIN: f64 = 0.10;

#[test]
fn eval_reports_both_tables_and_p_embeddings_beat_an_untrained_network_on_hardness() {
    let dir = scratch("eval-small");
    // Eight foods (hard, medium and soft), three with boiled variants, each
    // slice cut before it is played.
    let foods = "apple,banana,carrot,tomato,cheddar,bread,potato,kiwi";
    rig_up(
        &dir.join("rec"),
        &[
            "--foods",
            foods,
            "--slices",
            "1,2",
            "--trials",
            "3",
            "--cooked",
            "--cutting",
            "--speed",
            "max",
            // The side camera feeds no metric: at its full rate it was most
            // of this recording's bytes and time.
            "--side-fps",
            "5",
            "--side-size",
            "320x240",
        ],
        None,
    );
    let out = dir.join("report");
    let output = run_ok(
        pwf()
            .env("PWF_PYTHON", python())
            .args(["eval", "--data"])
            .arg(dir.join("rec"))
            .arg("--out")
            .arg(&out)
            .args([
                "--epochs",
                "10",
                "--classifier-steps",
                "200",
                "--seeds",
                "2",
            ]),
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("efficientnet-lite0: 247 tensors"),
        "{stderr}"
    );

    let results: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["samples"], 8 * 6 + 3 * 6, "{}", results["dropped"]);
    // The recording says which world it is; every cell is the mean of two
    // evaluation seeds, each seed's value kept, with an interval.
    let recording = std::fs::read_dir(dir.join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let run = pwf_recorder::read::run_metadata(&recording)
        .unwrap()
        .unwrap();
    assert_eq!(run["world_seed"], "1", "{run:?}");
    assert_eq!(results["world_seeds"], serde_json::json!([1]));
    assert_eq!(results["seeds"], serde_json::json!([0, 1]));
    let first_row = &results["table1"][0];
    let food = &first_row["scores"][0][1];
    let per_seed = food["per_seed"].as_array().unwrap();
    assert_eq!(per_seed.len(), 2, "{first_row}");
    let mean = (per_seed[0].as_f64().unwrap() + per_seed[1].as_f64().unwrap()) / 2.0;
    assert!(
        (food["value"].as_f64().unwrap() - mean).abs() < 1e-12,
        "{food}"
    );
    assert!(food["interval"].as_f64().unwrap() >= 0.0, "{food}");
    let table1 = &results["table1"];
    let trained = score(table1, "Embedding, P", "hardness");
    let untrained = score(table1, "Untrained embedding (control)", "hardness");
    assert!(
        trained >= untrained + HARDNESS_MARGIN,
        "P embeddings {trained:.3} vs untrained {untrained:.3} on leave-one-food-out hardness"
    );
    for row in [
        "Embedding, A_play",
        "Embedding, A_cut",
        "Embedding, A_play+P",
        "Embedding, F",
        "Embedding, S",
        "Classifier w/ A_play",
        "Classifier w/ A_cut",
    ] {
        let food = score(table1, row, "food");
        assert!((0.0..=1.0).contains(&food), "{row}: {food}");
        assert!(score(table1, row, "width") > 0.0);
    }
    assert_eq!(results["a_cut"], "in table1");

    let table1_md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    let a_cut_row = table1_md
        .lines()
        .find(|l| l.starts_with("| Embedding, A_cut | "))
        .unwrap_or_else(|| panic!("no A_cut row: {table1_md}"));
    assert!(a_cut_row.contains('%'), "{a_cut_row}");
    // The paper's value beside ours: A_cut's food type, 93.5 %.
    assert!(a_cut_row.contains("(93.5%)"), "{a_cut_row}");
    assert!(table1_md.contains("Slice width RMSE (mm)"));
    assert!(a_cut_row.contains(" ± "), "{a_cut_row}");
    assert!(
        table1_md.contains("1 simulated world seed (1)")
            && table1_md.contains("2 evaluation seeds (0–1)"),
        "{table1_md}"
    );
    // The floors every row must beat.
    let chance = score(table1, "Chance (a uniform guess)", "hardness");
    assert!((chance - 1.0 / 3.0).abs() < 1e-12, "{chance}");
    let majority = score(
        table1,
        "Always the majority class (width: the training mean)",
        "width",
    );
    assert!(majority > 0.0, "{majority}");
    // The paper's findings, each checked, printed and written.
    let findings = results["findings"].as_array().unwrap();
    assert_eq!(findings.len(), 12);
    let held = findings.iter().filter(|f| f["held"] == true).count();
    assert!(
        findings.iter().all(|f| f["held"].is_boolean()),
        "{findings:?}"
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains(&format!(
            "the paper's findings: {held} of 12 hold (12 could be checked)"
        )),
        "{stdout}"
    );
    let findings_md = std::fs::read_to_string(out.join("findings.md")).unwrap();
    assert!(
        findings_md.contains(&format!("{held} of the 12 hold"))
            && findings_md.contains("| in seeds |"),
        "{findings_md}"
    );
    assert!(findings
        .iter()
        .all(|f| f["per_seed"].as_array().unwrap().len() == 2));
    assert_eq!(results["paper"]["table1"]["P"]["hardness"], 47.1);
    let table2_md = std::fs::read_to_string(out.join("table2.md")).unwrap();
    assert!(table2_md.contains("| Cooked |"), "{table2_md}");
    // Folds of the first row's cooked score in Table 2's `table`.
    let cooked_folds = |table: &str| {
        results[table].as_array().unwrap()[0]["scores"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s[0] == "cooked")
            .unwrap()[1]["folds"]
            .clone()
    };
    // Table 2: the three foods raw and boiled, one fold per food; and the
    // paper's way, one fold per item.
    assert_eq!(cooked_folds("table2"), 3);
    assert_eq!(cooked_folds("table2_by_item"), 6);
    assert!(
        table2_md.contains("leave one item out (the paper's)")
            && table2_md.contains("Table 2, leave one food out"),
        "{table2_md}"
    );
    assert_eq!(results["split"]["by"], "slice");
    assert!(is_png(&out.join("fig_audio_pca.png")));
    assert!(is_png(&out.join("fig_embeddings_pca.png")));

    // Bad input: one clear line.
    let missing = pwf()
        .args(["eval", "--data"])
        .arg(dir.join("nothing.mcap"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!missing.status.success());
    let message = String::from_utf8_lossy(&missing.stderr);
    assert_eq!(message.trim().lines().count(), 1, "{message}");
    assert!(message.contains("nothing.mcap"), "{message}");

    live_analyzer_embeds_every_overhead_image_and_predicts_every_trial(
        &out.join("models"),
        &dir.join("live"),
    );
}

/// The heads `pwf eval` writes, by key.
const HEAD_KEYS: [&str; 6] = ["a_play", "a_cut", "p", "a_play_p", "f", "s"];

/// A second run with `--models`: every overhead image's embeddings are
/// recorded under each head's key and equal what the models compute from
/// the recorded image; every trial gets its predictions.
fn live_analyzer_embeds_every_overhead_image_and_predicts_every_trial(models: &Path, out: &Path) {
    let card: Value =
        serde_json::from_str(&std::fs::read_to_string(models.join("models.json")).unwrap())
            .unwrap();
    let tasks: Vec<&str> = card["predictors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["task"].as_str().unwrap())
        .collect();
    assert_eq!(tasks, ["food", "hardness", "juiciness"]);

    let mut rig = pwf();
    rig.args(["rig", "up", "--sim", "--out"]).arg(out).args([
        "--foods",
        "apple,carrot",
        "--slices",
        "1",
        "--trials",
        "2",
        "--speed",
        "max",
        "--models",
    ]);
    run_ok(rig.arg(models));
    let recording = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("a recording");
    let topics = decoded(&read(&recording));
    let frames = &topics["pwf/lab1/cam-overhead/color"];
    assert!(frames.len() >= 4, "{} overhead frames", frames.len());

    let loaded = LiveModels::load(models).unwrap();
    let offline: Vec<Vec<Vec<f32>>> = frames
        .iter()
        .map(|frame| {
            let AnySample::Image(frame) = frame else {
                panic!("not an image")
            };
            loaded.embed(&pwf_analyzer::embedding::decode_color(&frame.body).unwrap())
        })
        .collect();
    for (head, key) in HEAD_KEYS.iter().enumerate() {
        let topic = format!("pwf/lab1/analyzer/embedding/{key}");
        let embeddings = topics.get(&topic).unwrap_or_else(|| panic!("no {topic}"));
        assert_eq!(embeddings.len(), frames.len(), "{topic}");
        for (embedding, (frame, expected)) in embeddings.iter().zip(frames.iter().zip(&offline)) {
            let AnySample::Embedding(embedding) = embedding else {
                panic!("{topic}: not an embedding")
            };
            assert_eq!(embedding.body.image_seq, frame.seq());
            assert_eq!(
                embedding.t_ns,
                frame.t_ns(),
                "an embedding carries its image's time"
            );
            assert_eq!(embedding.body.values.len(), 64);
            assert!(embedding.body.inference_ms > 0.0);
            let worst = embedding
                .body
                .values
                .iter()
                .zip(&expected[head])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-4, "{topic}: live and offline differ by {worst}");
        }
    }

    let predictions = &topics["pwf/lab1/analyzer/predictions"];
    let mut trials: Vec<String> = predictions
        .iter()
        .map(|p| {
            let AnySample::TrialPredictions(p) = p else {
                panic!("not predictions")
            };
            let frame = frames
                .iter()
                .position(|f| f.seq() == p.body.image_seq)
                .unwrap();
            let answers = loaded.predict(&offline[frame]);
            let classes: Vec<&str> = p
                .body
                .predictions
                .iter()
                .map(|q| q.class.as_str())
                .collect();
            let expected: Vec<&str> = answers.iter().map(|a| a.class.as_str()).collect();
            assert_eq!(classes, expected, "{}", p.body.trial.id);
            p.body.trial.id.clone()
        })
        .collect();
    trials.sort();
    assert_eq!(
        trials,
        [
            "apple/s01/t0",
            "apple/s01/t1",
            "carrot/s01/t0",
            "carrot/s01/t1"
        ]
    );

    // A models directory that is not one: one clear line, before connecting.
    let bad = pwf()
        .args(["agent", "analyzer", "--models"])
        .arg(out)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let message = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(message.trim().lines().count(), 1, "{message}");
    assert!(message.contains("models.json"), "{message}");
}
