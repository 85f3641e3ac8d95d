//! How each task is scored: the seeded split, the leave-one-food-out folds,
//! and the classifier or regressor fitted for each.
//!
//! - Food type, slice type and slice width: a seeded split ([`SplitBy`]).
//!   By default it holds out one whole slice of every food item, all its
//!   trials: a slice's trials are near-copies of one another, so a test
//!   trial whose sibling trials trained the model tests recall, not
//!   generalisation. `--split trial` holds out one trial of every (food
//!   item, slice type) instead (one in five with the paper's 5 trials), as
//!   pwf did before.
//! - Hardness, juiciness and cooked: leave one food out (its raw and boiled
//!   items together): train on the other foods, test on it, average the
//!   accuracy over the folds. A held-out food is one the classifier has
//!   never seen, so it must generalise from what the features say (boiled
//!   food is softer, and sounds it), not recognise the food.

use std::collections::BTreeMap;

use pwf_embed::classify::{classify, regress, FitConfig};
use pwf_embed::fine_tune::{fine_tune, FineTuneConfig, Target};
use pwf_embed::net::ImageSet;
use pwf_embed::trunk::Trunk;
use pwf_protocol::messages::{Hardness, Juiciness};
use rand::seq::IndexedRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::dataset::Sample;

/// Training and test indices.
#[derive(Debug, Clone)]
pub struct Split {
    /// Indices of training samples.
    pub train: Vec<usize>,
    /// Indices of test samples.
    pub test: Vec<usize>,
}

/// What the seeded split holds out for testing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SplitBy {
    /// One whole slice (every trial of it) of each food item that has two
    /// slices or more: the test slices are ones no model has seen.
    Slice,
    /// One trial of each slice that has two trials or more: the other
    /// trials of the same slice are in training.
    Trial,
}

impl SplitBy {
    /// How a report says what the split holds out.
    pub fn describe(self) -> &'static str {
        match self {
            SplitBy::Slice => "one whole slice of every food item (all its trials) in the test set, never seen in training",
            SplitBy::Trial => "one trial of every (food, slice) in the test set, the slice's other trials in training",
        }
    }
}

/// The seeded split of `samples`, holding out what `by` says, drawn from
/// `seed`.
pub fn split(samples: &[&Sample], by: SplitBy, seed: u64) -> Split {
    // Each slice's trials, by food item.
    let mut slices: BTreeMap<String, BTreeMap<u8, Vec<usize>>> = BTreeMap::new();
    for (i, s) in samples.iter().enumerate() {
        slices
            .entry(s.food_item())
            .or_default()
            .entry(s.features.trial.slice_type)
            .or_default()
            .push(i);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut test = Vec::new();
    for food in slices.values() {
        match by {
            SplitBy::Slice if food.len() > 1 => {
                let held: Vec<&Vec<usize>> = food.values().collect();
                test.extend(*held.choose(&mut rng).expect("two slices or more"));
            }
            SplitBy::Slice => {}
            SplitBy::Trial => {
                for members in food.values().filter(|m| m.len() > 1) {
                    test.push(*members.choose(&mut rng).expect("a non-empty slice"));
                }
            }
        }
    }
    test.sort_unstable();
    let train = (0..samples.len())
        .filter(|i| test.binary_search(i).is_err())
        .collect();
    Split { train, test }
}

/// What each fold of a leave-one-out score holds out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HeldOut {
    /// A food, its raw and boiled items together: the classifier has never
    /// seen the food, so it must generalise from what the features say.
    Food,
    /// One food item, raw or boiled: the paper's leave-one-class-out over
    /// its 14 classes, where the food's other way is in training.
    Item,
}

/// The leave-one-out folds: for each food (or food item), in name order, a
/// split that tests on all of its trials and trains on every other's.
pub fn folds(samples: &[&Sample], held_out: HeldOut) -> Vec<(String, Split)> {
    let keys: Vec<String> = samples
        .iter()
        .map(|s| match held_out {
            HeldOut::Food => s.features.trial.food.clone(),
            HeldOut::Item => s.food_item(),
        })
        .collect();
    let mut distinct = keys.clone();
    distinct.sort_unstable();
    distinct.dedup();
    distinct
        .into_iter()
        .map(|key| {
            let (test, train) = (0..samples.len()).partition(|&i| keys[i] == key);
            (key, Split { train, test })
        })
        .collect()
}

