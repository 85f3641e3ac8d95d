use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{Action, Trial};

/// The paper's per-trial features, as the analyzer publishes them on
/// `pwf/<rig>/analyzer/features` when a trial ends (and as `pwf features`
/// computes them from a recording).
///
/// Nothing is silently left out: a feature that cannot be computed is
/// `None` (or absent from `a_play`) and has an entry in `missing` saying why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrialFeatures {
    /// The trial, with the human labels the conductor announced.
    pub trial: Trial,
    /// The action windows the conductor's events bracketed, rig clock.
    pub windows: Vec<ActionWindow>,
    /// End-effector z when the push first reaches 10 N, m.
    pub z_f_m: Option<f64>,
    /// End-effector z at first contact minus `z_f_m`, m.
    pub delta_z_m: Option<f64>,
    /// Gripper width when the grasp reaches 60 N, m.
    pub w_g_m: Option<f64>,
    /// Microphones in `a_play`, in order.
    pub a_play_mics: Vec<String>,
    /// MFCC coefficients per frame behind `a_play`.
    pub n_mfcc: u32,
    /// Playing audio: for each microphone, for push, grasp and release, the
    /// mean then the standard deviation over frames of each MFCC
    /// coefficient. `None` when any part is missing.
    pub a_play: Option<Vec<f64>>,
    /// `a_play` projected by the analyzer's PCA model, when it has one.
    pub a_play_pca: Option<Vec<f64>>,
    /// Microphones in `a_cut`, in order; empty when the slice was not cut
    /// in this rig.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub a_cut_mics: Vec<String>,
    /// Cutting audio: for each cutting microphone, the mean then the
    /// standard deviation over the cut window's frames of each MFCC
    /// coefficient. A cutting trial carries its own; a playing trial, its
    /// slice's (the trial named by `trial.cut_trial`), so each playing
    /// trial has all four of the paper's feature sets. `None` when the
    /// slice was not cut here or a part is missing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_cut: Option<Vec<f64>>,
    /// `a_cut` projected by the analyzer's cutting PCA model, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_cut_pca: Option<Vec<f64>>,
    /// What could not be computed, and why.
    pub missing: Vec<MissingFeature>,
}

/// One action of a trial as bracketed by the conductor's events.
impl TrialFeatures {
    /// A trial's features before any is computed: the analyzer's start,
    /// and a test's sample of labels alone.
    pub fn of_trial(trial: Trial, windows: Vec<ActionWindow>, n_mfcc: u32) -> Self {
        Self {
            trial,
            windows,
            z_f_m: None,
            delta_z_m: None,
            w_g_m: None,
            a_play_mics: Vec::new(),
            n_mfcc,
            a_play: None,
            a_play_pca: None,
            a_cut_mics: Vec::new(),
            a_cut: None,
            a_cut_pca: None,
            missing: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ActionWindow {
    /// The action.
    pub action: Action,
    /// Its start event's capture time, ns.
    pub start_ns: i64,
    /// Its end event's capture time, ns.
    pub end_ns: i64,
}

/// A feature the analyzer could not compute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MissingFeature {
    /// Which feature: `z_f`, `delta_z`, `w_g`, `a_play/<mic>/<action>`, …
    pub feature: String,
    /// Why, for a person to read.
    pub reason: String,
}
