//! Training an embedding with the triplet loss: seeded, resumable, and
//! reporting its progress to the caller (the CLI draws a bar).
//!
//! One epoch draws as many triplets as there are samples (from the
//! [`Positives`], seeded by the run's seed and the epoch number, so a resumed
//! run draws what an uninterrupted one would) and takes Adam steps over them
//! in batches. After every epoch the model, the optimiser state and the
//! losses so far are written to the checkpoint directory, each file replaced
//! atomically; [`train`] picks up from there when the directory holds a
//! checkpoint of the same configuration.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::nn::loss::{Reduction, TripletMarginLoss, TripletMarginLossConfig};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use serde::{Deserialize, Serialize};

use crate::mlp::Mlp;
use crate::net::{EmbeddingNet, ImageSet};
use crate::triplets::{Positives, Triplet, TripletError};

/// How to train.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Passes, each of as many triplets as samples.
    pub epochs: usize,
    /// Triplets per Adam step.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Seeds every epoch's triplets (callers seed the initial weights with it too).
    pub seed: u64,
    /// The triplet loss margin, in embedding units.
    pub margin: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 30,
            batch_size: 64,
            learning_rate: 1e-3,
            seed: 0,
            margin: 1.0,
        }
    }
}

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The samples cannot make triplets.
    #[error(transparent)]
    Triplets(#[from] TripletError),
    /// The configuration cannot train.
    #[error("training: {0}")]
    Config(String),
    /// A checkpoint could not be written or read.
    #[error("checkpoint {}: {cause}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        cause: String,
    },
}

/// Where training is, after each step.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Of this many.
    pub epochs: usize,
    /// Step within the epoch, from 1.
    pub step: usize,
    /// Of this many.
    pub steps: usize,
    /// This step's loss.
    pub loss: f32,
}

/// A model the triplet loss can train: it embeds a batch of its samples.
pub trait Embedder: Module {
    /// What the model is fed.
    type Samples: ?Sized;

    /// How many samples there are.
    fn count(samples: &Self::Samples) -> usize;

    /// Embeddings `[indices.len(), dim]` of the chosen samples.
    fn embed_batch(&self, samples: &Self::Samples, indices: &[usize], device: &Device)
        -> Tensor<2>;
}

/// A frozen trunk's cached features, one row per sample, into the head.
impl Embedder for Mlp {
    type Samples = [Vec<f32>];

    fn count(samples: &[Vec<f32>]) -> usize {
        samples.len()
    }

    fn embed_batch(&self, samples: &[Vec<f32>], indices: &[usize], device: &Device) -> Tensor<2> {
        let dim = samples.first().map_or(0, Vec::len);
        let rows: Vec<f32> = indices
            .iter()
            .flat_map(|&i| samples[i].iter().copied())
            .collect();
        self.forward(Tensor::from_data(
            TensorData::new(rows, [indices.len(), dim]),
            device,
        ))
    }
}

/// Images through trunk and head: fine-tuning end to end.
impl Embedder for EmbeddingNet {
    type Samples = ImageSet;

    fn count(samples: &ImageSet) -> usize {
        samples.images.len()
    }

    fn embed_batch(&self, samples: &ImageSet, indices: &[usize], device: &Device) -> Tensor<2> {
        self.embed(samples.batch(self.trunk_kind(), indices, device))
    }
}

/// What [`train`] hands back.
pub struct Trained<M> {
    /// The model, for inference (no autodiff).
    pub model: M,
    /// Mean loss of every epoch, the resumed ones included.
    pub epoch_losses: Vec<f32>,
}

/// What a checkpoint records besides the tensors.
#[derive(Debug, Serialize, Deserialize)]
struct CheckpointState {
    config: TrainConfig,
    epoch_losses: Vec<f32>,
}

/// The files of a checkpoint directory.
struct Checkpoint {
    dir: PathBuf,
}

impl Checkpoint {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn error(&self, name: &str, cause: impl ToString) -> TrainError {
        TrainError::Checkpoint {
            path: self.path(name),
            cause: cause.to_string(),
        }
    }

