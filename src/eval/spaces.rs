//! The triplet metrics: the feature spaces whose nearest neighbours are a
//! sample's positives, and the labels whose sharers are.
//!
//! - `A_play`: the PCA (10 components) of the summarised play MFCCs;
//! - `A_cut`: the same of the summarised MFCCs of the cut that made the
//!   slice (every playing trial of a slice shares its cut's);
//! - `P`: the PCA of `[z_f, Δz, w_g]`, each standardised first (they are in
//!   different ranges);
//! - `A_play+P`: the PCA of both spaces side by side, each scaled to unit
//!   total variance so that neither outweighs the other by its dimension;
//! - `F` and `S`: the food item and the slice type.
//!
//! PCA is unsupervised and fitted on every sample given; positives are
//! chosen among the samples given (the caller passes its training split).

use anyhow::Result;
use pwf_analyzer::pca::Pca;
use pwf_embed::triplets::Positives;

use super::dataset::Sample;

/// Positives per sample for the feature metrics, as in the paper.
pub const NEAREST: usize = 10;

/// Principal components kept of `A_play` and of `A_cut`.
const AUDIO_COMPONENTS: usize = 10;

/// What makes two samples alike for the triplet loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Play audio.
    APlay,
    /// Cutting audio.
    ACut,
    /// Proprioception.
    P,
    /// Both.
    APlayP,
    /// Food label.
    Food,
    /// Slice-type label.
    SliceType,
}

impl Metric {
    /// The paper's name.
    pub fn name(self) -> &'static str {
        match self {
            Metric::APlay => "A_play",
            Metric::ACut => "A_cut",
            Metric::P => "P",
            Metric::APlayP => "A_play+P",
            Metric::Food => "F",
            Metric::SliceType => "S",
        }
    }

    /// The name as a key chunk: where the live analyzer publishes this
    /// metric's embeddings, `pwf/<rig>/analyzer/embedding/<key>`.
    pub fn key(self) -> &'static str {
        match self {
            Metric::APlay => "a_play",
            Metric::ACut => "a_cut",
            Metric::P => "p",
            Metric::APlayP => "a_play_p",
            Metric::Food => "f",
            Metric::SliceType => "s",
        }
    }

    /// The metrics Table 1 trains embeddings with, in its order (A_cut
    /// only when the data has cutting audio for every trial).
    pub const TABLE1: [Metric; 6] = [
        Metric::APlay,
        Metric::ACut,
        Metric::P,
        Metric::APlayP,
        Metric::Food,
        Metric::SliceType,
    ];

    /// The metrics of the cooked study.
    pub const TABLE2: [Metric; 3] = [Metric::APlay, Metric::P, Metric::APlayP];
}

