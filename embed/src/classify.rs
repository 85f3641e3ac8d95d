//! The 3-layer perceptrons that score embeddings: a classifier (softmax
//! cross-entropy) and a regressor (mean squared error).
//!
//! Inputs are standardised with the training rows' mean and deviation, a
//! regression target likewise; training is full-batch Adam from a seed, so a
//! fit is repeatable. The protocols (splits, folds) belong to the caller.

use burn::nn::loss::{CrossEntropyLossConfig, MseLoss, Reduction};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::activation::softmax;
use serde::{Deserialize, Serialize};

use crate::mlp::{Mlp, MlpShape};

/// How to fit a perceptron.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitConfig {
    /// Hidden widths.
    pub hidden: [usize; 2],
    /// Full-batch Adam steps.
    pub steps: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Seeds the initial weights.
    pub seed: u64,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            hidden: [128, 64],
            steps: 300,
            learning_rate: 3e-3,
            seed: 0,
        }
    }
}

/// Column means and deviations of the training rows, kept with a fitted
/// classifier so that new rows are scaled as its training rows were.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    mean: Vec<f64>,
    scale: Vec<f64>,
}

impl Standardizer {
    fn fit(rows: &[Vec<f32>]) -> Self {
        let dim = rows.first().map_or(0, Vec::len);
        let n = rows.len().max(1) as f64;
        let mean: Vec<f64> = (0..dim)
            .map(|c| rows.iter().map(|r| f64::from(r[c])).sum::<f64>() / n)
            .collect();
        let scale = (0..dim)
            .map(|c| {
                let var = rows
                    .iter()
                    .map(|r| (f64::from(r[c]) - mean[c]).powi(2))
                    .sum::<f64>()
                    / n;
                // A constant column carries nothing; leave it at zero.
                if var > 0.0 {
                    var.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        Self { mean, scale }
    }

    fn tensor(&self, rows: &[Vec<f32>], device: &Device) -> Tensor<2> {
        let dim = self.mean.len();
        let values: Vec<f32> = rows
            .iter()
            .flat_map(|r| {
                r.iter()
                    .enumerate()
                    .map(|(c, v)| ((f64::from(*v) - self.mean[c]) / self.scale[c]) as f32)
            })
            .collect();
        Tensor::from_data(TensorData::new(values, [rows.len(), dim]), device)
    }
}

/// Trains a perceptron of `outputs` outputs by full-batch Adam on `loss`.
fn fit(
    inputs: Tensor<2>,
    outputs: usize,
    config: &FitConfig,
    loss: impl Fn(Tensor<2>) -> Tensor<1>,
) -> Mlp {
    let device = inputs.device();
    let [_, dim] = inputs.dims();
    let shape = MlpShape {
        input: dim,
        hidden: config.hidden,
        output: outputs,
    };
    let mut model = Mlp::seeded(shape, config.seed, &device);
    let mut optimizer = AdamConfig::new().init();
    for _ in 0..config.steps {
        let value = loss(model.forward(inputs.clone()));
        let grads = GradientsParams::from_grads(value.backward(), &model);
        model = optimizer.step(config.learning_rate, model, grads);
    }
    model.valid()
}

fn training_device() -> Device {
    Device::flex().autodiff()
}

/// A fitted classifier: what the live analyzer keeps to predict with.
#[derive(Debug)]
pub struct Classifier {
    /// How inputs are scaled before the perceptron.
    pub standardizer: Standardizer,
    /// The perceptron, on the inference device.
    pub model: Mlp,
}

impl Classifier {
    /// Fits a classifier of `classes` classes on (`train`, `labels`).
    pub fn fit(train: &[Vec<f32>], labels: &[usize], classes: usize, config: &FitConfig) -> Self {
        let device = training_device();
        let standardizer = Standardizer::fit(train);
        let targets: Vec<i64> = labels.iter().map(|&l| l as i64).collect();
        let targets =
            Tensor::<1, Int>::from_data(TensorData::new(targets, [labels.len()]), &device);
        let cross_entropy = CrossEntropyLossConfig::new().init(&device);
        let model = fit(
            standardizer.tensor(train, &device),
            classes,
            config,
            |logits| cross_entropy.forward(logits, targets.clone()),
        );
        Self {
            standardizer,
            model: model.to_device(&Device::flex()),
        }
    }

    /// Each row's class probabilities (softmax of the logits).
    pub fn probabilities(&self, rows: &[Vec<f32>]) -> Vec<Vec<f32>> {
        let logits = self
            .model
            .forward(self.standardizer.tensor(rows, &Device::flex()));
        let [_, classes] = logits.dims();
        let values: Vec<f32> = softmax(logits, 1)
            .into_data()
            .try_into_vec()
            .expect("float probabilities");
        values.chunks(classes.max(1)).map(<[f32]>::to_vec).collect()
    }

    /// Each row's most probable class.
    pub fn predict(&self, rows: &[Vec<f32>]) -> Vec<usize> {
        self.model
            .forward(self.standardizer.tensor(rows, &Device::flex()))
            .argmax(1)
            .into_data()
            .try_into_vec_as::<i64>()
            .expect("integer classes")
            .into_iter()
            .map(|c| c as usize)
            .collect()
    }
}

/// Fits a classifier of `classes` classes on (`train`, `labels`) and
/// predicts the class of every row of `test`.
pub fn classify(
    train: &[Vec<f32>],
    labels: &[usize],
    classes: usize,
    test: &[Vec<f32>],
    config: &FitConfig,
) -> Vec<usize> {
    Classifier::fit(train, labels, classes, config).predict(test)
}

/// Fits a regressor on (`train`, `values`) and predicts a value for every
/// row of `test`.
pub fn regress(
    train: &[Vec<f32>],
    values: &[f64],
    test: &[Vec<f32>],
    config: &FitConfig,
) -> Vec<f64> {
    let device = training_device();
    let standardizer = Standardizer::fit(train);
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let scaled: Vec<f32> = values.iter().map(|v| ((v - mean) / std) as f32).collect();
    let targets = Tensor::<2>::from_data(TensorData::new(scaled, [values.len(), 1]), &device);
    let model = fit(
        standardizer.tensor(train, &device),
        1,
        config,
        |predicted| MseLoss::new().forward(predicted, targets.clone(), Reduction::Mean),
    );
    let predicted = model.forward(standardizer.tensor(test, &Device::flex()));
    predicted
        .into_data()
        .try_into_vec_as::<f32>()
        .expect("float predictions")
        .into_iter()
        .map(|p| f64::from(p) * std + mean)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two noisy blobs per class on a plane, and a line to regress.
    fn points(n: usize, offset: usize) -> (Vec<Vec<f32>>, Vec<usize>, Vec<f64>) {
        let mut rows = Vec::new();
        let mut labels = Vec::new();
        let mut values = Vec::new();
        for i in 0..n {
            let k = i + offset;
            let class = k % 3;
            let jitter = ((k * 7919) % 101) as f32 / 101.0 - 0.5;
            let x = class as f32 * 3.0 + jitter;
            let y = (k % 5) as f32 + jitter;
            rows.push(vec![x, y]);
            labels.push(class);
            values.push(2.0 * f64::from(y) + 10.0);
        }
        (rows, labels, values)
    }

    #[test]
    fn the_classifier_learns_separable_classes_and_the_regressor_a_line() {
        let (train, labels, values) = points(150, 0);
        let (test, test_labels, test_values) = points(60, 1000);
        let config = FitConfig::default();
        let predicted = classify(&train, &labels, 3, &test, &config);
        let correct = predicted
            .iter()
            .zip(&test_labels)
            .filter(|(p, l)| p == l)
            .count();
        assert!(correct >= 57, "{correct}/60");
        let estimates = regress(&train, &values, &test, &config);
        let rmse = (estimates
            .iter()
            .zip(&test_values)
            .map(|(e, v)| (e - v).powi(2))
            .sum::<f64>()
            / 60.0)
            .sqrt();
        // The targets span 10–18; a constant guess would be off by ~2.8.
        assert!(rmse < 0.5, "rmse {rmse}");
        // Seeded: the same fit twice gives the same predictions.
        assert_eq!(predicted, classify(&train, &labels, 3, &test, &config));
        // The probabilities are a distribution whose mode is the prediction.
        let classifier = Classifier::fit(&train, &labels, 3, &config);
        for (p, &class) in classifier.probabilities(&test).iter().zip(&predicted) {
            assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{p:?}");
            let mode = (0..3).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap();
            assert_eq!(mode, class, "{p:?}");
        }
    }
}