/// What is predicted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Food item (21 raw kinds; raw and boiled apart in the cooked study).
    Food,
    /// Hard, medium, soft.
    Hardness,
    /// Juicy, medium, dry.
    Juiciness,
    /// The 14 slice types.
    SliceType,
    /// Gripper width at grasp, mm (regression).
    Width,
    /// Raw or boiled.
    Cooked,
}

impl Task {
    /// Table 1's tasks.
    pub const TABLE1: [Task; 5] = [
        Task::Food,
        Task::Hardness,
        Task::Juiciness,
        Task::SliceType,
        Task::Width,
    ];
    /// Table 2's tasks.
    pub const TABLE2: [Task; 3] = [Task::Hardness, Task::Juiciness, Task::Cooked];

    /// Column heading.
    pub fn heading(self) -> &'static str {
        match self {
            Task::Food => "Food type",
            Task::Hardness => "Hardness",
            Task::Juiciness => "Juiciness",
            Task::SliceType => "Slice type",
            Task::Width => "Slice width RMSE (mm)",
            Task::Cooked => "Cooked",
        }
    }

    /// The task as a name in files and messages: `food`, `slice_type`, …
    pub fn key(self) -> &'static str {
        match self {
            Task::Food => "food",
            Task::Hardness => "hardness",
            Task::Juiciness => "juiciness",
            Task::SliceType => "slice_type",
            Task::Width => "width",
            Task::Cooked => "cooked",
        }
    }

    /// Scored leave-one-food-out (else on the split).
    pub fn leave_one_food_out(self) -> bool {
        matches!(self, Task::Hardness | Task::Juiciness | Task::Cooked)
    }
}

/// A task's class of each sample, and the classes' names.
pub fn classes(task: Task, samples: &[&Sample]) -> (Vec<usize>, Vec<String>) {
    let named = |names: &[&str]| names.iter().map(|n| (*n).to_owned()).collect();
    match task {
        Task::Food => {
            let names: Vec<String> = samples.iter().map(|s| s.food_item()).collect();
            let mut distinct = names.clone();
            distinct.sort();
            distinct.dedup();
            let labels = names
                .iter()
                .map(|n| distinct.binary_search(n).expect("listed"))
                .collect();
            (labels, distinct)
        }
        Task::Hardness => (
            samples
                .iter()
                .map(|s| s.features.trial.hardness as usize)
                .collect(),
            named(&[Hardness::Hard, Hardness::Medium, Hardness::Soft].map(Hardness::label)),
        ),
        Task::Juiciness => (
            samples
                .iter()
                .map(|s| s.features.trial.juiciness as usize)
                .collect(),
            named(&[Juiciness::Juicy, Juiciness::Medium, Juiciness::Dry].map(Juiciness::label)),
        ),
        Task::SliceType => (
            samples
                .iter()
                .map(|s| usize::from(s.features.trial.slice_type) - 1)
                .collect(),
            (1..=14).map(|t| format!("slice type {t}")).collect(),
        ),
        Task::Cooked => (
            samples
                .iter()
                .map(|s| usize::from(s.features.trial.cooked))
                .collect(),
            named(&["raw", "boiled"]),
        ),
        Task::Width => unreachable!("width is a regression"),
    }
}

/// A score: accuracy in [0, 1], or RMSE in mm for the width; over several
/// evaluation seeds, their mean with its 95 % interval.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Score {
    /// The value (the mean over the seeds).
    pub value: f64,
    /// Test samples it was measured on (in each seed).
    pub tested: usize,
    /// Folds averaged (1 for the split).
    pub folds: usize,
    /// The value of each evaluation seed, in seed order.
    pub per_seed: Vec<f64>,
    /// Half-width of the 95 % interval of the mean over the seeds (Student's
    /// t); `None` with one seed.
    pub interval: Option<f64>,
}

impl Score {
    /// One seed's score.
    pub fn single(value: f64, tested: usize, folds: usize) -> Self {
        Self {
            value,
            tested,
            folds,
            per_seed: vec![value],
            interval: None,
        }
    }

    /// The scores of one row and task over the seeds, as one: their mean
    /// and its 95 % interval.
    pub fn over_seeds(scores: &[Score]) -> Self {
        let per_seed: Vec<f64> = scores.iter().flat_map(|s| s.per_seed.clone()).collect();
        let n = per_seed.len();
        let mean = per_seed.iter().sum::<f64>() / n.max(1) as f64;
        let interval = (n > 1).then(|| {
            let variance =
                per_seed.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            student_t_975(n - 1) * (variance / n as f64).sqrt()
        });
        Self {
            value: mean,
            tested: scores.first().map_or(0, |s| s.tested),
            folds: scores.first().map_or(0, |s| s.folds),
            per_seed,
            interval,
        }
    }
}