    /// The state of a checkpoint of `config`, if the directory holds one.
    fn state(&self, config: &TrainConfig) -> Result<Option<CheckpointState>, TrainError> {
        let path = self.path("state.json");
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(None);
        };
        let state: CheckpointState =
            serde_json::from_str(&text).map_err(|e| self.error("state.json", e))?;
        let resumable = TrainConfig {
            epochs: config.epochs,
            ..state.config.clone()
        };
        if resumable != *config {
            return Err(self.error(
                "state.json",
                format!(
                    "was written with another configuration ({:?}); use another directory",
                    state.config
                ),
            ));
        }
        Ok(Some(state))
    }

    fn load<M: Embedder>(
        &self,
        model: &mut M,
        optimizer: ModuleOptimizer,
    ) -> Result<ModuleOptimizer, TrainError> {
        model
            .load_from(&mut BurnpackStore::from_file(self.path("model.bpk")))
            .map_err(|e| self.error("model.bpk", e))?;
        optimizer
            .load(self.path("optimizer.bpk"))
            .map_err(|e| self.error("optimizer.bpk", format!("{e:?}")))
    }

    /// Writes every file beside its final name, then renames it into place.
    fn save<M: Embedder>(
        &self,
        model: &M,
        optimizer: &ModuleOptimizer,
        state: &CheckpointState,
    ) -> Result<(), TrainError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| self.error("", e))?;
        let staged = |name: &str| self.path(&format!("{name}.partial"));
        let publish = |name: &str| {
            std::fs::rename(staged(name), self.path(name)).map_err(|e| self.error(name, e))
        };
        model
            .save_into(
                &mut BurnpackStore::from_file(staged("model.bpk"))
                    .overwrite(true)
                    .auto_extension(false),
            )
            .map_err(|e| self.error("model.bpk", e))?;
        optimizer
            .save(staged("optimizer.bpk"))
            .map_err(|e| self.error("optimizer.bpk", format!("{e:?}")))?;
        let json = serde_json::to_string_pretty(state).map_err(|e| self.error("state.json", e))?;
        std::fs::write(staged("state.json"), json).map_err(|e| self.error("state.json", e))?;
        // state.json goes last: it is what says the checkpoint is whole.
        publish("model.bpk")?;
        publish("optimizer.bpk")?;
        publish("state.json")
    }
}

/// Trains `model` (created on an autodiff device) on `samples` with
/// triplets drawn from `positives`, resuming from `checkpoint_dir` when it
/// holds a checkpoint of the same configuration.
pub fn train<M: Embedder>(
    mut model: M,
    samples: &M::Samples,
    positives: &Positives,
    config: &TrainConfig,
    checkpoint_dir: Option<&Path>,
    on_step: &mut dyn FnMut(&Progress),
) -> Result<Trained<M>, TrainError> {
    if config.batch_size == 0
        || config.learning_rate.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
    {
        return Err(TrainError::Config(format!(
            "the batch size ({}) and learning rate ({}) must be positive",
            config.batch_size, config.learning_rate
        )));
    }
    let count = M::count(samples);
    if count != positives.len() {
        return Err(TrainError::Config(format!(
            "{count} samples but positives for {}",
            positives.len()
        )));
    }
    let device = model
        .devices()
        .into_iter()
        .next()
        .ok_or_else(|| TrainError::Config("the model has no parameters".into()))?;
    let mut optimizer = AdamConfig::new().init();
    let checkpoint = checkpoint_dir.map(|dir| Checkpoint {
        dir: dir.to_owned(),
    });
    let mut epoch_losses = Vec::new();
    if let Some(checkpoint) = &checkpoint {
        if let Some(state) = checkpoint.state(config)? {
            optimizer = checkpoint.load(&mut model, optimizer)?;
            epoch_losses = state.epoch_losses;
        }
    }
    let steps = count.div_ceil(config.batch_size);
    // PyTorch's TripletMarginLoss: L2 distances, hinge at the margin, batch mean.
    let triplet_loss = TripletMarginLossConfig::new()
        .with_margin(config.margin)
        .init();
    for epoch in epoch_losses.len() + 1..=config.epochs {
        let triplets = positives.sample(count, epoch_seed(config.seed, epoch))?;
        let mut total = 0.0;
        for (step, batch) in triplets.chunks(config.batch_size).enumerate() {
            let value;
            (model, value) = train_step(
                model,
                &mut optimizer,
                &triplet_loss,
                samples,
                batch,
                config.learning_rate,
                &device,
            );
            let n = batch.len();
            total += value * n as f32;
            on_step(&Progress {
                epoch,
                epochs: config.epochs,
                step: step + 1,
                steps,
                loss: value,
            });
        }
        epoch_losses.push(total / count as f32);
        if let Some(checkpoint) = &checkpoint {
            let state = CheckpointState {
                config: config.clone(),
                epoch_losses: epoch_losses.clone(),
            };
            checkpoint.save(&model, &optimizer, &state)?;
        }
    }
    Ok(Trained {
        model: model.valid(),
        epoch_losses,
    })
}

/// One Adam step on a batch of triplets; returns the model and the loss
/// before the step.
fn train_step<M: Embedder>(
    model: M,
    optimizer: &mut ModuleOptimizer,
    triplet_loss: &TripletMarginLoss,
    samples: &M::Samples,
    batch: &[Triplet],
    learning_rate: f64,
    device: &Device,
) -> (M, f32) {
    let mut indices: Vec<usize> = batch.iter().map(|t| t.anchor).collect();
    indices.extend(batch.iter().map(|t| t.positive));
    indices.extend(batch.iter().map(|t| t.negative));
    let embedded = model.embed_batch(samples, &indices, device);
    let n = batch.len();
    let [anchor, positive, negative] = [0, 1, 2].map(|k| embedded.clone().narrow(0, k * n, n));
    let loss = triplet_loss.forward(anchor, positive, negative, Reduction::Mean);
    let value: f32 = loss.clone().into_scalar();
    let grads = GradientsParams::from_grads(loss.backward(), &model);
    (optimizer.step(learning_rate, model, grads), value)
}

