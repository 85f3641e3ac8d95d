//! One trial's features from its [`TrialData`]: `P`, `A_play`, `A_cut`
//! (and their PCA projections) and the labels, with every part that cannot
//! be computed marked and explained rather than dropped.
//!
//! Features are computed window by window (push, grasp, release; or the
//! cut). A cutting trial's `A_cut` is kept and given to each playing trial
//! of its slice as well. Live, a
//! window can be worked out as soon as its data is in
//! ([`Extractor::work_ahead`]), so a trial's features are ready moments
//! after it ends; the result is the same either way.

use std::collections::hash_map::{Entry, HashMap};

use rayon::prelude::*;

use pwf_protocol::messages::{
    Action, ActionWindow, ArmState, AudioChunk, MissingFeature, TrialFeatures, TrialKind,
};
use pwf_protocol::Sample;

use crate::audio_features::{self, block_name};
use crate::dsp::mfcc::{MfccParams, MfccPlan};
use crate::pca::Pca;
use crate::proprio;
use crate::trial::{action_name, feature_actions, TrialData, WindowData};

/// How features are computed.
#[derive(Debug, Clone, Default)]
pub struct FeatureConfig {
    /// MFCC parameters for `A_play`; librosa's defaults unless changed.
    pub mfcc: MfccParams,
    /// A fitted PCA to project `A_play` with.
    pub pca: Option<Pca>,
    /// A fitted PCA to project `A_cut` with.
    pub cut_pca: Option<Pca>,
}

/// Computes trials' features, reusing MFCC plans across trials.
pub struct Extractor {
    config: FeatureConfig,
    plans: Plans,
    /// Windows computed ahead of their trial's end, by trial id and action.
    ahead: HashMap<(String, Action), WindowFeatures>,
    /// Each cutting trial's `A_cut`, by trial id, for its slice's playing
    /// trials (about a kilobyte a cut).
    cuts: HashMap<String, CutAudio>,
}

impl Extractor {
    /// An extractor computing features as `config` says.
    pub fn new(config: FeatureConfig) -> Self {
        Self {
            plans: Plans::new(&config.mfcc),
            config,
            ahead: HashMap::new(),
            cuts: HashMap::new(),
        }
    }

    /// Works ahead: computes a window's features as soon as its data is in,
    /// so that little is left when its trial ends. [`Extractor::compute`]
    /// uses the result if the trial's window turns out the same.
    pub fn work_ahead(&mut self, data: &WindowData) {
        let features = self.plans.window(&data.window, &data.arm, &data.audio);
        self.ahead
            .insert((data.trial_id.clone(), data.window.action), features);
    }

