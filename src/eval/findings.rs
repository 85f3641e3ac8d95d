//! The paper's twelve findings, each a named check on a report's tables.
//!
//! `../shared/paper-results.md` lists what the paper concludes from its two
//! tables, each stated so that the tables alone can check it. Here each is
//! a check on a report's cells ([`Cells`]), held or not, with the numbers
//! that decide it. "Best" is strict: a tie is not the highest. "All rows"
//! are the paper's rows that the report has; a finding whose rows or table
//! the report lacks cannot be checked, and says so.
//!
//! The paper's own tables hold all twelve (a unit test checks it), so a
//! finding that fails on pwf's tables is a difference from the paper, not
//! a wrong check.

use serde::Serialize;

use super::paper::{Cells, PaperRow};
use super::protocol::Task;

/// One finding, checked.
#[derive(Debug, Clone, Serialize)]
pub struct Finding {
    /// Its number in paper-results.md.
    pub number: u8,
    /// What the paper found.
    pub statement: &'static str,
    /// Whether the report shows it; `None` if it cannot be checked.
    pub held: Option<bool>,
    /// The numbers that decide it, or why it cannot be checked.
    pub numbers: String,
    /// Whether it held in each evaluation seed's own tables (the tables'
    /// means decide `held`).
    pub per_seed: Vec<Option<bool>>,
}

impl Finding {
    /// In how many seeds it held, of those in which it could be checked.
    pub fn seeds_held(&self) -> (usize, usize) {
        let checked = self.per_seed.iter().flatten().count();
        let held = self.per_seed.iter().filter(|h| **h == Some(true)).count();
        (held, checked)
    }
}

/// The findings checked on the means, with each seed's outcome beside
/// them (`seeds` gives each seed's findings, in the same order).
pub fn with_seeds(
    on_means: Vec<Finding>,
    seeds: impl Iterator<Item = Vec<Finding>>,
) -> Vec<Finding> {
    let seeds: Vec<Vec<Finding>> = seeds.collect();
    on_means
        .into_iter()
        .enumerate()
        .map(|(i, finding)| Finding {
            per_seed: seeds.iter().map(|s| s[i].held).collect(),
            ..finding
        })
        .collect()
}

/// Whether a lower value is the better one.
fn lower_is_better(task: Task) -> bool {
    task == Task::Width
}

/// The value of each of `rows` the cells have, on `task`, best first.
fn ranked(cells: &Cells, rows: &[PaperRow], task: Task) -> Vec<(PaperRow, f64)> {
    let mut present: Vec<(PaperRow, f64)> = rows
        .iter()
        .filter_map(|&r| cells.get(r, task).map(|v| (r, v)))
        .collect();
    present.sort_by(|a, b| {
        let order = a.1.total_cmp(&b.1);
        if lower_is_better(task) {
            order
        } else {
            order.reverse()
        }
    });
    present
}

