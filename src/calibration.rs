//! Is the simulated world as varied as real food and real rigs? Checks
//! that cost seconds, not a full run.
//!
//! A full set takes a quarter of an hour to record and as long again to
//! evaluate, which is too slow to tell whether a change to the world made
//! it cleaner than real data. These checks take the world's own plans and
//! renders of a few hundred slices instead: [`simulate`] runs one playing
//! trial's arm states and microphones through the analyzer's own
//! [`Extractor`] with no fabric, and [`overhead_image`] renders its
//! capture. The statistics below are what `tests/calibration.rs` holds the
//! world to:
//!
//! - [`within_slice_share`]: how much of a feature's variance lies between
//!   the trials of one slice. On a real rig a slice is never pushed at the
//!   same point twice, so its trials differ; a world whose trials are
//!   copies lets a split by trial test on its training data.
//! - [`probe_accuracy`] and [`probe_rmse`]: the evaluation's own
//!   classifier and regressor, cross-validated by group (a slice, a world
//!   seed), so that no test row has a sibling in training.

use std::collections::BTreeMap;
use std::ops::Range;

use image::RgbImage;
use pwf_agents::arm::{arm_state, STATE_RATE_HZ};
use pwf_agents::world::catalog::{self, Food};
use pwf_agents::world::plan::ActionPlan;
use pwf_agents::world::render;
use pwf_agents::world::sound::{self, Mount, PlacedCue};
use pwf_analyzer::features::{Extractor, FeatureConfig};
use pwf_analyzer::trial::TrialData;
use pwf_embed::classify::{classify, regress, FitConfig};
use pwf_protocol::messages::{
    Action, ActionWindow, AudioChunk, SampleFormat, Trial, TrialFeatures,
};
use pwf_protocol::Sample;
use rayon::prelude::*;

/// The playing rig's microphones, as `pwf rig up --sim` names them.
const MICS: [(&str, Mount); 2] = [("mic-board", Mount::Board), ("mic-hand", Mount::Hand)];
/// The simulated microphones' rate, Hz.
const AUDIO_RATE_HZ: u32 = 48_000;
/// Audio chunks per second, as the simulated microphones send them.
const CHUNKS_PER_S: u32 = 100;
/// What one simulated trial plays, in protocol order (the captures make
/// no sound and move nothing).
const PLAYED: [Action; 4] = [Action::Push, Action::Reset, Action::Grasp, Action::Release];

/// One playing trial's features as the rig would compute them, from the
/// world of `seed`, through the analyzer's extractor.
pub fn simulate(seed: u64, trial: &Trial, extractor: &mut Extractor) -> TrialFeatures {
    extractor.compute(&simulated_data(seed, trial))
}

/// One playing trial's data as the analyzer would gather it, from the
/// world of `seed`: the arm's states at 1 kHz and both microphones at
/// 48 kHz through push, reset, grasp and release, back to back from time
/// 0.
pub fn simulated_data(seed: u64, trial: &Trial) -> TrialData {
    let mut windows = Vec::new();
    let mut plans = Vec::new();
    let mut start_ns = 0;
    for action in PLAYED {
        let plan = ActionPlan::new(seed, trial, action);
        let end_ns = start_ns + plan.duration_ns();
        windows.push(ActionWindow {
            action,
            start_ns,
            end_ns,
        });
        plans.push((start_ns, plan));
        start_ns = end_ns;
    }
    let end_ns = start_ns;
    let period_ns = 1_000_000_000 / i64::from(STATE_RATE_HZ);
    let arm = (0..=end_ns / period_ns)
        .map(|n| {
            let t_ns = n * period_ns;
            let (plan_start, plan) = plans
                .iter()
                .rev()
                .find(|(s, _)| *s <= t_ns)
                .expect("the first plan starts at 0");
            let k = plan.at((t_ns - plan_start) as f64 * 1e-9);
            Sample {
                seq: n as u64,
                t_ns,
                body: arm_state(seed, n as u64, &k),
            }
        })
        .collect();
    let cues: Vec<PlacedCue> = plans
        .iter()
        .flat_map(|(s, plan)| PlacedCue::from_plan(plan, *s as f64 * 1e-9))
        .collect();
    let frames = (AUDIO_RATE_HZ / CHUNKS_PER_S) as usize;
    let chunk_ns = 1_000_000_000 / i64::from(CHUNKS_PER_S);
    let audio = MICS
        .iter()
        .map(|&(name, mount)| {
            let mut pcm = vec![0.0f32; frames];
            let chunks = (0..=end_ns / chunk_ns)
                .map(|k| {
                    let first_frame = k as u64 * frames as u64;
                    sound::render(&mut pcm, first_frame, AUDIO_RATE_HZ, seed, mount, &cues);
                    Sample {
                        seq: k as u64,
                        t_ns: k * chunk_ns,
                        body: AudioChunk {
                            sample_rate_hz: AUDIO_RATE_HZ,
                            channels: 1,
                            format: SampleFormat::F32le,
                            first_frame,
                            data: pcm.iter().flat_map(|x| x.to_le_bytes()).collect(),
                        },
                    }
                })
                .collect();
            (name.to_owned(), chunks)
        })
        .collect();
    TrialData {
        trial: trial.clone(),
        end_ns,
        windows,
        problems: Vec::new(),
        arm,
        audio,
    }
}

