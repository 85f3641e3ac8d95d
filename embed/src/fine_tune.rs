//! The paper's image baseline as the paper trained it: the pretrained trunk
//! and a three-layer head fine-tuned end to end on a task's labels.
//!
//! The frozen baseline (a classifier on the trunk's cached features) asks
//! what ImageNet features already hold; this one asks what the images can
//! be taught to tell. Training is mini-batch Adam over shuffled images,
//! softmax cross-entropy for classes and mean squared error for a value
//! (scaled by the training values' mean and deviation). Every epoch's order
//! comes from the seed, and the head's initial weights too, so a fit is
//! repeatable.

use burn::nn::loss::{CrossEntropyLossConfig, MseLoss, Reduction};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::mlp::{Mlp, MlpShape};
use crate::net::{EmbeddingNet, ImageSet};
use crate::train::embed_chosen;
use crate::trunk::Trunk;

/// How to fine-tune.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTuneConfig {
    /// Passes over the training images.
    pub epochs: usize,
    /// Images per Adam step.
    pub batch_size: usize,
    /// Adam's learning rate, for trunk and head alike (small: the trunk's
    /// pretrained weights are the point).
    pub learning_rate: f64,
    /// The head's hidden widths (the evaluation's classifiers').
    pub hidden: [usize; 2],
    /// Seeds the head's initial weights and every epoch's order.
    pub seed: u64,
}

impl Default for FineTuneConfig {
    fn default() -> Self {
        Self {
            epochs: 5,
            batch_size: 16,
            learning_rate: 1e-4,
            hidden: [128, 64],
            seed: 0,
        }
    }
}

/// What the network learns to output for each training image.
#[derive(Debug, Clone, Copy)]
pub enum Target<'a> {
    /// One of `count` classes.
    Classes {
        /// Each image's class.
        labels: &'a [usize],
        /// How many classes there are.
        count: usize,
    },
    /// A value (a slice's width).
    Values(&'a [f64]),
}

impl Target<'_> {
    fn len(&self) -> usize {
        match self {
            Target::Classes { labels, .. } => labels.len(),
            Target::Values(values) => values.len(),
        }
    }
}

/// A fine-tuned network and what it needs to read its outputs.
pub struct FineTuned {
    net: EmbeddingNet,
    /// A value's mean and deviation, `None` for classes.
    value_scale: Option<(f64, f64)>,
}

/// Fine-tunes `trunk` with a fresh head on the images `train` picks from
/// `images`, whose targets `target` gives in the same order.
///
/// # Panics
/// If `train` and `target` differ in length or there are none.
pub fn fine_tune(
    trunk: &Trunk,
    images: &ImageSet,
    train: &[usize],
    target: Target,
    config: &FineTuneConfig,
) -> FineTuned {
    let count = train.len();
    assert!(
        count > 0 && count == target.len(),
        "{count} images, {} targets",
        target.len()
    );
    let device = Device::flex().autodiff();
    let outputs = match target {
        Target::Classes { count, .. } => count,
        Target::Values(_) => 1,
    };
    let shape = MlpShape {
        input: trunk.kind().feature_dim(),
        hidden: config.hidden,
        output: outputs,
    };
    let head = Mlp::seeded(shape, config.seed, &device);
    let mut net = EmbeddingNet::new(trunk.clone().to_device(&device).train(), head);
    let value_scale = match target {
        Target::Values(values) => Some(mean_and_deviation(values)),
        Target::Classes { .. } => None,
    };
    let cross_entropy = CrossEntropyLossConfig::new().init(&device);
    let mut optimizer = AdamConfig::new().init();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut order: Vec<usize> = (0..count).collect();
    for _ in 0..config.epochs {
        order.shuffle(&mut rng);
        for batch in order.chunks(config.batch_size.max(1)) {
            let picked: Vec<usize> = batch.iter().map(|&k| train[k]).collect();
            let outputs = net.embed(images.batch(net.trunk_kind(), &picked, &device));
            let loss = match target {
                Target::Classes { labels, .. } => {
                    let classes: Vec<i64> = batch.iter().map(|&i| labels[i] as i64).collect();
                    let classes = Tensor::<1, Int>::from_data(
                        TensorData::new(classes, [batch.len()]),
                        &device,
                    );
                    cross_entropy.forward(outputs, classes)
                }
                Target::Values(values) => {
                    let (mean, deviation) = value_scale.expect("values are scaled");
                    let scaled: Vec<f32> = batch
                        .iter()
                        .map(|&i| ((values[i] - mean) / deviation) as f32)
                        .collect();
                    let scaled =
                        Tensor::<2>::from_data(TensorData::new(scaled, [batch.len(), 1]), &device);
                    MseLoss::new().forward(outputs, scaled, Reduction::Mean)
                }
            };
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optimizer.step(config.learning_rate, net, grads);
        }
    }
    FineTuned {
        net: net.valid(),
        value_scale,
    }
}

