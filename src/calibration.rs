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

use std::ops::Range;

use image::RgbImage;
use pwf_agents::arm::{arm_state, STATE_RATE_HZ};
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
/// world of `seed`: the arm's states at 1 kHz and both microphones at
/// 48 kHz through push, reset, grasp and release, back to back from time
/// 0, through the analyzer's extractor.
pub fn simulate(seed: u64, trial: &Trial, extractor: &mut Extractor) -> TrialFeatures {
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
    extractor.compute(&TrialData {
        trial: trial.clone(),
        end_ns,
        windows,
        problems: Vec::new(),
        arm,
        audio,
    })
}

/// [`simulate`] for every trial, on both cores.
pub fn simulate_all(seed: u64, trials: &[Trial]) -> Vec<TrialFeatures> {
    let half = trials.len().div_ceil(2).max(1);
    std::thread::scope(|scope| {
        let workers: Vec<_> = trials
            .chunks(half)
            .map(|chunk| {
                scope.spawn(move || {
                    let mut extractor = Extractor::new(FeatureConfig::default());
                    chunk
                        .iter()
                        .map(|t| simulate(seed, t, &mut extractor))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("a simulating thread panicked"))
            .collect()
    })
}

/// The overhead camera's capture before `trial`, at the evaluation's
/// default size.
pub fn overhead_image(seed: u64, trial: &Trial) -> RgbImage {
    render::overhead(seed, trial, false, 640, 480).0
}

/// Share of the variance of `values` that lies within their groups (the
/// mean squared distance to one's group mean over that to the grand mean),
/// 0 when every group is constant, about 1 when groups mean nothing.
pub fn within_slice_share<G: PartialEq>(values: &[f64], groups: &[G]) -> f64 {
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
    let grand = mean(values);
    let total: f64 = values.iter().map(|v| (v - grand).powi(2)).sum();
    let within: f64 = values
        .iter()
        .zip(groups)
        .map(|(v, g)| {
            let mates: Vec<f64> = values
                .iter()
                .zip(groups)
                .filter(|(_, h)| *h == g)
                .map(|(w, _)| *w)
                .collect();
            (v - mean(&mates)).powi(2)
        })
        .sum();
    within / total
}

/// The test rows of each fold: every group (a slice, a world seed) whose
/// number falls in the fold, `folds` folds by group number modulo.
fn folds(groups: &[usize], folds: usize) -> impl Iterator<Item = (Vec<usize>, Vec<usize>)> + '_ {
    (0..folds).map(move |fold| (0..groups.len()).partition(|&i| groups[i] % folds != fold))
}

fn rows_of(rows: &[Vec<f32>], indices: &[usize]) -> Vec<Vec<f32>> {
    indices.iter().map(|&i| rows[i].clone()).collect()
}

/// Accuracy of the evaluation's classifier on `rows`, cross-validated over
/// `fold_count` folds by group: a group's rows are all in training or all
/// in the test.
pub fn probe_accuracy(
    rows: &[Vec<f32>],
    labels: &[usize],
    groups: &[usize],
    fold_count: usize,
) -> f64 {
    let classes = labels.iter().max().map_or(0, |m| m + 1);
    let (mut right, mut total) = (0, 0);
    for (train, test) in folds(groups, fold_count) {
        let train_labels: Vec<usize> = train.iter().map(|&i| labels[i]).collect();
        let predicted = classify(
            &rows_of(rows, &train),
            &train_labels,
            classes,
            &rows_of(rows, &test),
            &FitConfig::default(),
        );
        right += test
            .iter()
            .zip(predicted)
            .filter(|(&i, p)| labels[i] == *p)
            .count();
        total += test.len();
    }
    right as f64 / total as f64
}

/// RMSE of the evaluation's regressor on `rows`, cross-validated as
/// [`probe_accuracy`] is.
pub fn probe_rmse(rows: &[Vec<f32>], values: &[f64], groups: &[usize], fold_count: usize) -> f64 {
    let (mut squared, mut total) = (0.0, 0);
    for (train, test) in folds(groups, fold_count) {
        let train_values: Vec<f64> = train.iter().map(|&i| values[i]).collect();
        let predicted = regress(
            &rows_of(rows, &train),
            &train_values,
            &rows_of(rows, &test),
            &FitConfig::default(),
        );
        squared += test
            .iter()
            .zip(predicted)
            .map(|(&i, p)| (values[i] - p).powi(2))
            .sum::<f64>();
        total += test.len();
    }
    (squared / total as f64).sqrt()
}

/// The slices `range` of every food in `foods`, `trials` trials each.
pub fn playing_trials(
    foods: &[pwf_agents::world::catalog::Food],
    range: Range<u8>,
    trials: u32,
) -> Vec<Trial> {
    foods
        .iter()
        .flat_map(|food| {
            range.clone().flat_map(move |slice| {
                (0..trials).map(move |t| pwf_agents::world::catalog::trial(food, slice, t))
            })
        })
        .collect()
}