fn show(entries: &[(PaperRow, f64)]) -> String {
    entries
        .iter()
        .map(|(r, v)| format!("{} {v:.1}", r.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What a check found: held or not, and its numbers.
type Outcome = (Option<bool>, String);

fn unknown(why: impl Into<String>) -> Outcome {
    (None, why.into())
}

/// `winners` (any of them) strictly best among `among` on `task`.
fn best(cells: &Cells, winners: &[PaperRow], among: &[PaperRow], task: Task) -> Outcome {
    let ranked = ranked(cells, among, task);
    let Some(&(top, value)) = ranked.first() else {
        return unknown(format!("no {} scores", task.key()));
    };
    if ranked.len() < 2 {
        return unknown(format!("only {} has a {} score", top.name(), task.key()));
    }
    if !winners.iter().any(|w| cells.get(*w, task).is_some()) {
        let names: Vec<&str> = winners.iter().map(|w| w.name()).collect();
        return unknown(format!("no {} row", names.join(" or ")));
    }
    let runner_up = ranked[1].1;
    let held = winners.contains(&top) && value != runner_up;
    (Some(held), show(&ranked[..ranked.len().min(3)]))
}

/// Each of `rows` at least `threshold` on `task`.
fn at_least(cells: &Cells, rows: &[PaperRow], task: Task, threshold: f64) -> Outcome {
    let present: Vec<(PaperRow, f64)> = rows
        .iter()
        .filter_map(|&r| cells.get(r, task).map(|v| (r, v)))
        .collect();
    if present.is_empty() {
        return unknown(format!("no {} score of {}", task.key(), rows[0].name()));
    }
    let held = present.iter().all(|(_, v)| *v >= threshold);
    (
        Some(held),
        format!("{} (at least {threshold})", show(&present)),
    )
}

/// `Some` of table 2's cells, or the reason a Table 2 finding cannot be
/// checked.
fn table2(cells: Option<&Cells>) -> Result<&Cells, Outcome> {
    cells.ok_or_else(|| unknown("no Table 2 (no boiled foods in the data)"))
}

/// Every finding on a report's Table 1 and, when it has one, Table 2.
pub fn check(table1: &Cells, table2_cells: Option<&Cells>) -> Vec<Finding> {
    use PaperRow::*;
    let all = PaperRow::ALL;
    let embeddings = PaperRow::EMBEDDINGS;
    let t2 = table2(table2_cells);
    let on_t2 = |check: &dyn Fn(&Cells) -> Outcome| match &t2 {
        Ok(cells) => check(cells),
        Err(why) => why.clone(),
    };
    let outcomes: [(&'static str, Outcome); 12] = [
        (
            "ResNet has the highest food-type accuracy of all rows (98.9).",
            best(table1, &[ResNet], &all, Task::Food),
        ),
        (
            "S and P are the two embeddings worst at food type (17.1, 49.5): triplets that ignore the food's identity lose it.",
            two_worst(table1, embeddings, Task::Food),
        ),
        (
            "The audio embeddings keep food identity without any food label: A_play (and A_cut, where cut) at 80 % or more on food type (85.7, 93.5).",
            at_least(table1, &[APlay, ACut], Task::Food, 80.0),
        ),
        (
            "P has the highest hardness accuracy of all rows (47.1).",
            best(table1, &[P], &all, Task::Hardness),
        ),
        (
            "P has the lowest slice-width RMSE of all rows (7.9 mm).",
            best(table1, &[P], &all, Task::Width),
        ),
        (
            "S has the highest slice-type accuracy of the embeddings (40.5).",
            best(table1, &[S], embeddings, Task::SliceType),
        ),
        (
            "An audio embedding (A_play or A_cut) has the highest juiciness accuracy of all rows (46.0).",
            best(table1, &[APlay, ACut], &all, Task::Juiciness),
        ),
        (
            "On each of hardness, juiciness, slice type and slice width, at least one embedding beats ResNet.",
            embeddings_beat_resnet(table1),
        ),
        (
            "A_play+P is best of all rows on hardness (99.7).",
            on_t2(&|c| best(c, &[APlayP], &all, Task::Hardness)),
        ),
        (
            "A_play+P is best of all rows on cooked (99.1), and also on juiciness (70.6).",
            on_t2(&|c| {
                let (cooked, on_cooked) = best(c, &[APlayP], &all, Task::Cooked);
                let (juicy, on_juicy) = best(c, &[APlayP], &all, Task::Juiciness);
                let held = match (cooked, juicy) {
                    (Some(a), Some(b)) => Some(a && b),
                    _ => None,
                };
                (held, format!("cooked: {on_cooked}; juiciness: {on_juicy}"))
            }),
        ),
        (
            "The A_play embedding tells cooked from raw at 90 % or more (98.9), although no cooked label trained it.",
            on_t2(&|c| at_least(c, &[APlay], Task::Cooked, 90.0)),
        ),
        (
            "P is the embedding worst at cooked (60.6), and below ResNet (90.4).",
            on_t2(&|c| {
                let ranked = ranked(c, embeddings, Task::Cooked);
                let (Some(p), Some(resnet)) = (c.get(P, Task::Cooked), c.get(ResNet, Task::Cooked))
                else {
                    return unknown("no cooked score of P or ResNet");
                };
                let worst = ranked.iter().all(|&(r, v)| r == P || v > p);
                (
                    Some(worst && p < resnet && ranked.len() > 1),
                    format!("{}; ResNet {resnet:.1}", show(&ranked)),
                )
            }),
        ),
    ];
    outcomes
        .into_iter()
        .enumerate()
        .map(|(i, (statement, (held, numbers)))| Finding {
            number: i as u8 + 1,
            statement,
            held,
            numbers,
            per_seed: vec![held],
        })
        .collect()
}

/// Finding 2: S and P strictly below every other embedding on `task`.
fn two_worst(cells: &Cells, embeddings: &[PaperRow], task: Task) -> Outcome {
    let ranked = ranked(cells, embeddings, task);
    let (Some(s), Some(p)) = (cells.get(PaperRow::S, task), cells.get(PaperRow::P, task)) else {
        return unknown("no food-type score of S or P");
    };
    let others: Vec<f64> = ranked
        .iter()
        .filter(|(r, _)| !matches!(r, PaperRow::S | PaperRow::P))
        .map(|(_, v)| *v)
        .collect();
    if others.is_empty() {
        return unknown("no other embedding to compare with");
    }
    let lowest_other = others.iter().copied().fold(f64::INFINITY, f64::min);
    (Some(s.max(p) < lowest_other), show(&ranked))
}

/// Finding 8: on each physical task some embedding beats ResNet.
fn embeddings_beat_resnet(cells: &Cells) -> Outcome {
    let mut held = true;
    let mut numbers = Vec::new();
    for task in [
        Task::Hardness,
        Task::Juiciness,
        Task::SliceType,
        Task::Width,
    ] {
        let Some(resnet) = cells.get(PaperRow::ResNet, task) else {
            return unknown("no ResNet row");
        };
        let best = ranked(cells, PaperRow::EMBEDDINGS, task);
        let Some(&(row, value)) = best.first() else {
            return unknown(format!("no embedding scores on {}", task.key()));
        };
        let beats = if lower_is_better(task) {
            value < resnet
        } else {
            value > resnet
        };
        held &= beats;
        numbers.push(format!(
            "{}: {} {value:.1} against ResNet {resnet:.1}",
            task.key(),
            row.name()
        ));
    }
    (Some(held), numbers.join("; "))
}

/// How many findings held, of those that could be checked.
pub fn tally(findings: &[Finding]) -> (usize, usize) {
    let checked = findings.iter().filter(|f| f.held.is_some()).count();
    let held = findings.iter().filter(|f| f.held == Some(true)).count();
    (held, checked)
}

/// How far from the paper's a cell may lie and still count as near it,
/// points of accuracy: the simulated world's target (a world that
/// reproduces the paper's findings need not reproduce its numbers, but
/// should not be a different task).
pub const NEAR_POINTS: f64 = 25.0;

/// How near a report's accuracy cells are to the paper's: how many of the
/// cells both have lie within `points` of the paper's, and the furthest.
/// The width is an RMSE, not an accuracy, and is left out.
pub fn closeness(table1: &Cells, table2: Option<&Cells>, points: f64) -> String {
    let (paper1, paper2) = super::paper::published();
    let mut shared = Vec::new();
    for (table, ours, paper) in [(1, Some(table1), &paper1), (2, table2, &paper2)] {
        let Some(ours) = ours else { continue };
        for row in PaperRow::ALL {
            for task in [
                Task::Food,
                Task::Hardness,
                Task::Juiciness,
                Task::SliceType,
                Task::Cooked,
            ] {
                if let (Some(o), Some(p)) = (ours.get(row, task), paper.get(row, task)) {
                    shared.push((table, row, task, o, p));
                }
            }
        }
    }
    let within = shared
        .iter()
        .filter(|(.., o, p)| (o - p).abs() <= points)
        .count();
    let furthest = shared
        .iter()
        .max_by(|a, b| (a.3 - a.4).abs().total_cmp(&(b.3 - b.4).abs()))
        .map(|(table, row, task, o, p)| {
            format!(
                "; furthest: Table {table}, {} {}, {o:.1} against {p:.1}",
                row.name(),
                task.key()
            )
        })
        .unwrap_or_default();
    format!(
        "{within} of the {} accuracy cells shared with the paper lie within {points} points of it{furthest}.",
        shared.len()
    )
}

/// The scorecard as Markdown: a line per finding and, with several seeds
/// (`seeds` names them: "evaluation seeds", "world seeds"), in how many
/// each held; then `closeness`.
pub fn markdown(findings: &[Finding], seeds_are: &str, closeness: &str) -> String {
    let (held, checked) = tally(findings);
    let seeds = findings.first().map_or(1, |f| f.per_seed.len());
    let mut md = format!(
        "# The paper's findings\n\n{held} of the 12 hold ({checked} could be checked). \
         Each is a check on this report's tables; the paper's own tables hold all 12. {closeness}\n\n"
    );
    if seeds > 1 {
        md += &format!(
            "Held or not on the tables' means over {seeds} {seeds_are}; \"in seeds\" says in how many \
             of the seeds' own tables it held.\n\n| # | finding | held | in seeds | numbers |\n|---|---|---|---|---|\n"
        );
    } else {
        md += "| # | finding | held | numbers |\n|---|---|---|---|\n";
    }
    for f in findings {
        let mark = match f.held {
            Some(true) => "yes",
            Some(false) => "**no**",
            None => "—",
        };
        let in_seeds = match f.seeds_held() {
            _ if seeds == 1 => String::new(),
            (_, 0) => "— | ".into(),
            (held, checked) => format!("{held} of {checked} | "),
        };
        md += &format!(
            "| {} | {} | {mark} | {in_seeds}{} |\n",
            f.number, f.statement, f.numbers
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::paper::published;

    #[test]
    fn the_papers_own_tables_hold_every_finding() {
        let (table1, table2) = published();
        let findings = check(&table1, Some(&table2));
        for f in &findings {
            assert_eq!(f.held, Some(true), "finding {}: {}", f.number, f.numbers);
        }
        assert_eq!(tally(&findings), (12, 12));
    }

    #[test]
    fn a_tie_or_a_swap_breaks_a_finding_and_a_missing_table_is_unchecked() {
        let (mut table1, table2) = published();
        // A_play+P ties P on hardness: P is no longer strictly best.
        table1.set(PaperRow::APlayP, Task::Hardness, 47.1);
        // F beats S on slice type.
        table1.set(PaperRow::F, Task::SliceType, 41.0);
        let findings = check(&table1, None);
        let held = |n: usize| findings[n - 1].held;
        assert_eq!(held(4), Some(false), "{}", findings[3].numbers);
        assert_eq!(held(6), Some(false), "{}", findings[5].numbers);
        assert_eq!(held(1), Some(true));
        for n in 9..=12 {
            assert_eq!(held(n), None, "finding {n} without Table 2");
        }
        assert_eq!(tally(&findings), (6, 8));
        // P above ResNet on cooked breaks finding 12 alone.
        let mut cooked = table2.clone();
        cooked.set(PaperRow::P, Task::Cooked, 95.0);
        let findings = check(&published().0, Some(&cooked));
        assert_eq!(findings[11].held, Some(false), "{}", findings[11].numbers);
        assert_eq!(tally(&findings), (11, 12));
        assert!(markdown(&findings, "evaluation seeds", "").contains("11 of the 12 hold"));
    }

    #[test]
    fn each_seeds_outcome_is_kept_beside_the_means() {
        let (table1, table2) = published();
        let mut swapped = table1.clone();
        swapped.set(PaperRow::F, Task::SliceType, 41.0);
        let seeds = [
            check(&table1, Some(&table2)),
            check(&swapped, Some(&table2)),
            check(&table1, None),
        ];
        let findings = with_seeds(check(&table1, Some(&table2)), seeds.into_iter());
        assert_eq!(findings[5].seeds_held(), (2, 3), "finding 6");
        assert_eq!(findings[0].seeds_held(), (3, 3), "finding 1");
        assert_eq!(
            findings[10].seeds_held(),
            (2, 2),
            "finding 11: one seed without Table 2"
        );
        let md = markdown(&findings, "world seeds", "");
        assert!(
            md.contains("| in seeds |") && md.contains("| yes | 2 of 3 |"),
            "{md}"
        );
        assert!(md.contains("over 3 world seeds"), "{md}");
    }

    #[test]
    fn closeness_counts_the_accuracy_cells_near_the_papers() {
        let (mut table1, table2) = published();
        assert!(
            closeness(&table1, Some(&table2), 25.0).starts_with("47 of the 47 accuracy cells"),
            "Table 1's 40 cells less its 8 widths, and Table 2's 15"
        );
        table1.set(PaperRow::S, Task::SliceType, 90.0);
        let line = closeness(&table1, None, 25.0);
        assert!(line.starts_with("31 of the 32"), "{line}");
        assert!(
            line.contains("furthest: Table 1, S slice_type, 90.0 against 40.5"),
            "{line}"
        );
    }
}