/// [`simulate`] for every trial, on every core, in the trials' order.
pub fn simulate_all(seed: u64, trials: &[Trial]) -> Vec<TrialFeatures> {
    trials
        .par_iter()
        .map_init(
            || Extractor::new(FeatureConfig::default()),
            |extractor, t| simulate(seed, t, extractor),
        )
        .collect()
}

/// The overhead camera's capture before `trial`, at the evaluation's
/// default size.
pub fn overhead_image(seed: u64, trial: &Trial) -> RgbImage {
    render::overhead(seed, trial, false, 640, 480).0
}

/// Share of the variance of `values` that lies within their groups (the
/// mean squared distance to one's group mean over that to the grand mean),
/// 0 when every group is constant, about 1 when groups mean nothing.
pub fn within_slice_share(values: &[f64], groups: &[usize]) -> f64 {
    let mut sums: BTreeMap<usize, (f64, usize)> = BTreeMap::new();
    for (&v, &g) in values.iter().zip(groups) {
        let entry = sums.entry(g).or_default();
        *entry = (entry.0 + v, entry.1 + 1);
    }
    let group_mean = |g: usize| sums[&g].0 / sums[&g].1 as f64;
    let grand = values.iter().sum::<f64>() / values.len() as f64;
    let total: f64 = values.iter().map(|v| (v - grand).powi(2)).sum();
    let within: f64 = values
        .iter()
        .zip(groups)
        .map(|(v, &g)| (v - group_mean(g)).powi(2))
        .sum();
    within / total
}

/// Every row's prediction by a model fitted on the other folds, as (row,
/// prediction): `fold_count` folds by group number modulo, so that a
/// group's rows (a slice's, a world seed's) are all in training or all in
/// the test. `fit_predict` fits on its first rows and predicts its second.
fn cross_predicted<T>(
    rows: &[Vec<f32>],
    groups: &[usize],
    fold_count: usize,
    mut fit_predict: impl FnMut(&[usize], Vec<Vec<f32>>, Vec<Vec<f32>>) -> Vec<T>,
) -> Vec<(usize, T)> {
    let rows_of = |indices: &[usize]| indices.iter().map(|&i| rows[i].clone()).collect();
    (0..fold_count)
        .flat_map(|fold| {
            let (train, test): (Vec<usize>, Vec<usize>) =
                (0..groups.len()).partition(|&i| groups[i] % fold_count != fold);
            let predicted = fit_predict(&train, rows_of(&train), rows_of(&test));
            test.into_iter().zip(predicted).collect::<Vec<_>>()
        })
        .collect()
}

/// Accuracy of the evaluation's classifier on `rows`, cross-validated over
/// `fold_count` folds by group ([`cross_predicted`]).
pub fn probe_accuracy(
    rows: &[Vec<f32>],
    labels: &[usize],
    groups: &[usize],
    fold_count: usize,
) -> f64 {
    let classes = labels.iter().max().map_or(0, |m| m + 1);
    let predicted = cross_predicted(rows, groups, fold_count, |train, fit, test| {
        let train_labels: Vec<usize> = train.iter().map(|&i| labels[i]).collect();
        classify(&fit, &train_labels, classes, &test, &FitConfig::default())
    });
    let right = predicted.iter().filter(|(i, p)| labels[*i] == *p).count();
    right as f64 / predicted.len() as f64
}

/// RMSE of the evaluation's regressor on `rows`, cross-validated as
/// [`probe_accuracy`] is.
pub fn probe_rmse(rows: &[Vec<f32>], values: &[f64], groups: &[usize], fold_count: usize) -> f64 {
    let predicted = cross_predicted(rows, groups, fold_count, |train, fit, test| {
        let train_values: Vec<f64> = train.iter().map(|&i| values[i]).collect();
        regress(&fit, &train_values, &test, &FitConfig::default())
    });
    let squared: f64 = predicted
        .iter()
        .map(|(i, p)| (values[*i] - p).powi(2))
        .sum();
    (squared / predicted.len() as f64).sqrt()
}

/// The slices `range` of every food in `foods`, `trials` trials each.
pub fn playing_trials(foods: &[Food], range: Range<u8>, trials: u32) -> Vec<Trial> {
    foods
        .iter()
        .flat_map(|food| {
            range
                .clone()
                .flat_map(move |slice| (0..trials).map(move |t| catalog::trial(food, slice, t)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_on_every_core_gives_what_one_trial_at_a_time_gives() {
        let foods = catalog::raw_foods();
        let trials = playing_trials(&foods[..3], 1..3, 2);
        let data: Vec<TrialData> = trials.iter().map(|t| simulated_data(1, t)).collect();
        let one_at_a_time: Vec<TrialFeatures> = {
            let mut extractor = Extractor::new(FeatureConfig::default());
            data.iter().map(|d| extractor.compute(d)).collect()
        };
        let batch = Extractor::new(FeatureConfig::default()).compute_batch(&data);
        assert_eq!(batch.len(), 12);
        assert!(batch
            .iter()
            .all(|f| f.a_play.is_some() && f.w_g_m.is_some()));
        assert_eq!(batch, one_at_a_time);
    }
}
