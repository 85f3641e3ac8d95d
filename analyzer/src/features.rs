//! One trial's features from its [`TrialData`]: `P`, `A_play` (and its PCA
//! projection) and the labels, with every part that cannot be computed
//! marked and explained rather than dropped.

use pwf_protocol::messages::{Action, MissingFeature, TrialFeatures};

use crate::dsp::mfcc::MfccParams;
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

/// Computes a trial's features; never fails, reports instead.
pub fn compute(data: &TrialData, config: &FeatureConfig) -> TrialFeatures {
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

    let mics: Vec<String> = data.audio.keys().cloned().collect();
    let mut a_play = Some(Vec::new());
    for mic in &mics {
        for action in FEATURE_ACTIONS {
            let block = data
                .window(action)
                .ok_or_else(|| format!("the events bracket no {} window", action_name(action)))
                .and_then(|w| play_audio::window_audio(&data.audio[mic], w.start_ns, w.end_ns))
                .and_then(|audio| play_audio::mfcc_summary(&audio, &config.mfcc));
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
    let a_play_pca = match (&a_play, &config.pca) {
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
        n_mfcc: config.mfcc.n_mfcc as u32,
        a_play,
        a_play_pca,
        missing,
    }
}
