//! The report files: `table1.md` and `table2.md` in the paper's layout, each
//! cell with the paper's published value beside it ([`super::paper`]);
//! `findings.md`, the paper's twelve findings checked on them
//! ([`super::findings`]); and `results.json` with every number behind them.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use pwf_embed::classify::FitConfig;
use pwf_embed::fine_tune::FineTuneConfig;
use pwf_embed::net::EMBEDDING_DIM;
use pwf_embed::train::TrainConfig;
use pwf_embed::trunk::TrunkKind;
use serde_json::json;

use super::dataset::Sample;
use super::findings::{self, Finding};
use super::paper::{self, Cells, PaperRow};
use super::protocol::{Split, SplitBy, Task};
use super::{Row, Stages};

/// Everything a report states.
pub struct Report<'a> {
    /// The image trunk.
    pub trunk: TrunkKind,
    /// Whether the trunk was trained too.
    pub fine_tune: bool,
    /// How the fine-tuned baseline row trained, when there is one.
    pub fine_tuned_baseline: Option<FineTuneConfig>,
    /// Every usable trial.
    pub samples: &'a [Sample],
    /// Trials left out, with the reason.
    pub dropped: &'a [(String, String)],
    /// Table 1's split.
    pub split: &'a Split,
    /// What the split holds out.
    pub split_by: SplitBy,
    /// Table 1's rows.
    pub table1: &'a [Row],
    /// Why Table 1 has no A_cut row, when it has none.
    pub without_a_cut: Option<&'a str>,
    /// Table 2's rows when the data has boiled foods: leave one food out
    /// (raw and boiled together), and leave one food item out (the paper's
    /// leave-one-class-out).
    pub table2: Option<(&'a [Row], &'a [Row])>,
    /// Wall time of each stage.
    pub stages: &'a Stages,
    /// How the embeddings were trained.
    pub training: &'a TrainConfig,
    /// How the classifiers were fitted.
    pub fit: &'a FitConfig,
    /// The paper's findings, checked on the tables.
    pub findings: &'a [Finding],
    /// The evaluation seeds each cell is the mean over.
    pub seeds: std::ops::Range<u64>,
    /// The recordings' world seeds ([`super::dataset::Dataset::world_seeds`]).
    pub world_seeds: &'a [Option<u64>],
    /// How near the cells are to the paper's ([`findings::closeness`]).
    pub closeness: &'a str,
}

impl Report<'_> {
    /// What stands behind every cell: world seeds and evaluation seeds.
    fn behind(&self) -> String {
        let mut worlds: Vec<u64> = self.world_seeds.iter().flatten().copied().collect();
        worlds.sort_unstable();
        worlds.dedup();
        let unseeded = self.world_seeds.iter().filter(|s| s.is_none()).count();
        let mut parts = Vec::new();
        if !worlds.is_empty() {
            let list: Vec<String> = worlds.iter().map(u64::to_string).collect();
            parts.push(format!(
                "{} simulated world seed{} ({})",
                worlds.len(),
                if worlds.len() == 1 { "" } else { "s" },
                list.join(", ")
            ));
        }
        if unseeded > 0 {
            parts.push(format!(
                "{unseeded} recording{} without a world seed (a real rig's, or recorded before pwf kept the seed)",
                if unseeded == 1 { "" } else { "s" }
            ));
        }
        let seeds = self.seeds.end - self.seeds.start;
        let evaluation = if seeds == 1 {
            format!("1 evaluation seed ({}): no interval", self.seeds.start)
        } else {
            format!(
                "{seeds} evaluation seeds ({}–{}), each making its own split, embeddings and classifiers: \
                 each cell is their mean ± the half-width of its 95 % interval (Student's t)",
                self.seeds.start,
                self.seeds.end - 1
            )
        };
        format!("Behind each cell: {}; {evaluation}.", parts.join(" and "))
    }
}

/// What the parentheses in a table are.
pub const PAPER_NOTE: &str = "In parentheses: the paper's published value (Sawhney et al., *Playing with Food*, \
    Tables 1 and 2, from src/eval/paper-results.csv), for the rows the paper has. findings.md checks the \
    paper's twelve findings on these tables.";

