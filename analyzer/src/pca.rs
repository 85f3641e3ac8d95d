//! Principal component analysis as scikit-learn's `PCA(n_components=k)`:
//! centre on the mean, SVD of the centred data (nalgebra), components signed
//! by sklearn's `svd_flip(u_based_decision=False)` (the largest-magnitude
//! entry of each component is positive), explained variance `S²/(n−1)` and
//! its ratio over the total variance. Models save to and load from JSON.

use std::path::Path;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Why a PCA cannot be fitted, applied or stored.
#[derive(Debug, thiserror::Error)]
pub enum PcaError {
    /// Data of the wrong shape or with non-finite values.
    #[error("PCA: {0}")]
    Data(String),
    /// A model file that cannot be read or written.
    #[error("PCA model {path}: {reason}")]
    File { path: String, reason: String },
}

/// A fitted PCA.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pca {
    /// Per-feature mean of the training data.
    pub mean: Vec<f64>,
    /// `k` unit components of `d` features, by decreasing variance.
    pub components: Vec<Vec<f64>>,
    /// Variance along each component, `S²/(n−1)`.
    pub explained_variance: Vec<f64>,
    /// Share of the total variance along each component.
    pub explained_variance_ratio: Vec<f64>,
    /// Singular values of the centred data.
    pub singular_values: Vec<f64>,
}

impl Pca {
    /// Fits `n_components` components to `rows` (samples × features).
    pub fn fit(rows: &[Vec<f64>], n_components: usize) -> Result<Self, PcaError> {
        let n = rows.len();
        let d = rows.first().map_or(0, Vec::len);
        if n < 2 || d == 0 {
            return Err(PcaError::Data(format!(
                "need at least 2 samples of at least 1 feature, got {n} × {d}"
            )));
        }
        if rows.iter().any(|r| r.len() != d) {
            return Err(PcaError::Data("rows have different lengths".into()));
        }
        if rows.iter().flatten().any(|x| !x.is_finite()) {
            return Err(PcaError::Data("data holds NaN or infinity".into()));
        }
        if n_components == 0 || n_components > n.min(d) {
            return Err(PcaError::Data(format!(
                "n_components {n_components} must be in 1..={}",
                n.min(d)
            )));
        }
        let mean: Vec<f64> = (0..d)
            .map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / n as f64)
            .collect();
        let centred = DMatrix::from_fn(n, d, |i, j| rows[i][j] - mean[j]);
        let svd = centred.svd(false, true);
        let v_t = svd.v_t.expect("V was requested");
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        let variance = |s: f64| s * s / (n - 1) as f64;
        let total: f64 = svd.singular_values.iter().map(|&s| variance(s)).sum();
        let mut pca = Pca {
            mean,
            components: Vec::new(),
            explained_variance: Vec::new(),
            explained_variance_ratio: Vec::new(),
            singular_values: Vec::new(),
        };
        for &i in order.iter().take(n_components) {
            let mut component: Vec<f64> = v_t.row(i).iter().copied().collect();
            let largest =
                component
                    .iter()
                    .copied()
                    .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
            if largest < 0.0 {
                component.iter_mut().for_each(|x| *x = -*x);
            }
            let s = svd.singular_values[i];
            pca.components.push(component);
            pca.singular_values.push(s);
            pca.explained_variance.push(variance(s));
            pca.explained_variance_ratio.push(if total > 0.0 {
                variance(s) / total
            } else {
                0.0
            });
        }
        Ok(pca)
    }

    /// Projects one sample onto the components.
    pub fn transform(&self, x: &[f64]) -> Result<Vec<f64>, PcaError> {
        if x.len() != self.mean.len() {
            return Err(PcaError::Data(format!(
                "sample has {} features, the model {}",
                x.len(),
                self.mean.len()
            )));
        }
        Ok(self
            .components
            .iter()
            .map(|c| {
                c.iter()
                    .zip(x)
                    .zip(&self.mean)
                    .map(|((c, x), m)| c * (x - m))
                    .sum()
            })
            .collect())
    }

    /// Writes the model as JSON.
    pub fn save(&self, path: &Path) -> Result<(), PcaError> {
        let file_err = |reason: String| PcaError::File {
            path: path.display().to_string(),
            reason,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| file_err(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| file_err(e.to_string()))
    }

    /// Reads a model written by [`Pca::save`].
    pub fn load(path: &Path) -> Result<Self, PcaError> {
        let file_err = |reason: String| PcaError::File {
            path: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file_err(e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| file_err(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_of_points_has_one_component_along_it() {
        let rows: Vec<Vec<f64>> = (0..10).map(|i| vec![i as f64, 2.0 * i as f64]).collect();
        let pca = Pca::fit(&rows, 1).unwrap();
        let c = &pca.components[0];
        assert!(
            (c[0] - 1.0 / 5f64.sqrt()).abs() < 1e-12 && (c[1] - 2.0 / 5f64.sqrt()).abs() < 1e-12
        );
        assert!((pca.explained_variance_ratio[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn models_round_trip_through_json_and_bad_input_is_refused() {
        let rows = vec![
            vec![1.0, 2.0, 3.0],
            vec![2.0, 0.0, 1.0],
            vec![0.0, 1.0, 5.0],
        ];
        let pca = Pca::fit(&rows, 2).unwrap();
        let path = std::env::temp_dir().join(format!("pwf-pca-{}.json", std::process::id()));
        pca.save(&path).unwrap();
        // JSON keeps 17 significant digits; parsing may land one ulp away.
        let loaded = Pca::load(&path).unwrap();
        let flat = |p: &Pca| -> Vec<f64> {
            let mut v = p.mean.clone();
            v.extend(p.components.iter().flatten());
            v.extend(&p.explained_variance);
            v.extend(&p.explained_variance_ratio);
            v
        };
        let drift = flat(&loaded)
            .iter()
            .zip(flat(&pca))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(drift < 1e-15, "{drift}");
        assert_eq!(loaded.components.len(), 2);
        assert!(Pca::fit(&rows, 4).is_err());
        assert!(Pca::fit(&[vec![f64::NAN, 1.0], vec![0.0, 1.0]], 1).is_err());
        assert!(pca.transform(&[1.0]).is_err());
    }
}
