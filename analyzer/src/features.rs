//! One trial's features from its [`TrialData`]: `P`, `A_play` (and its PCA
//! projection) and the labels, with every part that cannot be computed
//! marked and explained rather than dropped.
//!
//! Features are computed window by window (push, grasp, release). Live, a
//! window can be worked out as soon as its data is in
//! ([`Extractor::work_ahead`]), so a trial's features are ready moments
//! after it ends; the result is the same either way.

use std::collections::hash_map::{Entry, HashMap};

use pwf_protocol::messages::{
    Action, ActionWindow, ArmState, AudioChunk, MissingFeature, TrialFeatures,
};
use pwf_protocol::Sample;

use crate::dsp::mfcc::{MfccParams, MfccPlan};
use crate::pca::Pca;
use crate::play_audio::{self, block_name};
use crate::proprio;
use crate::trial::{action_name, TrialData, WindowData, FEATURE_ACTIONS};

/// How features are computed.
#[derive(Debug, Clone, Default)]
pub struct FeatureConfig {
    /// MFCC parameters for `A_play`; librosa's defaults unless changed.
    pub mfcc: MfccParams,
    /// A fitted PCA to project `A_play` with.
    pub pca: Option<Pca>,
}

/// Computes trials' features, reusing MFCC plans across trials.
pub struct Extractor {
    config: FeatureConfig,
    plans: HashMap<u32, MfccPlan>,
    /// Windows computed ahead of their trial's end, by trial id and action.
    ahead: HashMap<(String, Action), WindowFeatures>,
}

impl Extractor {
    /// An extractor computing features as `config` says.
    pub fn new(config: FeatureConfig) -> Self {
        Self {
            config,
            plans: HashMap::new(),
            ahead: HashMap::new(),
        }
    }

    /// The MFCC of one window, with the plan for its sample rate.
    fn summary(&mut self, audio: &play_audio::WindowAudio) -> Result<Vec<f64>, String> {
        let plan = match self.plans.entry(audio.sample_rate_hz) {
            Entry::Occupied(plan) => plan.into_mut(),
            Entry::Vacant(slot) => slot.insert(
                MfccPlan::new(audio.sample_rate_hz, &self.config.mfcc)
                    .map_err(|e| e.to_string())?,
            ),
        };
        play_audio::mfcc_summary(audio, plan)
    }

    /// What one feature window gives, from its data: `P`'s part (push:
    /// `z_f`, `Δz`; grasp: `w_g`) and each microphone's `A_play` block.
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
                play_audio::window_audio(chunks, window.start_ns, window.end_ns)
                    .and_then(|audio| self.summary(&audio))
            })
            .collect();
        WindowFeatures {
            window: window.clone(),
            proprio,
            audio,
        }
    }

    /// Works ahead: computes a window's features as soon as its data is in,
    /// so that little is left when its trial ends. [`Extractor::compute`]
    /// uses the result if the trial's window turns out the same.
    pub fn work_ahead(&mut self, data: &WindowData) {
        let features = self.window(&data.window, &data.arm, &data.audio);
        self.ahead
            .insert((data.trial_id.clone(), data.window.action), features);
    }

    /// Computes a trial's features; never fails, reports instead.
    pub fn compute(&mut self, data: &TrialData) -> TrialFeatures {
        let mut missing = data.problems.clone();
        let mut note = |feature: &str, reason: String| {
            missing.push(MissingFeature {
                feature: feature.to_owned(),
                reason,
            })
        };
        let windows: Vec<Result<WindowFeatures, String>> = FEATURE_ACTIONS
            .iter()
            .map(|&action| {
                let window = data.window(action).ok_or_else(|| {
                    format!("the events bracket no {} window", action_name(action))
                })?;
                let ahead = self.ahead.remove(&(data.trial.id.clone(), action));
                Ok(match ahead {
                    Some(done) if done.window == *window => done,
                    _ => self.window(window, &data.arm, &data.audio),
                })
            })
            .collect();
        self.ahead.retain(|(id, _), _| *id != data.trial.id);
        let [push, grasp, _release] = [0, 1, 2].map(|i| &windows[i]);

        let (z_f_m, delta_z_m) = match push
            .as_ref()
            .map_err(Clone::clone)
            .and_then(|w| w.proprio.clone())
        {
            Ok(p) => (Some(p[0]), Some(p[1])),
            Err(reason) => {
                note("z_f", reason.clone());
                note("delta_z", reason);
                (None, None)
            }
        };
        let w_g_m = match grasp
            .as_ref()
            .map_err(Clone::clone)
            .and_then(|w| w.proprio.clone())
        {
            Ok(p) => Some(p[0]),
            Err(reason) => {
                note("w_g", reason);
                None
            }
        };
        let mics: Vec<String> = data.audio.iter().map(|(mic, _)| mic.clone()).collect();
        let mut a_play = Some(Vec::new());
        for (m, mic) in mics.iter().enumerate() {
            for (action, window) in FEATURE_ACTIONS.iter().zip(&windows) {
                let block = window
                    .as_ref()
                    .map_err(Clone::clone)
                    .and_then(|w| w.audio[m].clone());
                match block {
                    Ok(values) => {
                        if let Some(v) = a_play.as_mut() {
                            v.extend(values);
                        }
                    }
                    Err(reason) => {
                        note(&block_name(mic, *action), reason);
                        a_play = None;
                    }
                }
            }
        }
        let a_play_pca = match (&a_play, &self.config.pca) {
            (Some(v), Some(pca)) => match pca.transform(v) {
                Ok(projected) => Some(projected),
                Err(e) => {
                    note("a_play_pca", e.to_string());
                    None
                }
            },
            _ => None,
        };
        TrialFeatures {
            trial: data.trial.clone(),
            windows: data.windows.clone(),
            z_f_m,
            delta_z_m,
            w_g_m,
            a_play_mics: mics,
            n_mfcc: self.config.mfcc.n_mfcc as u32,
            a_play,
            a_play_pca,
            missing,
        }
    }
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