/// Columns scaled to zero mean and unit deviation (constant columns to 0).
fn standardized(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = rows.len().max(1) as f64;
    let dim = rows.first().map_or(0, Vec::len);
    let mean: Vec<f64> = (0..dim)
        .map(|c| rows.iter().map(|r| r[c]).sum::<f64>() / n)
        .collect();
    let std: Vec<f64> = (0..dim)
        .map(|c| (rows.iter().map(|r| (r[c] - mean[c]).powi(2)).sum::<f64>() / n).sqrt())
        .collect();
    rows.iter()
        .map(|r| {
            r.iter()
                .enumerate()
                .map(|(c, v)| {
                    if std[c] > 0.0 {
                        (v - mean[c]) / std[c]
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

/// Rows scaled so that their columns' variances sum to 1.
fn unit_total_variance(rows: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let n = rows.len().max(1) as f64;
    let dim = rows.first().map_or(0, Vec::len);
    let total: f64 = (0..dim)
        .map(|c| {
            let mean = rows.iter().map(|r| r[c]).sum::<f64>() / n;
            rows.iter().map(|r| (r[c] - mean).powi(2)).sum::<f64>() / n
        })
        .sum();
    let scale = if total > 0.0 {
        total.sqrt().recip()
    } else {
        1.0
    };
    rows.into_iter()
        .map(|r| r.into_iter().map(|v| v * scale).collect())
        .collect()
}

/// The rows projected on their first `components` principal components.
pub fn pca_rows(rows: &[Vec<f64>], components: usize) -> Result<Vec<Vec<f64>>> {
    pca_fitted_on(rows, rows, components)
}

/// `rows` projected on the first `components` principal components of
/// `fit` (as many as `fit` has, at most).
fn pca_fitted_on(fit: &[Vec<f64>], rows: &[Vec<f64>], components: usize) -> Result<Vec<Vec<f64>>> {
    let k = components
        .min(fit.len())
        .min(fit.first().map_or(0, Vec::len));
    let pca = Pca::fit(fit, k)?;
    Ok(rows
        .iter()
        .map(|r| pca.transform(r))
        .collect::<Result<_, _>>()?)
}

/// The PCA space of `A_play`: what the figures and the audio baseline use.
pub fn a_play_space(samples: &[&Sample]) -> Result<Vec<Vec<f64>>> {
    let rows: Vec<Vec<f64>> = samples.iter().map(|s| s.a_play().to_vec()).collect();
    pca_rows(&rows, AUDIO_COMPONENTS)
}

/// The PCA space of `A_cut`, fitted on each cut once (playing trials of a
/// slice repeat their cut's vector, which would weigh a slice by its trial
/// count); an error if a sample's slice was not cut.
pub fn a_cut_space(samples: &[&Sample]) -> Result<Vec<Vec<f64>>> {
    let rows = samples
        .iter()
        .map(|s| {
            s.a_cut()
                .map(<[f64]>::to_vec)
                .ok_or_else(|| anyhow::anyhow!("trial {} has no A_cut", s.features.trial.id))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut seen = std::collections::HashSet::new();
    let cuts: Vec<Vec<f64>> = samples
        .iter()
        .zip(&rows)
        .filter(|(s, _)| seen.insert(s.features.trial.cut_trial.clone()))
        .map(|(_, row)| row.clone())
        .collect();
    pca_fitted_on(&cuts, &rows, AUDIO_COMPONENTS)
}

/// The space of a feature metric, one row per sample.
pub fn space(metric: Metric, samples: &[&Sample]) -> Result<Vec<Vec<f64>>> {
    let proprio = || -> Vec<Vec<f64>> { samples.iter().map(|s| s.proprio().to_vec()).collect() };
    match metric {
        Metric::APlay => a_play_space(samples),
        Metric::ACut => a_cut_space(samples),
        Metric::P => pca_rows(&standardized(&proprio()), 3),
        Metric::APlayP => {
            let audio = unit_total_variance(a_play_space(samples)?);
            let touch = unit_total_variance(standardized(&proprio()));
            let both: Vec<Vec<f64>> = audio
                .into_iter()
                .zip(touch)
                .map(|(mut a, t)| {
                    a.extend(t);
                    a
                })
                .collect();
            let dim = both.first().map_or(0, Vec::len);
            pca_rows(&both, dim)
        }
        Metric::Food | Metric::SliceType => unreachable!("label metrics have no space"),
    }
}

/// Each sample's positives under `metric`.
pub fn positives(metric: Metric, samples: &[&Sample]) -> Result<Positives> {
    Ok(match metric {
        Metric::Food => {
            Positives::same_label(&samples.iter().map(|s| s.food_item()).collect::<Vec<_>>())?
        }
        Metric::SliceType => Positives::same_label(
            &samples
                .iter()
                .map(|s| s.features.trial.slice_type)
                .collect::<Vec<_>>(),
        )?,
        feature => Positives::nearest(
            &space(feature, samples)?,
            NEAREST.min(samples.len().saturating_sub(2)),
        )?,
    })
}
