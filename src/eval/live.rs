//! The models the live analyzer runs, written beside the report in
//! `REPORT_DIR/models` (`pwf rig up --models DIR`, `pwf agent analyzer
//! --models DIR`): the frozen trunk, Table 1's embedding heads, and a food,
//! hardness and juiciness classifier.
//!
//! Each classifier reads the embedding that scored best on its task in
//! Table 1, and is then fitted on every Table 1 trial (the evaluation's
//! splits and folds were for measuring; a deployed model uses all the
//! data). The card records the evaluated accuracy it was chosen by.

use std::path::Path;

use anyhow::{Context, Result};
use pwf_embed::classify::{Classifier, FitConfig};
use pwf_embed::live::{HeadCard, LiveModels, Predictor, PredictorCard};
use pwf_embed::net::head_shape;

use super::protocol::{self, Task};
use super::spaces::Metric;
use super::{Embedder, Row, Table, Training};

/// What the live analyzer predicts of each trial.
const TASKS: [Task; 3] = [Task::Food, Task::Hardness, Task::Juiciness];

/// The metric whose embedding scored best on `task`, and its score.
fn best_metric(task: Task, metrics: &[Metric], rows: &[Row]) -> (usize, f64) {
    metrics
        .iter()
        .enumerate()
        .filter_map(|(i, metric)| {
            let row = rows
                .iter()
                .find(|r| r.name == super::embedding_row_name(*metric))?;
            let (_, score) = row.scores.iter().find(|(t, _)| *t == task)?;
            Some((i, score.value))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("Table 1 scores every embedding on its tasks")
}

/// Writes the live models of Table 1's embeddings into `dir`; returns the
/// card's summary lines.
pub fn write(
    dir: &Path,
    training: &Training,
    table: &Table,
    metrics: &[Metric],
    embedders: &[Embedder],
    rows: &[Row],
    fit: &FitConfig,
) -> Result<Vec<String>> {
    let kind = training.args.trunk;
    let mut heads = Vec::new();
    for (metric, embedder) in metrics.iter().zip(embedders) {
        let Embedder::Head(head) = embedder else {
            unreachable!("live models are written for the frozen trunk only");
        };
        let card = HeadCard {
            metric: metric.name().into(),
            key: metric.key().into(),
            shape: head_shape(kind),
        };
        heads.push((card, head.clone()));
    }
    let mut predictors = Vec::new();
    let mut summary = Vec::new();
    for task in TASKS {
        let (best, accuracy) = best_metric(task, metrics, rows);
        let inputs = training.embed(&embedders[best], &table.samples, &table.features);
        let (labels, classes) = protocol::classes(task, &table.samples);
        let classifier = Classifier::fit(&inputs, &labels, classes.len(), fit);
        summary.push(format!(
            "{}: from the {} embedding ({:.1} % in Table 1)",
            task.heading(),
            metrics[best].name(),
            accuracy * 100.0
        ));
        predictors.push(Predictor {
            card: PredictorCard {
                task: task.key().into(),
                metric: metrics[best].name().into(),
                classes,
                hidden: fit.hidden,
                standardizer: classifier.standardizer.clone(),
                evaluated_accuracy: accuracy,
            },
            classifier,
        });
    }
    let data: Vec<String> = training
        .args
        .data
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let models = LiveModels::new(
        training.trunk.clone(),
        training.args.input_size,
        format!(
            "{} trials of raw foods from {}, pwf eval --seed {}",
            table.samples.len(),
            data.join(", "),
            training.args.seed
        ),
        heads,
        predictors,
    );
    models
        .save(dir)
        .with_context(|| format!("writing the live models to {}", dir.display()))?;
    Ok(summary)
}