    /// Computes a trial's features; never fails, reports instead.
    ///
    /// A playing trial gets `P`, `A_play` and, when its slice was cut in
    /// this rig, the `A_cut` of its cutting trial (computed before it: the
    /// collector hands cutting trials out first). A cutting trial gets its
    /// `A_cut` only.
    pub fn compute(&mut self, data: &TrialData) -> TrialFeatures {
        let mut missing = data.problems.clone();
        let kind = data.trial.kind;
        let actions = feature_actions(kind);
        let windows: Vec<Result<WindowFeatures, String>> = actions
            .iter()
            .map(|&action| {
                let window = data.window(action).ok_or_else(|| {
                    format!("the events bracket no {} window", action_name(action))
                })?;
                let ahead = self.ahead.remove(&(data.trial.id.clone(), action));
                Ok(match ahead {
                    Some(done) if done.window == *window => done,
                    _ => self.plans.window(window, &data.arm, &data.audio),
                })
            })
            .collect();
        self.ahead.retain(|(id, _), _| *id != data.trial.id);
        let mics: Vec<String> = data.audio.iter().map(|(mic, _)| mic.clone()).collect();
        let mut features = TrialFeatures::of_trial(
            data.trial.clone(),
            data.windows.clone(),
            self.config.mfcc.n_mfcc as u32,
        );
        match kind {
            TrialKind::Play => {
                let [push, grasp, _release] = [0, 1, 2].map(|i| &windows[i]);
                let proprio = |w: &Result<WindowFeatures, String>| {
                    w.as_ref()
                        .map_err(Clone::clone)
                        .and_then(|w| w.proprio.clone())
                };
                match proprio(push) {
                    Ok(p) => (features.z_f_m, features.delta_z_m) = (Some(p[0]), Some(p[1])),
                    Err(reason) => {
                        note(&mut missing, "z_f", reason.clone());
                        note(&mut missing, "delta_z", reason);
                    }
                }
                match proprio(grasp) {
                    Ok(p) => features.w_g_m = Some(p[0]),
                    Err(reason) => note(&mut missing, "w_g", reason),
                }
                let a_play = audio_vector("a_play", &mics, actions, &windows, &mut missing);
                features.a_play_pca = project(
                    self.config.pca.as_ref(),
                    &a_play,
                    "a_play_pca",
                    &mut missing,
                );
                (features.a_play_mics, features.a_play) = (mics, a_play);
                if let Some(cut_id) = &data.trial.cut_trial {
                    match self.cuts.get(cut_id) {
                        Some(cut) => match &cut.a_cut {
                            Ok(values) => {
                                features.a_cut_mics = cut.mics.clone();
                                features.a_cut = Some(values.clone());
                                features.a_cut_pca = cut.a_cut_pca.clone();
                            }
                            Err(reason) => note(
                                &mut missing,
                                "a_cut",
                                format!("the cut of this slice ({cut_id}) lacks it: {reason}"),
                            ),
                        },
                        None => note(
                            &mut missing,
                            "a_cut",
                            format!("its cutting trial {cut_id} never ended in this data"),
                        ),
                    }
                }
            }
            TrialKind::Cut => {
                let before = missing.len();
                let a_cut = audio_vector("a_cut", &mics, actions, &windows, &mut missing);
                let a_cut_pca = project(
                    self.config.cut_pca.as_ref(),
                    &a_cut,
                    "a_cut_pca",
                    &mut missing,
                );
                let why: Vec<String> = missing[before..]
                    .iter()
                    .map(|m| format!("{}: {}", m.feature, m.reason))
                    .collect();
                self.cuts.insert(
                    data.trial.id.clone(),
                    CutAudio {
                        mics: mics.clone(),
                        a_cut: a_cut.clone().ok_or_else(|| why.join("; ")),
                        a_cut_pca: a_cut_pca.clone(),
                    },
                );
                (features.a_cut_mics, features.a_cut, features.a_cut_pca) =
                    (mics, a_cut, a_cut_pca);
            }
        }
        features.missing = missing;
        features
    }

    /// [`Extractor::compute`] of each of `trials`, in order, their windows
    /// worked out on every core first: what `pwf features` runs over a
    /// recording, with the same results as one trial at a time.
    pub fn compute_batch(&mut self, trials: &[TrialData]) -> Vec<TrialFeatures> {
        let windows: Vec<(&TrialData, &ActionWindow)> = trials
            .iter()
            .flat_map(|data| {
                feature_actions(data.trial.kind)
                    .iter()
                    .filter_map(move |&action| data.window(action).map(|w| (data, w)))
            })
            .collect();
        let mfcc = &self.config.mfcc;
        let computed: Vec<WindowFeatures> = windows
            .par_iter()
            .map_init(
                || Plans::new(mfcc),
                |plans, (data, window)| plans.window(window, &data.arm, &data.audio),
            )
            .collect();
        for ((data, _), features) in windows.iter().zip(computed) {
            self.ahead
                .insert((data.trial.id.clone(), features.window.action), features);
        }
        trials.iter().map(|data| self.compute(data)).collect()
    }
}

/// MFCC plans by sample rate, made on first use: each thread computing
/// windows keeps its own.
struct Plans {
    mfcc: MfccParams,
    by_rate: HashMap<u32, MfccPlan>,
}

impl Plans {
    fn new(mfcc: &MfccParams) -> Self {
        Self {
            mfcc: mfcc.clone(),
            by_rate: HashMap::new(),
        }
    }