/// The 97.5 % quantile of Student's t with `df` degrees of freedom: the
/// factor of a two-sided 95 % interval from `df + 1` values.
fn student_t_975(df: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    StudentsT::new(0.0, 1.0, df as f64)
        .expect("a positive number of degrees of freedom")
        .inverse_cdf(0.975)
}

fn pick(rows: &[Vec<f32>], indices: &[usize]) -> Vec<Vec<f32>> {
    indices.iter().map(|&i| rows[i].clone()).collect()
}

/// What predicts a task's labels from the training samples.
#[derive(Clone, Copy)]
pub enum Predictor<'a> {
    /// A classifier (or, for the width, a regressor) on `inputs`, one row
    /// per sample.
    Fitted {
        /// The inputs.
        inputs: &'a [Vec<f32>],
        /// How the classifier is fitted.
        fit: &'a FitConfig,
    },
    /// The image trunk with a fresh head, fine-tuned on the training
    /// samples' labels (for the width, their values).
    FineTuned {
        /// Every sample's image, in the samples' order.
        images: &'a ImageSet,
        /// The pretrained trunk it starts from.
        trunk: &'a Trunk,
        /// How it is fine-tuned.
        config: &'a FineTuneConfig,
    },
    /// The training set's most frequent class (for the width, its mean):
    /// what a classifier that learnt nothing from its inputs scores.
    Majority,
}

/// The most frequent of `labels` (the lowest on a tie).
fn most_frequent(labels: impl Iterator<Item = usize>, count: usize) -> usize {
    let mut counts = vec![0usize; count];
    for label in labels {
        counts[label] += 1;
    }
    (0..count)
        .max_by_key(|&c| (counts[c], std::cmp::Reverse(c)))
        .unwrap_or(0)
}

/// The accuracy of guessing uniformly among a task's classes: `None` for
/// the width, which is a regression.
pub fn chance(task: Task, samples: &[&Sample]) -> Option<f64> {
    (task != Task::Width).then(|| 1.0 / classes(task, samples).1.len().max(1) as f64)
}