fn mean_and_deviation(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, variance.sqrt().max(f64::MIN_POSITIVE))
}

impl FineTuned {
    /// The network's raw outputs for the images `chosen` picks, in batches.
    fn outputs(&self, images: &ImageSet, chosen: &[usize]) -> Vec<Vec<f32>> {
        embed_chosen(&self.net, images, chosen, 16, &Device::flex())
    }

    /// The most probable class of each image `chosen` picks.
    pub fn predict_classes(&self, images: &ImageSet, chosen: &[usize]) -> Vec<usize> {
        self.outputs(images, chosen)
            .iter()
            .map(|logits| {
                (0..logits.len())
                    .max_by(|&a, &b| logits[a].total_cmp(&logits[b]).then(b.cmp(&a)))
                    .unwrap_or(0)
            })
            .collect()
    }

    /// The value of each image `chosen` picks, in the training values' units.
    ///
    /// # Panics
    /// If the network was fine-tuned on classes.
    pub fn predict_values(&self, images: &ImageSet, chosen: &[usize]) -> Vec<f64> {
        let (mean, deviation) = self.value_scale.expect("fine-tuned on values");
        self.outputs(images, chosen)
            .iter()
            .map(|output| f64::from(output[0]) * deviation + mean)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trunk::TrunkKind;
    use image::{Rgb, RgbImage};

    /// A flat image of `shade` with a bright square of side `side` px.
    fn picture(shade: u8, side: u32) -> RgbImage {
        let mut image = RgbImage::from_pixel(64, 64, Rgb([shade, shade / 2, 40]));
        for y in 0..side {
            for x in 0..side {
                image.put_pixel(8 + x, 8 + y, Rgb([250, 250, 250]));
            }
        }
        image
    }

    #[test]
    fn fine_tuning_learns_the_labels_and_the_values_of_its_images() {
        // A random trunk is enough to show the loop learns: its features
        // are a fixed function of the image the head and trunk adapt.
        let trunk = Trunk::new(TrunkKind::EfficientnetLite0, &Device::flex());
        let sides = [4u32, 12, 20, 28];
        let images: Vec<RgbImage> = (0..24)
            .map(|i| picture(if i % 2 == 0 { 30 } else { 220 }, sides[i % 4]))
            .collect();
        let labels: Vec<usize> = (0..24).map(|i| i % 2).collect();
        let widths: Vec<f64> = (0..24).map(|i| f64::from(sides[i % 4])).collect();
        let set = ImageSet { images, size: 64 };
        let config = FineTuneConfig {
            epochs: 15,
            batch_size: 8,
            learning_rate: 1e-3,
            ..FineTuneConfig::default()
        };
        let all: Vec<usize> = (0..24).collect();
        let target = Target::Classes {
            labels: &labels,
            count: 2,
        };
        let classes = fine_tune(&trunk, &set, &all, target, &config);
        assert_eq!(classes.predict_classes(&set, &all), labels);
        let values = fine_tune(&trunk, &set, &all, Target::Values(&widths), &config);
        let predicted = values.predict_values(&set, &all);
        let rmse = (predicted
            .iter()
            .zip(&widths)
            .map(|(p, w)| (p - w).powi(2))
            .sum::<f64>()
            / 24.0)
            .sqrt();
        // The widths' own deviation is 8.9 px: the mean would miss by
        // that. Fifteen epochs of a random trunk learn the order and part
        // of the scale (measured: 5.2 px).
        assert!(rmse < 0.7 * 8.94, "rmse {rmse} px: {predicted:?}");
        assert!(
            predicted[..4].windows(2).all(|w| w[0] < w[1]),
            "wider squares, larger values: {predicted:?}"
        );
    }
}