/// Each epoch's triplet seed: the run's seed mixed with the epoch (SplitMix64).
fn epoch_seed(seed: u64, epoch: usize) -> u64 {
    let mut z = seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Embeddings of every sample, `batch_size` at a time, as rows.
pub fn embed_all<M: Embedder>(
    model: &M,
    samples: &M::Samples,
    batch_size: usize,
    device: &Device,
) -> Vec<Vec<f32>> {
    let indices: Vec<usize> = (0..M::count(samples)).collect();
    embed_chosen(model, samples, &indices, batch_size, device)
}

/// Embeddings of the samples `indices` picks, `batch_size` at a time, as
/// rows in the same order.
pub fn embed_chosen<M: Embedder>(
    model: &M,
    samples: &M::Samples,
    indices: &[usize],
    batch_size: usize,
    device: &Device,
) -> Vec<Vec<f32>> {
    indices
        .chunks(batch_size.max(1))
        .flat_map(|chunk| {
            let embedded = model.embed_batch(samples, chunk, device);
            let [rows, dim] = embedded.dims();
            let values: Vec<f32> = embedded
                .into_data()
                .try_into_vec()
                .expect("float embeddings");
            (0..rows)
                .map(move |r| values[r * dim..(r + 1) * dim].to_vec())
                .collect::<Vec<_>>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::MlpShape;

    /// 40 samples in 4 clusters of 8-dimensional features.
    fn clustered() -> Vec<Vec<f32>> {
        (0..40)
            .map(|i| {
                (0..8)
                    .map(|d| ((i % 4) * 3 + d % 2) as f32 + ((i * 31 + d * 17) % 23) as f32 * 0.02)
                    .collect()
            })
            .collect()
    }

    fn head(seed: u64) -> Mlp {
        let shape = MlpShape {
            input: 8,
            hidden: [16, 16],
            output: 4,
        };
        Mlp::seeded(shape, seed, &Device::flex().autodiff())
    }

    fn positives(samples: &[Vec<f32>]) -> Positives {
        let rows: Vec<Vec<f64>> = samples
            .iter()
            .map(|r| r.iter().map(|&v| f64::from(v)).collect())
            .collect();
        Positives::nearest(&rows, 5).unwrap()
    }

    #[test]
    fn a_training_step_lowers_the_loss_on_its_batch() {
        let samples = clustered();
        let batch = positives(&samples).sample(32, 3).unwrap();
        let device = Device::flex().autodiff();
        let loss = TripletMarginLossConfig::new().init();
        let mut optimizer = AdamConfig::new().init();
        let mut step = |model| {
            train_step(
                model,
                &mut optimizer,
                &loss,
                &samples[..],
                &batch,
                1e-2,
                &device,
            )
        };
        let (model, before) = step(head(1));
        let (_, after) = step(model);
        assert!(before > 0.0 && after < before, "{before} → {after}");
    }

    #[test]
    fn a_resumed_run_ends_where_an_uninterrupted_one_does() {
        let samples = clustered();
        let positives = positives(&samples);
        let config = TrainConfig {
            epochs: 4,
            batch_size: 8,
            learning_rate: 1e-2,
            seed: 5,
            margin: 1.0,
        };
        let run =
            |seed, config: &TrainConfig, dir: Option<&Path>, on_step: &mut dyn FnMut(&Progress)| {
                train(head(seed), &samples[..], &positives, config, dir, on_step)
            };
        let straight = run(2, &config, None, &mut |_| {}).unwrap();

        let dir = tempfile::tempdir().unwrap();
        let first_half = TrainConfig {
            epochs: 2,
            ..config.clone()
        };
        run(2, &first_half, Some(dir.path()), &mut |_| {}).unwrap();
        let mut steps = 0;
        // A fresh model: everything comes from the checkpoint.
        let resumed = run(9, &config, Some(dir.path()), &mut |_| steps += 1).unwrap();
        assert_eq!(steps, 2 * 5, "only epochs 3 and 4 run");
        assert_eq!(resumed.epoch_losses, straight.epoch_losses);
        let device = Device::flex();
        assert_eq!(
            embed_all(&resumed.model, &samples[..], 16, &device),
            embed_all(&straight.model, &samples[..], 16, &device)
        );

        let other = TrainConfig {
            learning_rate: 0.5,
            ..config
        };
        let refused = run(2, &other, Some(dir.path()), &mut |_| {});
        assert!(refused
            .err()
            .unwrap()
            .to_string()
            .contains("another configuration"));
    }
}