/// Scores `predictor` on `task`: on `split`, or for a leave-one-out task
/// over the folds `held_out` makes.
pub fn score(
    task: Task,
    predictor: Predictor,
    samples: &[&Sample],
    split: &Split,
    held_out: HeldOut,
) -> Score {
    if task == Task::Width {
        let width_mm: Vec<f64> = samples.iter().map(|s| s.proprio()[2] * 1e3).collect();
        let train_y: Vec<f64> = split.train.iter().map(|&i| width_mm[i]).collect();
        let predicted = match predictor {
            Predictor::Fitted { inputs, fit } => regress(
                &pick(inputs, &split.train),
                &train_y,
                &pick(inputs, &split.test),
                fit,
            ),
            Predictor::FineTuned {
                images,
                trunk,
                config,
            } => fine_tune(
                trunk,
                images,
                &split.train,
                Target::Values(&train_y),
                config,
            )
            .predict_values(images, &split.test),
            Predictor::Majority => {
                let mean = train_y.iter().sum::<f64>() / train_y.len().max(1) as f64;
                vec![mean; split.test.len()]
            }
        };
        let squared: f64 = predicted
            .iter()
            .zip(&split.test)
            .map(|(p, &i)| (p - width_mm[i]).powi(2))
            .sum();
        let rmse = (squared / split.test.len().max(1) as f64).sqrt();
        return Score::single(rmse, split.test.len(), 1);
    }
    let (labels, names) = classes(task, samples);
    let count = names.len();
    let accuracy = |train: &[usize], test: &[usize]| {
        let train_y: Vec<usize> = train.iter().map(|&i| labels[i]).collect();
        let predicted = match predictor {
            Predictor::Fitted { inputs, fit } => classify(
                &pick(inputs, train),
                &train_y,
                count,
                &pick(inputs, test),
                fit,
            ),
            Predictor::FineTuned {
                images,
                trunk,
                config,
            } => {
                let target = Target::Classes {
                    labels: &train_y,
                    count,
                };
                fine_tune(trunk, images, train, target, config).predict_classes(images, test)
            }
            Predictor::Majority => {
                vec![most_frequent(train_y.iter().copied(), count); test.len()]
            }
        };
        let correct = predicted
            .iter()
            .zip(test)
            .filter(|(p, &i)| **p == labels[i])
            .count();
        correct as f64 / test.len().max(1) as f64
    };
    if !task.leave_one_food_out() {
        return Score::single(accuracy(&split.train, &split.test), split.test.len(), 1);
    }
    let folds: Vec<f64> = folds(samples, held_out)
        .par_iter()
        .map(|(_, fold)| accuracy(&fold.train, &fold.test))
        .collect();
    let mean = folds.iter().sum::<f64>() / folds.len().max(1) as f64;
    Score::single(mean, samples.len(), folds.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_agents::world::catalog;
    use pwf_protocol::messages::TrialFeatures;

    /// Trials of `foods` (name, boiled), `slices` slice numbers each and
    /// `trials` trials a slice.
    fn samples(foods: &[(&str, bool)], slices: u8, trials: u32) -> Vec<Sample> {
        let mut out = Vec::new();
        for &(name, cooked) in foods {
            let food = catalog::food(name, cooked).unwrap();
            for slice in 1..=slices {
                for trial in 0..trials {
                    let trial = catalog::trial(&food, slice, trial);
                    out.push(Sample {
                        features: TrialFeatures::of_trial(trial, Vec::new(), 0),
                        image: image::RgbImage::new(1, 1),
                    });
                }
            }
        }
        out
    }

    #[test]
    fn the_split_tests_one_trial_of_every_item_and_slice_type() {
        let owned = samples(
            &[("apple", false), ("apple", true), ("carrot", false)],
            3,
            5,
        );
        let all: Vec<&Sample> = owned.iter().collect();
        let split = split(&all, SplitBy::Trial, 7);
        let mut tested: BTreeMap<(String, u8), usize> = BTreeMap::new();
        for &i in &split.test {
            let key = (all[i].food_item(), all[i].features.trial.slice_type);
            *tested.entry(key).or_default() += 1;
        }
        let groups: std::collections::BTreeSet<(String, u8)> = all
            .iter()
            .map(|s| (s.food_item(), s.features.trial.slice_type))
            .collect();
        assert_eq!(tested.len(), groups.len(), "{tested:?}");
        assert!(tested.values().all(|&n| n == 1), "{tested:?}");
        // Disjoint, and together every trial.
        let mut every: Vec<usize> = split.train.iter().chain(&split.test).copied().collect();
        every.sort_unstable();
        assert_eq!(every, (0..all.len()).collect::<Vec<_>>());
        // Seeded: the same seed draws the same split, another seed another.
        assert_eq!(super::split(&all, SplitBy::Trial, 7).test, split.test);
        assert_ne!(super::split(&all, SplitBy::Trial, 8).test, split.test);
    }

    #[test]
    fn the_slice_split_holds_out_one_whole_slice_of_every_food_item() {
        let owned = samples(
            &[("apple", false), ("apple", true), ("carrot", false)],
            3,
            5,
        );
        let all: Vec<&Sample> = owned.iter().collect();
        let split = split(&all, SplitBy::Slice, 7);
        let group = |i: usize| (all[i].food_item(), all[i].features.trial.slice_type);
        let tested: std::collections::BTreeSet<(String, u8)> =
            split.test.iter().map(|&i| group(i)).collect();
        // One slice of each of the three items, every trial of it.
        assert_eq!(tested.len(), 3, "{tested:?}");
        assert_eq!(split.test.len(), 3 * 5);
        let items: std::collections::BTreeSet<String> =
            tested.iter().map(|(item, _)| item.clone()).collect();
        assert_eq!(items.len(), 3, "{tested:?}");
        // No tested slice has a trial in training.
        assert!(split.train.iter().all(|&i| !tested.contains(&group(i))));
        assert_eq!(split.train.len() + split.test.len(), all.len());
        // Seeded.
        assert_eq!(super::split(&all, SplitBy::Slice, 7).test, split.test);
        let others: Vec<Vec<usize>> = (8..16)
            .map(|seed| super::split(&all, SplitBy::Slice, seed).test)
            .collect();
        assert!(others.iter().any(|t| *t != split.test));
        // A food item with one slice stays in training.
        let one = samples(&[("kiwi", false)], 1, 5);
        let one: Vec<&Sample> = one.iter().collect();
        assert!(super::split(&one, SplitBy::Slice, 1).test.is_empty());
    }

    #[test]
    fn the_majority_baseline_predicts_the_training_sets_commonest_class() {
        // Two hard foods and a soft one, 4 trials each, left out in turn.
        // Carrot out: potato (hard) and banana (soft) tie, and the lower
        // class, hard, is predicted: right. Potato out: the same, right.
        // Banana out: 8 hard to 0: wrong. Two folds of three.
        let owned = samples(
            &[("carrot", false), ("potato", false), ("banana", false)],
            2,
            2,
        );
        let all: Vec<&Sample> = owned.iter().collect();
        let hardness = |name: &str| catalog::food(name, false).unwrap().hardness;
        assert_eq!(
            [hardness("carrot"), hardness("potato"), hardness("banana")],
            [Hardness::Hard, Hardness::Hard, Hardness::Soft]
        );
        let split = split(&all, SplitBy::Trial, 3);
        let majority = score(
            Task::Hardness,
            Predictor::Majority,
            &all,
            &split,
            HeldOut::Food,
        );
        assert_eq!((majority.folds, majority.value), (3, 2.0 / 3.0));
        assert_eq!(chance(Task::Hardness, &all), Some(1.0 / 3.0));
        assert_eq!(chance(Task::Width, &all), None);
        assert_eq!(most_frequent([2, 1, 2, 1, 0].into_iter(), 3), 1);
    }

    #[test]
    fn seeds_make_a_mean_with_a_students_t_interval() {
        let seeds: Vec<Score> = [0.60, 0.70, 0.80]
            .map(|v| Score::single(v, 210, 1))
            .to_vec();
        let over = Score::over_seeds(&seeds);
        assert!((over.value - 0.70).abs() < 1e-12);
        assert_eq!(over.per_seed, [0.60, 0.70, 0.80]);
        // sd 0.1, n 3: t(2) 4.303 × 0.1 / √3.
        let expected = 4.302_65 * 0.1 / 3f64.sqrt();
        assert!((over.interval.unwrap() - expected).abs() < 1e-6);
        assert_eq!((over.tested, over.folds), (210, 1));
        // One seed has no interval; many tend to the normal's 1.96.
        assert_eq!(Score::over_seeds(&seeds[..1]).interval, None);
        // The tables' values: 12.706 for one degree of freedom, 1.972 for 200.
        assert!((student_t_975(1) - 12.706_2).abs() < 1e-4);
        assert!((student_t_975(200) - 1.971_9).abs() < 1e-4);
    }

    #[test]
    fn a_trial_alone_in_its_group_stays_in_training() {
        let owned = samples(&[("apple", false)], 2, 1);
        let all: Vec<&Sample> = owned.iter().collect();
        let split = split(&all, SplitBy::Trial, 1);
        assert!(split.test.is_empty());
        assert_eq!(split.train, [0, 1]);
    }

    #[test]
    fn each_food_is_held_out_once_raw_and_boiled_together() {
        let owned = samples(
            &[("carrot", false), ("apple", true), ("apple", false)],
            2,
            2,
        );
        let all: Vec<&Sample> = owned.iter().collect();
        let foods = folds(&all, HeldOut::Food);
        let held: Vec<&str> = foods.iter().map(|(food, _)| food.as_str()).collect();
        assert_eq!(held, ["apple", "carrot"]);
        let (_, apple) = &foods[0];
        assert_eq!(apple.test.len(), 8, "raw and boiled apple");
        assert!(apple
            .test
            .iter()
            .all(|&i| all[i].features.trial.food == "apple"));
        assert!(apple
            .train
            .iter()
            .all(|&i| all[i].features.trial.food == "carrot"));
        assert_eq!(apple.train.len() + apple.test.len(), all.len());
        // The paper's leave-one-class-out: boiled apple alone, raw apple in
        // training.
        let items = folds(&all, HeldOut::Item);
        let held: Vec<&str> = items.iter().map(|(item, _)| item.as_str()).collect();
        assert_eq!(held, ["apple", "apple (boiled)", "carrot"]);
        let (_, boiled) = &items[1];
        assert_eq!(boiled.test.len(), 4);
        assert!(boiled.test.iter().all(|&i| all[i].features.trial.cooked));
        assert!(boiled
            .train
            .iter()
            .any(|&i| all[i].features.trial.food == "apple"));
    }
}
