//! The paper's published values, set beside pwf's own.
//!
//! `paper-results.csv` beside this file is a copy of the cells of Table 1
//! and Table 2 of Sawhney et al., *Playing with Food* (the project's
//! `../shared/paper-results.md` says where each comes from). A report's
//! rows are matched to the paper's by what they are ([`PaperRow`]), and
//! every value is held in the paper's units: accuracy in percent, the
//! slice width's RMSE in mm ([`Cells`]).

use std::collections::BTreeMap;

use serde::Deserialize;

use super::protocol::Task;
use super::Row;

/// The paper's cells, as published.
const PUBLISHED: &str = include_str!("paper-results.csv");

/// A row of the paper's tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum PaperRow {
    /// Embedding trained on the food-type triplets.
    F,
    /// Embedding trained on the slice-type triplets.
    S,
    /// Embedding trained on the playing audio's triplets.
    APlay,
    /// Embedding trained on the cutting audio's triplets.
    ACut,
    /// Embedding trained on the proprioception's triplets.
    P,
    /// Embedding trained on audio and proprioception together.
    APlayP,
    /// The supervised image baseline.
    ResNet,
    /// A classifier with the playing audio's features as input.
    ClassifierAPlay,
}

impl PaperRow {
    /// Every row, in the paper's order: the embeddings, then the baselines.
    pub const ALL: [PaperRow; 8] = [
        PaperRow::F,
        PaperRow::S,
        PaperRow::APlay,
        PaperRow::ACut,
        PaperRow::P,
        PaperRow::APlayP,
        PaperRow::ResNet,
        PaperRow::ClassifierAPlay,
    ];

    /// The six embeddings.
    pub const EMBEDDINGS: &'static [PaperRow] = Self::ALL.split_at(6).0;

    /// The row's name in the paper and its CSV.
    pub fn name(self) -> &'static str {
        match self {
            PaperRow::F => "F",
            PaperRow::S => "S",
            PaperRow::APlay => "A_play",
            PaperRow::ACut => "A_cut",
            PaperRow::P => "P",
            PaperRow::APlayP => "A_play+P",
            PaperRow::ResNet => "ResNet",
            PaperRow::ClassifierAPlay => "Classifier w/ A_play",
        }
    }

    /// The paper's row a report's row stands for: `Embedding, F`, the
    /// ResNet baseline with this run's trunk, the classifier on A_play.
    /// Rows the paper has not (the untrained control, the classifier on
    /// A_cut, chance) stand for none.
    pub fn of(row_name: &str) -> Option<Self> {
        if let Some(metric) = row_name.strip_prefix("Embedding, ") {
            return Self::EMBEDDINGS
                .iter()
                .copied()
                .find(|r| r.name() == metric);
        }
        if row_name.starts_with("ResNet baseline") {
            return Some(PaperRow::ResNet);
        }
        (row_name == "Classifier w/ A_play").then_some(PaperRow::ClassifierAPlay)
    }
}

/// The task of a column of the paper's CSV.
fn task_of(name: &str) -> Option<Task> {
    Some(match name {
        "food_type" => Task::Food,
        "hardness" => Task::Hardness,
        "juiciness" => Task::Juiciness,
        "slice_type" => Task::SliceType,
        "slice_width_rmse" => Task::Width,
        "cooked" => Task::Cooked,
        _ => return None,
    })
}

/// A value in the paper's units: percent, or mm for the width's RMSE.
pub fn in_paper_units(task: Task, value: f64) -> f64 {
    match task {
        Task::Width => value,
        _ => 100.0 * value,
    }
}

/// One table's cells by row and task, in the paper's units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cells(BTreeMap<(PaperRow, Task), f64>);

impl Cells {
    /// The cell of `row` and `task`, if the table has it.
    pub fn get(&self, row: PaperRow, task: Task) -> Option<f64> {
        self.0.get(&(row, task)).copied()
    }

    /// Sets a cell.
    pub fn set(&mut self, row: PaperRow, task: Task, value: f64) {
        self.0.insert((row, task), value);
    }

    /// The cells of a report's rows that stand for the paper's.
    pub fn of_rows(rows: &[Row]) -> Self {
        let mut cells = Self::default();
        for row in rows {
            if let Some(paper_row) = PaperRow::of(&row.name) {
                for (task, score) in &row.scores {
                    cells.set(paper_row, *task, in_paper_units(*task, score.value));
                }
            }
        }
        cells
    }
}

#[derive(Deserialize)]
struct Record {
    table: u8,
    row: String,
    task: String,
    value: f64,
}

/// The paper's Table 1 and Table 2.
pub fn published() -> (Cells, Cells) {
    let mut tables = (Cells::default(), Cells::default());
    let mut reader = csv::Reader::from_reader(PUBLISHED.as_bytes());
    for record in reader.deserialize::<Record>() {
        let record = record.expect("the shipped paper-results.csv is well formed");
        let row = PaperRow::ALL
            .into_iter()
            .find(|r| r.name() == record.row)
            .unwrap_or_else(|| panic!("paper-results.csv: unknown row {:?}", record.row));
        let task = task_of(&record.task)
            .unwrap_or_else(|| panic!("paper-results.csv: unknown task {:?}", record.task));
        let table = match record.table {
            1 => &mut tables.0,
            _ => &mut tables.1,
        };
        table.set(row, task, record.value);
    }
    tables
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_published_cell_is_read_into_its_row_and_task() {
        let (table1, table2) = published();
        assert_eq!(table1.0.len(), 40, "5 tasks of 8 rows");
        assert_eq!(table2.0.len(), 15, "3 tasks of 5 rows");
        assert_eq!(table1.get(PaperRow::S, Task::SliceType), Some(40.5));
        assert_eq!(table1.get(PaperRow::P, Task::Width), Some(7.9));
        assert_eq!(table2.get(PaperRow::APlayP, Task::Cooked), Some(99.1));
        assert_eq!(table2.get(PaperRow::F, Task::Cooked), None);
    }

    #[test]
    fn a_reports_rows_stand_for_the_papers_by_what_they_are() {
        assert_eq!(PaperRow::of("Embedding, A_play+P"), Some(PaperRow::APlayP));
        assert_eq!(
            PaperRow::of("ResNet baseline: efficientnet-lite0 + MLP"),
            Some(PaperRow::ResNet)
        );
        assert_eq!(
            PaperRow::of("Classifier w/ A_play"),
            Some(PaperRow::ClassifierAPlay)
        );
        for other in [
            "Classifier w/ A_cut",
            "Untrained embedding (control)",
            "Embedding, Q",
        ] {
            assert_eq!(PaperRow::of(other), None, "{other}");
        }
    }
}