    /// The MFCC of one window, with the plan for its sample rate.
    fn summary(&mut self, audio: &audio_features::WindowAudio) -> Result<Vec<f64>, String> {
        let plan = match self.by_rate.entry(audio.sample_rate_hz) {
            Entry::Occupied(plan) => plan.into_mut(),
            Entry::Vacant(slot) => slot.insert(
                MfccPlan::new(audio.sample_rate_hz, &self.mfcc).map_err(|e| e.to_string())?,
            ),
        };
        audio_features::mfcc_summary(audio, plan)
    }

    /// What one feature window gives, from its data: `P`'s part (push:
    /// `z_f`, `Δz`; grasp: `w_g`) and each microphone's audio block
    /// (`A_play`'s, or over a cut `A_cut`'s).
    fn window(
        &mut self,
        window: &ActionWindow,
        arm: &[Sample<ArmState>],
        audio: &[(String, Vec<Sample<AudioChunk>>)],
    ) -> WindowFeatures {
        // `arm` is in capture order: the window is a slice of it.
        let first = arm.partition_point(|s| s.t_ns < window.start_ns);
        let end = arm.partition_point(|s| s.t_ns < window.end_ns);
        let in_window = &arm[first..end.max(first)];
        let proprio = match window.action {
            Action::Push => proprio::push_depth(in_window).map(|(z_f, dz)| vec![z_f, dz]),
            Action::Grasp => proprio::grasp_width(in_window).map(|w| vec![w]),
            _ => Ok(Vec::new()),
        };
        let audio = audio
            .iter()
            .map(|(_, chunks)| {
                audio_features::window_audio(chunks, window.start_ns, window.end_ns)
                    .and_then(|audio| self.summary(&audio))
            })
            .collect();
        WindowFeatures {
            window: window.clone(),
            proprio,
            audio,
        }
    }
}

/// Records that `feature` is missing, and why.
fn note(missing: &mut Vec<MissingFeature>, feature: &str, reason: String) {
    missing.push(MissingFeature {
        feature: feature.to_owned(),
        reason,
    });
}

/// An audio feature vector (`A_play` or `A_cut`, named `feature`): each
/// microphone's block over each of `actions`' windows, in that order, or
/// `None` with every missing block noted.
fn audio_vector(
    feature: &str,
    mics: &[String],
    actions: &[Action],
    windows: &[Result<WindowFeatures, String>],
    missing: &mut Vec<MissingFeature>,
) -> Option<Vec<f64>> {
    let mut vector = Some(Vec::new());
    for (m, mic) in mics.iter().enumerate() {
        for (action, window) in actions.iter().zip(windows) {
            let block = window
                .as_ref()
                .map_err(Clone::clone)
                .and_then(|w| w.audio[m].clone());
            match block {
                Ok(values) => {
                    if let Some(v) = vector.as_mut() {
                        v.extend(values);
                    }
                }
                Err(reason) => {
                    note(missing, &block_name(feature, mic, *action), reason);
                    vector = None;
                }
            }
        }
    }
    vector
}

/// `vector` projected by `pca`, when both are there; a projection that
/// fails (a model of another shape) is noted as `feature` missing.
fn project(
    pca: Option<&Pca>,
    vector: &Option<Vec<f64>>,
    feature: &str,
    missing: &mut Vec<MissingFeature>,
) -> Option<Vec<f64>> {
    match pca?.transform(vector.as_ref()?) {
        Ok(projected) => Some(projected),
        Err(e) => {
            note(missing, feature, e.to_string());
            None
        }
    }
}

/// A cutting trial's `A_cut`, kept for the playing trials of its slice.
#[derive(Debug, Clone)]
struct CutAudio {
    /// Its microphones, in order.
    mics: Vec<String>,
    /// The vector, or why it is missing.
    a_cut: Result<Vec<f64>, String>,
    /// Its projection, when the extractor has a cutting PCA.
    a_cut_pca: Option<Vec<f64>>,
}

/// The features of one window.
#[derive(Debug, Clone)]
struct WindowFeatures {
    /// The window they were computed over.
    window: ActionWindow,
    /// The window's part of `P`, in order, or why not.
    proprio: Result<Vec<f64>, String>,
    /// Each microphone's `A_play` block, or why not.
    audio: Vec<Result<Vec<f64>, String>>,
}