/// A cell: accuracy as a percentage, the width RMSE in mm, then the
/// paper's value of the same row and task, if it has one.
fn cell(task: Task, row: &Row, paper: &Cells) -> String {
    let ours = match row.scores.iter().find(|(t, _)| *t == task) {
        Some((Task::Width, score)) => match score.interval {
            Some(half) => format!("{:.2} ± {half:.2}", score.value),
            None => format!("{:.2}", score.value),
        },
        Some((_, score)) => match score.interval {
            Some(half) => format!("{:.1}% ± {:.1}", 100.0 * score.value, 100.0 * half),
            None => format!("{:.1}%", 100.0 * score.value),
        },
        None => "—".into(),
    };
    match PaperRow::of(&row.name).and_then(|r| paper.get(r, task)) {
        Some(published) if task == Task::Width => format!("{ours} ({published:.1})"),
        Some(published) => format!("{ours} ({published:.1}%)"),
        None => ours,
    }
}

/// A table in Markdown: a row per report row, each cell with the paper's
/// value beside it, then the notes.
pub fn table(
    title: &str,
    tasks: &[Task],
    rows: &[Row],
    paper: &Cells,
    placeholder: Option<(&str, &str)>,
    notes: &[String],
) -> String {
    let mut md = format!("# {title}\n\n| Triplet metric / model | ");
    md += &tasks
        .iter()
        .map(|t| t.heading())
        .collect::<Vec<_>>()
        .join(" | ");
    md += " |\n|---|";
    md += &"---|".repeat(tasks.len());
    md += "\n";
    let mut write_row = |name: &str, cells: Vec<String>| {
        let _ = writeln!(md, "| {name} | {} |", cells.join(" | "));
    };
    for row in rows {
        write_row(
            &row.name,
            tasks.iter().map(|&t| cell(t, row, paper)).collect(),
        );
        if let Some((after, text)) = placeholder {
            if row.name == after {
                write_row("Embedding, A_cut", vec![text.to_owned(); tasks.len()]);
            }
        }
    }
    md += "\n";
    for note in notes {
        md += &format!("- {note}\n");
    }
    md
}

