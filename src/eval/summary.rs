//! `pwf eval-summary --reports DIR... --out DIR`: one scorecard over the
//! reports of several simulated worlds.
//!
//! One world seed is one draw of the world's items, handlings and sounds; a
//! finding that holds in one world may fail in the next. `pwf eval` reports
//! one recording (its cells a mean over evaluation seeds); this reads
//! several such reports, one per world seed, and writes `summary.md` and
//! `summary.json`: each cell the mean over the worlds with its 95 %
//! interval (the worlds' own means are the values), the paper beside it,
//! and each finding held or not on those means, with the number of worlds
//! in whose own tables it held.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use serde::Deserialize;
use serde_json::json;

use super::paper::{self, Cells};
use super::protocol::{Score, Task};
use super::{findings, findings_of, report, Row, Table2Rows};

/// Options of `pwf eval-summary`.
#[derive(Debug, clap::Args)]
pub struct SummaryArgs {
    /// Report directories of `pwf eval` (each holding `results.json`),
    /// one per world seed.
    #[arg(long, required = true, num_args = 1..)]
    pub reports: Vec<PathBuf>,
    /// Directory of the summary.
    #[arg(long)]
    pub out: PathBuf,
}

/// What the summary reads of a report's `results.json`.
#[derive(Deserialize)]
struct Results {
    world_seeds: Vec<Option<u64>>,
    seeds: Vec<u64>,
    table1: Vec<Row>,
    table2: Option<Vec<Row>>,
    table2_by_item: Option<Vec<Row>>,
}

impl Results {
    fn read(dir: &std::path::Path) -> Result<Self> {
        let path = dir.join("results.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not a results.json of this pwf eval (an older one lacks seeds and world seeds: run pwf eval again)",
                path.display()
            )
        })
    }

    /// Table 2 both ways, if the report has it.
    fn table2(&self) -> Option<Table2Rows> {
        Some((self.table2.clone()?, self.table2_by_item.clone()?))
    }
}

/// Rows over the worlds: each world's mean is one value.
fn over_worlds(worlds: &[&[Row]]) -> Vec<Row> {
    let as_one: Vec<Vec<Row>> = worlds
        .iter()
        .map(|rows| {
            rows.iter()
                .map(|row| Row {
                    name: row.name.clone(),
                    scores: row
                        .scores
                        .iter()
                        .map(|(task, s)| (*task, Score::single(s.value, s.tested, s.folds)))
                        .collect(),
                })
                .collect()
        })
        .collect();
    Row::over_seeds(as_one.iter().map(Vec::as_slice))
}

