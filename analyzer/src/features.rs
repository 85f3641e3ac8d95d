//! One trial's features from its [`TrialData`]: `P`, `A_play` (and its PCA
//! projection) and the labels, with every part that cannot be computed
//! marked and explained rather than dropped.

use std::collections::hash_map::{Entry, HashMap};

use pwf_protocol::messages::{Action, MissingFeature, TrialFeatures};

use crate::dsp::mfcc::{MfccParams, MfccPlan};
use crate::pca::Pca;
use crate::play_audio::{self, block_name};
use crate::proprio;
use crate::trial::{action_name, TrialData, FEATURE_ACTIONS};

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
}

impl Extractor {
    /// An extractor computing features as `config` says.
    pub fn new(config: FeatureConfig) -> Self {
        Self {
            config,
            plans: HashMap::new(),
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

    /// Computes a trial's features; never fails, reports instead.
    pub fn compute(&mut self, data: &TrialData) -> TrialFeatures {
        let mut missing = data.problems.clone();
        let mut note = |feature: &str, reason: String| {
            missing.push(MissingFeature {
                feature: feature.to_owned(),
                reason,
            })
        };
        let arm_in = |action: Action| -> Result<Vec<_>, String> {
            let w = data
                .window(action)
                .ok_or_else(|| format!("the events bracket no {} window", action_name(action)))?;
            Ok(data
                .arm
                .iter()
                .filter(|s| w.start_ns <= s.t_ns && s.t_ns < w.end_ns)
                .cloned()
                .collect())
        };

        let (z_f_m, delta_z_m) = match arm_in(Action::Push).and_then(|s| proprio::push_depth(&s)) {
            Ok((z_f, dz)) => (Some(z_f), Some(dz)),
            Err(reason) => {
                note("z_f", reason.clone());
                note("delta_z", reason);
                (None, None)
            }
        };
        let w_g_m = match arm_in(Action::Grasp).and_then(|s| proprio::grasp_width(&s)) {
            Ok(w) => Some(w),
            Err(reason) => {
                note("w_g", reason);
                None
            }
        };

        let mics: Vec<String> = data.audio.iter().map(|(mic, _)| mic.clone()).collect();
        let mut a_play = Some(Vec::new());
        for (mic, chunks) in &data.audio {
            for action in FEATURE_ACTIONS {
                let block = data
                    .window(action)
                    .ok_or_else(|| format!("the events bracket no {} window", action_name(action)))
                    .and_then(|w| play_audio::window_audio(chunks, w.start_ns, w.end_ns))
                    .and_then(|audio| self.summary(&audio));
                match block {
                    Ok(values) => {
                        if let Some(v) = a_play.as_mut() {
                            v.extend(values);
                        }
                    }
                    Err(reason) => {
                        note(&block_name(mic, action), reason);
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