/// Writes the report files into `dir`.
pub fn write(dir: &Path, report: &Report) -> Result<()> {
    let raw = report
        .samples
        .iter()
        .filter(|s| !s.features.trial.cooked)
        .count();
    let foods: std::collections::BTreeSet<String> = report
        .samples
        .iter()
        .filter(|s| !s.features.trial.cooked)
        .map(Sample::food_item)
        .collect();
    let mode = if report.fine_tune {
        "fine-tuned end to end"
    } else {
        "frozen, trained on its cached features"
    };
    let common = [
        report.behind(),
        format!(
            "Embeddings: {} trunk ({mode}) then three linear layers ({}→{}→{}→{EMBEDDING_DIM}, ReLU after the first two), \
             triplet margin loss (margin {}), {} epochs, batch {}, Adam lr {}.",
            report.trunk,
            report.trunk.feature_dim(),
            pwf_embed::net::HEAD_HIDDEN[0],
            pwf_embed::net::HEAD_HIDDEN[1],
            report.training.margin,
            report.training.epochs,
            report.training.batch_size,
            report.training.learning_rate,
        ),
        format!(
            "Classifiers: 3-layer MLPs ({}→{}, ReLU), inputs standardised, {} full-batch Adam steps, lr {}.",
            report.fit.hidden[0], report.fit.hidden[1], report.fit.steps, report.fit.learning_rate
        ),
        "\"ResNet baseline\" is the paper's supervised image baseline with this run's trunk: the same pretrained \
         trunk's features into a 3-layer MLP trained on each task's labels (frozen trunk)."
            .into(),
        "\"Untrained embedding\" is the head before any triplet training: what the trained rows must beat. \
         \"Always the majority class\" predicts the training set's commonest class (the width: its mean); \
         \"Chance\" guesses uniformly among the classes: any row at or below them has learnt nothing."
            .into(),
        PAPER_NOTE.into(),
    ];
    let mut notes1 = vec![format!(
        "{raw} trials of {} raw foods. Food type, slice type and width: seeded split, {} ({} test, {} train); \
         hardness and juiciness: leave one food out, averaged over the {} folds.",
        foods.len(),
        report.split_by.describe(),
        report.split.test.len(),
        report.split.train.len(),
        foods.len()
    )];
    if report.without_a_cut.is_none() && report.split_by == SplitBy::Trial {
        notes1.push(
            "A slice's trials share its cut, so they share one A_cut, and the split tests one trial of a slice whose \
             other trials are in training: the A_cut classifier's food, slice type and width scores are recall of a \
             cut it was trained on, not generalisation. Its hardness and juiciness (leave one food out) are not."
                .into(),
        );
    }
    if let Some(config) = &report.fine_tuned_baseline {
        notes1.push(format!(
            "\"Trunk fine-tuned on the labels\" is the paper's image baseline as the paper trained it: the pretrained \
             trunk and a 3-layer head ({}→{}, ReLU) trained end to end on each task's labels, {} epochs, batch {}, \
             Adam lr {}. Hardness and juiciness are not run: leaving one food out would fine-tune once a fold. \
             The report's stages give its cost.",
            config.hidden[0], config.hidden[1], config.epochs, config.batch_size, config.learning_rate
        ));
    }
    notes1.extend(common.iter().cloned());
    let (paper1, paper2) = paper::published();
    let table1 = table(
        "Table 1: embeddings by triplet metric, and baselines",
        &Task::TABLE1,
        report.table1,
        &paper1,
        report.without_a_cut.map(|why| ("Embedding, A_play", why)),
        &notes1,
    );
    write_file(dir, "table1.md", &table1)?;
    let table2 = match report.table2 {
        Some((by_food, by_item)) => {
            let mut item_notes = vec![
                "Raw and boiled items of the foods that come both ways, each item a class (the paper's 14); every \
                 score leaves one item out, as the paper does, averaged over the folds. The held-out item's other way \
                 (raw for a boiled one) is in training: the second table below holds out both."
                    .to_owned(),
            ];
            item_notes.extend(common.iter().cloned());
            let food_notes = [
                "The same rows, each score leaving one food out, its raw and boiled items together: the classifier \
                 has never seen the food at all. The paper has no such table; its values are not set beside these."
                    .to_owned(),
            ];
            table(
                "Table 2: raw and boiled foods, leave one item out (the paper's)",
                &Task::TABLE2,
                by_item,
                &paper2,
                None,
                &item_notes,
            ) + "\n"
                + &table(
                    "Table 2, leave one food out",
                    &Task::TABLE2,
                    by_food,
                    &Cells::default(),
                    None,
                    &food_notes,
                )
        }
        None => "# Table 2: raw and boiled foods\n\nNo boiled foods in the data: record with `pwf rig up --sim --cooked`.\n".into(),
    };
    write_file(dir, "table2.md", &table2)?;
    write_file(
        dir,
        "findings.md",
        &findings::markdown(report.findings, "evaluation seeds", report.closeness),
    )?;
    let results = json!({
        "trunk": report.trunk,
        "fine_tune": report.fine_tune,
        "fine_tuned_baseline": report.fine_tuned_baseline,
        "embedding_dim": EMBEDDING_DIM,
        "training": report.training,
        "classifiers": report.fit,
        "samples": report.samples.len(),
        "dropped": report.dropped,
        "split": {
            "by": report.split_by,
            "train": report.split.train.len(),
            "test": report.split.test.len(),
        },
        "table1": report.table1,
        "a_cut": report.without_a_cut.unwrap_or("in table1"),
        "table2": report.table2.map(|(by_food, _)| by_food),
        "table2_by_item": report.table2.map(|(_, by_item)| by_item),
        "stages_s": report.stages,
        "paper": {
            "source": "src/eval/paper-results.csv",
            "table1": paper_json(&paper1),
            "table2": paper_json(&paper2),
        },
        "findings": report.findings,
        "closeness": report.closeness,
        "seeds": report.seeds.clone().collect::<Vec<u64>>(),
        "world_seeds": report.world_seeds,
    });
    write_file(
        dir,
        "results.json",
        &serde_json::to_string_pretty(&results)?,
    )
}

/// The paper's cells by row and task key, in its units (percent; mm).
fn paper_json(cells: &Cells) -> serde_json::Value {
    let mut rows = serde_json::Map::new();
    for row in PaperRow::ALL {
        let tasks: serde_json::Map<String, serde_json::Value> = [
            Task::Food,
            Task::Hardness,
            Task::Juiciness,
            Task::SliceType,
            Task::Width,
            Task::Cooked,
        ]
        .into_iter()
        .filter_map(|t| Some((t.key().to_owned(), json!(cells.get(row, t)?))))
        .collect();
        if !tasks.is_empty() {
            rows.insert(row.name().to_owned(), tasks.into());
        }
    }
    rows.into()
}

/// Writes `text` into `dir/name`.
pub fn write_file(dir: &Path, name: &str, text: &str) -> Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}