/// Runs `pwf eval-summary`.
pub fn run(args: &SummaryArgs) -> Result<()> {
    let reports = args
        .reports
        .iter()
        .map(|dir| Results::read(dir))
        .collect::<Result<Vec<_>>>()?;
    let mut worlds = Vec::new();
    for (dir, results) in args.reports.iter().zip(&reports) {
        match results.world_seeds[..] {
            [Some(seed)] => worlds.push(seed),
            _ => bail!(
                "{}: a summary's report must come from one simulated world, this one's world seeds are {:?}",
                dir.display(),
                results.world_seeds
            ),
        }
    }
    let mut distinct = worlds.clone();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len() != worlds.len() {
        bail!("the reports' world seeds repeat ({worlds:?}): each report must be another world");
    }
    let table1 = over_worlds(&reports.iter().map(|r| &r.table1[..]).collect::<Vec<_>>());
    let with_table2: Vec<Table2Rows> = reports.iter().filter_map(Results::table2).collect();
    let table2 = (with_table2.len() == reports.len()).then(|| {
        let by_food: Vec<&[Row]> = with_table2.iter().map(|(f, _)| &f[..]).collect();
        let by_item: Vec<&[Row]> = with_table2.iter().map(|(_, i)| &i[..]).collect();
        (over_worlds(&by_food), over_worlds(&by_item))
    });
    let each_world: Vec<Vec<findings::Finding>> = reports
        .iter()
        .map(|r| findings_of(&r.table1, r.table2().as_ref()))
        .collect();
    let scorecard = findings::with_seeds(
        findings_of(&table1, table2.as_ref()),
        each_world.iter().cloned(),
    );
    let closeness = findings::closeness(
        &Cells::of_rows(&table1),
        table2
            .as_ref()
            .map(|(_, by_item)| Cells::of_rows(by_item))
            .as_ref(),
        findings::NEAR_POINTS,
    );
    let per_world: Vec<String> = reports
        .iter()
        .zip(&worlds)
        .zip(&each_world)
        .map(|((r, world), world_findings)| {
            let (held, checked) = findings::tally(world_findings);
            format!(
                "world {world}: {held} of 12 ({checked} checked, {} evaluation seeds)",
                r.seeds.len()
            )
        })
        .collect();
    let behind = format!(
        "Each cell is the mean over {} world seeds ({}) of each world's report, ± the half-width of its 95 % \
         interval over the worlds (Student's t); each world's cell is itself a mean over its evaluation seeds.",
        worlds.len(),
        worlds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
    );
    let notes = [behind, report::PAPER_NOTE.to_owned()];
    let (paper1, paper2) = paper::published();
    let mut md = report::table(
        "Table 1 over the world seeds",
        &Task::TABLE1,
        &table1,
        &paper1,
        None,
        &notes,
    );
    if let Some((by_food, by_item)) = &table2 {
        md += "\n";
        md += &report::table(
            "Table 2 over the world seeds, leave one item out (the paper's)",
            &Task::TABLE2,
            by_item,
            &paper2,
            None,
            &notes[..1],
        );
        md += "\n";
        md += &report::table(
            "Table 2 over the world seeds, leave one food out",
            &Task::TABLE2,
            by_food,
            &Cells::default(),
            None,
            &notes[..1],
        );
    }
    md += "\n";
    md += &findings::markdown(&scorecard, "world seeds", &closeness).replacen('#', "##", 1);
    md += &format!("\nEach world's own tables: {}.\n", per_world.join("; "));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    report::write_file(
        &args.out,
        "summary.md",
        &format!("# Over the world seeds\n\n{md}"),
    )?;
    let summary = json!({
        "world_seeds": worlds,
        "reports": args.reports,
        "table1": table1,
        "table2": table2.as_ref().map(|(by_food, _)| by_food),
        "table2_by_item": table2.as_ref().map(|(_, by_item)| by_item),
        "findings": scorecard,
        "closeness": closeness,
    });
    report::write_file(
        &args.out,
        "summary.json",
        &serde_json::to_string_pretty(&summary)?,
    )?;
    let (held, checked) = findings::tally(&scorecard);
    println!(
        "over {} world seeds: {held} of 12 findings hold on the means ({checked} checked)",
        worlds.len()
    );
    for line in &per_world {
        println!("  {line}");
    }
    println!("{closeness}");
    println!("summary → {}: summary.md, summary.json", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::paper::PaperRow;

    /// A report's rows with the paper's values (`cells`) as their scores.
    fn rows_of(cells: &Cells, tasks: &[Task]) -> Vec<Row> {
        PaperRow::ALL
            .iter()
            .filter_map(|&row| {
                let scores: Vec<(Task, Score)> = tasks
                    .iter()
                    .filter_map(|&task| {
                        let value = cells.get(row, task)?;
                        let value = if task == Task::Width {
                            value
                        } else {
                            value / 100.0
                        };
                        Some((task, Score::single(value, 10, 1)))
                    })
                    .collect();
                let name = match row {
                    PaperRow::ResNet => "ResNet baseline: efficientnet-lite0 + MLP".to_owned(),
                    PaperRow::ClassifierAPlay => row.name().to_owned(),
                    _ => format!("Embedding, {}", row.name()),
                };
                (!scores.is_empty()).then_some(Row { name, scores })
            })
            .collect()
    }

    fn write_report(dir: &std::path::Path, world_seeds: &[u64], table1: &Cells) {
        let (_, table2) = paper::published();
        let table2 = rows_of(&table2, &Task::TABLE2);
        std::fs::create_dir_all(dir).unwrap();
        let results = json!({
            "world_seeds": world_seeds,
            "seeds": [0, 1, 2],
            "table1": rows_of(table1, &Task::TABLE1),
            "table2": table2,
            "table2_by_item": table2,
        });
        std::fs::write(dir.join("results.json"), results.to_string()).unwrap();
    }

    #[test]
    fn a_summary_averages_the_worlds_and_counts_where_each_finding_held() {
        let dir = tempfile::tempdir().unwrap();
        let (paper1, _) = paper::published();
        // World 5 has F above S on slice type (finding 6 fails there), by
        // less than it would take to move the mean past S.
        let mut swapped = paper1.clone();
        swapped.set(PaperRow::F, Task::SliceType, 41.1);
        write_report(&dir.path().join("w4"), &[4], &paper1);
        write_report(&dir.path().join("w5"), &[5], &swapped);
        let out = dir.path().join("summary");
        let args = SummaryArgs {
            reports: vec![dir.path().join("w4"), dir.path().join("w5")],
            out: out.clone(),
        };
        run(&args).unwrap();
        let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
        assert!(md.contains("mean over 2 world seeds (4, 5)"), "{md}");
        // F's slice type: the mean of 12.9 and 41.1, the paper's beside it.
        let f_row = md
            .lines()
            .find(|l| l.starts_with("| Embedding, F |"))
            .unwrap();
        assert!(f_row.contains("27.0% ± "), "{f_row}");
        assert!(f_row.contains("(12.9%)"), "{f_row}");
        assert!(md.contains("| 6 | S has the highest slice-type accuracy of the embeddings (40.5). | yes | 1 of 2 |"), "{md}");
        assert!(
            md.contains("world 4: 12 of 12") && md.contains("world 5: 11 of 12"),
            "{md}"
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["world_seeds"], json!([4, 5]));

        // Two reports of one world, or a report of several, are refused.
        write_report(&dir.path().join("again"), &[4], &paper1);
        write_report(&dir.path().join("pooled"), &[4, 5], &paper1);
        for (other, says) in [("again", "repeat"), ("pooled", "one simulated world")] {
            let args = SummaryArgs {
                reports: vec![dir.path().join("w4"), dir.path().join(other)],
                out: out.clone(),
            };
            let error = format!("{:#}", run(&args).unwrap_err());
            assert!(error.contains(says), "{other}: {error}");
        }
    }
}
