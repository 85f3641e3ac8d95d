//! The models the live analyzer runs on every overhead image: the frozen
//! trunk, one embedding head per triplet metric, and the classifiers that
//! turn a trial's embeddings into predictions.
//!
//! `pwf eval` writes them to a directory; `pwf agent analyzer --models DIR`
//! reads it. The directory holds burnpack files and a card, `models.json`,
//! that says what each file is, how the trunk is fed, and how well each
//! classifier scored in the evaluation. The trunk runs once per image; the
//! heads and classifiers are small.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::classify::{Classifier, Standardizer};
use crate::mlp::{Mlp, MlpShape};
use crate::preprocess;
use crate::trunk::{Trunk, TrunkKind};

/// The card's file name.
pub const CARD: &str = "models.json";

/// The card's format; a reader refuses any other.
pub const FORMAT: u32 = 1;

/// What a models directory holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Card {
    /// [`FORMAT`].
    pub format: u32,
    /// The trunk, stored in `trunk.bpk`.
    pub trunk: TrunkKind,
    /// Square input size the heads were trained at, px.
    pub input_size: u32,
    /// What the models were trained on, for a person to read.
    pub trained_on: String,
    /// The embedding heads.
    pub heads: Vec<HeadCard>,
    /// The classifiers, each reading one head's embedding.
    pub predictors: Vec<PredictorCard>,
}

/// One embedding head.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HeadCard {
    /// The triplet metric, in the paper's notation (`A_play+P`).
    pub metric: String,
    /// The metric as a key chunk (`a_play_p`): where its embeddings go.
    pub key: String,
    /// The head's widths.
    pub shape: MlpShape,
}

/// One classifier.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PredictorCard {
    /// `food`, `hardness` or `juiciness`.
    pub task: String,
    /// The metric of the head whose embedding it reads.
    pub metric: String,
    /// Class names, in output order.
    pub classes: Vec<String>,
    /// Hidden widths.
    pub hidden: [usize; 2],
    /// Input scaling.
    pub standardizer: Standardizer,
    /// The evaluation's score of this task on this metric's embedding
    /// (accuracy in [0, 1]), which is why this metric was chosen.
    pub evaluated_accuracy: f64,
}

/// Why a models directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        cause: String,
    },
    /// The card does not describe a usable set of models.
    #[error("{path}: {cause}")]
    Card {
        /// The card.
        path: PathBuf,
        /// What is wrong with it.
        cause: String,
    },
}

/// One classifier's answer about one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    /// The task.
    pub task: String,
    /// The metric it read.
    pub metric: String,
    /// The most probable class.
    pub class: String,
    /// Its probability.
    pub probability: f64,
}

/// A classifier with what the card says of it.
pub struct Predictor {
    /// Its card entry.
    pub card: PredictorCard,
    /// The fitted classifier.
    pub classifier: Classifier,
}

/// The loaded models, on the CPU.
pub struct LiveModels {
    card: Card,
    /// As trained, for saving.
    trunk: Trunk,
    /// Its batch norms folded, for inference.
    folded: Trunk,
    heads: Vec<Mlp>,
    /// Each classifier with the index of the head it reads.
    classifiers: Vec<(usize, Classifier)>,
}

/// The index of the head of `metric`.
fn head_of(heads: &[HeadCard], metric: &str) -> Option<usize> {
    heads.iter().position(|h| h.metric == metric)
}

fn head_file(key: &str) -> String {
    format!("head-{key}.bpk")
}

fn predictor_file(task: &str) -> String {
    format!("predict-{task}.bpk")
}

impl LiveModels {
    /// Puts trained models together.
    ///
    /// # Panics
    /// If a predictor reads a metric that none of the heads embeds.
    pub fn new(
        trunk: Trunk,
        input_size: u32,
        trained_on: String,
        heads: Vec<(HeadCard, Mlp)>,
        predictors: Vec<Predictor>,
    ) -> Self {
        let (head_cards, heads): (Vec<HeadCard>, Vec<Mlp>) = heads.into_iter().unzip();
        let (predictor_cards, classifiers) = predictors
            .into_iter()
            .map(|p| {
                let head = head_of(&head_cards, &p.card.metric)
                    .unwrap_or_else(|| panic!("no head embeds {}", p.card.metric));
                (p.card, (head, p.classifier))
            })
            .unzip();
        Self {
            card: Card {
                format: FORMAT,
                trunk: trunk.kind(),
                input_size,
                trained_on,
                heads: head_cards,
                predictors: predictor_cards,
            },
            folded: trunk.clone().folded(),
            trunk,
            heads,
            classifiers,
        }
    }

    /// What the models are.
    pub fn card(&self) -> &Card {
        &self.card
    }

    /// Writes the card and every model into `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), LiveError> {
        let fail = |path: PathBuf, cause: String| LiveError::File { path, cause };
        std::fs::create_dir_all(dir).map_err(|e| fail(dir.to_owned(), e.to_string()))?;
        let store = |module: &dyn Fn(&mut BurnpackStore) -> Result<(), String>, name: &str| {
            let path = dir.join(name);
            let mut store = BurnpackStore::from_file(&path)
                .overwrite(true)
                .auto_extension(false);
            module(&mut store).map_err(|cause| fail(path, cause))
        };
        store(
            &|s| self.trunk.save_into(s).map_err(|e| e.to_string()),
            "trunk.bpk",
        )?;
        for (head, card) in self.heads.iter().zip(&self.card.heads) {
            store(
                &|s| head.save_into(s).map_err(|e| e.to_string()),
                &head_file(&card.key),
            )?;
        }
        for ((_, classifier), card) in self.classifiers.iter().zip(&self.card.predictors) {
            store(
                &|s| classifier.model.save_into(s).map_err(|e| e.to_string()),
                &predictor_file(&card.task),
            )?;
        }
        let path = dir.join(CARD);
        let json = serde_json::to_string_pretty(&self.card).expect("a card serialises");
        std::fs::write(&path, json).map_err(|e| fail(path, e.to_string()))
    }

    /// Reads a directory written by [`LiveModels::save`].
    pub fn load(dir: &Path) -> Result<Self, LiveError> {
        let card_path = dir.join(CARD);
        let text = std::fs::read_to_string(&card_path).map_err(|e| LiveError::File {
            path: card_path.clone(),
            cause: format!("{e} (write a models directory with `pwf eval`)"),
        })?;
        let bad_card = |cause: String| LiveError::Card {
            path: card_path.clone(),
            cause,
        };
        let card: Card = serde_json::from_str(&text).map_err(|e| bad_card(e.to_string()))?;
        if card.format != FORMAT {
            return Err(bad_card(format!(
                "format {} (this pwf reads format {FORMAT})",
                card.format
            )));
        }
        let device = Device::flex();
        let load = |module: &mut dyn FnMut(&mut BurnpackStore) -> Result<(), String>,
                    name: &str| {
            let path = dir.join(name);
            let mut store = BurnpackStore::from_file(&path).auto_extension(false);
            module(&mut store).map_err(|cause| LiveError::File { path, cause })
        };
        let mut trunk = Trunk::new(card.trunk, &device);
        load(
            &mut |s| trunk.load_from(s).map(|_| ()).map_err(|e| e.to_string()),
            "trunk.bpk",
        )?;
        let mut heads = Vec::new();
        for head_card in &card.heads {
            if head_card.shape.input != card.trunk.feature_dim() {
                return Err(bad_card(format!(
                    "head {} takes {} features but {} gives {}",
                    head_card.metric,
                    head_card.shape.input,
                    card.trunk,
                    card.trunk.feature_dim()
                )));
            }
            let mut head = Mlp::seeded(head_card.shape, 0, &device);
            load(
                &mut |s| head.load_from(s).map(|_| ()).map_err(|e| e.to_string()),
                &head_file(&head_card.key),
            )?;
            heads.push(head);
        }
        let mut classifiers = Vec::new();
        for predictor in &card.predictors {
            let Some(head) = head_of(&card.heads, &predictor.metric) else {
                return Err(bad_card(format!(
                    "the {} classifier reads {}, which no head embeds",
                    predictor.task, predictor.metric
                )));
            };
            let shape = MlpShape {
                input: card.heads[head].shape.output,
                hidden: predictor.hidden,
                output: predictor.classes.len(),
            };
            let mut model = Mlp::seeded(shape, 0, &device);
            load(
                &mut |s| model.load_from(s).map(|_| ()).map_err(|e| e.to_string()),
                &predictor_file(&predictor.task),
            )?;
            let classifier = Classifier {
                standardizer: predictor.standardizer.clone(),
                model,
            };
            classifiers.push((head, classifier));
        }
        Ok(Self {
            card,
            folded: trunk.clone().folded(),
            trunk,
            heads,
            classifiers,
        })
    }

    /// Runs the models a few times on a blank image. The first passes of a
    /// process allocate and fault in their working memory (the first image
    /// took 200 ms, the second 120 ms, against 40–70 ms after); the live
    /// analyzer warms up before its first real image.
    pub fn warm_up(&self) {
        let size = self.card.input_size;
        let blank = RgbImage::from_pixel(size, size, image::Rgb([128, 128, 128]));
        for _ in 0..3 {
            let embeddings = self.embed(&blank);
            self.predict(&embeddings);
        }
    }

    /// Every head's embedding of `image`, in the card's order of heads.
    pub fn embed(&self, image: &RgbImage) -> Vec<Vec<f32>> {
        let device = Device::flex();
        let input = preprocess::batch(&[image], self.card.input_size, self.card.trunk, &device);
        let features = self.folded.features(input);
        self.heads
            .iter()
            .map(|head| {
                head.forward(features.clone())
                    .into_data()
                    .try_into_vec()
                    .expect("float embeddings")
            })
            .collect()
    }

    /// Every classifier's answer for one image's `embeddings` (as
    /// [`LiveModels::embed`] returns them).
    pub fn predict(&self, embeddings: &[Vec<f32>]) -> Vec<Predicted> {
        self.card
            .predictors
            .iter()
            .zip(&self.classifiers)
            .map(|(card, (head, classifier))| {
                let head = *head;
                let probabilities = &classifier.probabilities(&embeddings[head..=head])[0];
                let (best, probability) = probabilities
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .expect("at least one class");
                Predicted {
                    task: card.task.clone(),
                    metric: card.metric.clone(),
                    class: card.classes[best].clone(),
                    probability: f64::from(*probability),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classify::FitConfig;
    use crate::net::head_shape;

    fn image(shade: u8) -> RgbImage {
        RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([shade, (x * 4) as u8, (y * 5) as u8])
        })
    }

    /// Small random models over the real architecture.
    fn models() -> LiveModels {
        let device = Device::flex();
        let kind = TrunkKind::EfficientnetLite0;
        let trunk = Trunk::new(kind, &device);
        let head = Mlp::seeded(head_shape(kind), 3, &device);
        let rows: Vec<Vec<f32>> = (0..12)
            .map(|i| {
                (0..head_shape(kind).output)
                    .map(|c| ((i * c) % 7) as f32)
                    .collect()
            })
            .collect();
        let labels: Vec<usize> = (0..12).map(|i| i % 2).collect();
        let config = FitConfig {
            steps: 5,
            ..FitConfig::default()
        };
        let classifier = Classifier::fit(&rows, &labels, 2, &config);
        LiveModels::new(
            trunk,
            32,
            "a test".into(),
            vec![(
                HeadCard {
                    metric: "P".into(),
                    key: "p".into(),
                    shape: head_shape(kind),
                },
                head,
            )],
            vec![Predictor {
                card: PredictorCard {
                    task: "hardness".into(),
                    metric: "P".into(),
                    classes: vec!["hard".into(), "soft".into()],
                    hidden: config.hidden,
                    standardizer: classifier.standardizer.clone(),
                    evaluated_accuracy: 0.5,
                },
                classifier,
            }],
        )
    }

    #[test]
    fn saved_models_load_and_answer_as_before() {
        let dir = tempfile::tempdir().unwrap();
        let models = models();
        models.save(dir.path()).unwrap();
        let loaded = LiveModels::load(dir.path()).unwrap();
        for shade in [0, 200] {
            let before = models.embed(&image(shade));
            let after = loaded.embed(&image(shade));
            assert_eq!(before, after);
            assert_eq!(before[0].len(), 64);
            assert_eq!(models.predict(&before), loaded.predict(&after));
        }
    }

    #[test]
    fn a_missing_or_foreign_directory_is_one_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let error = LiveModels::load(dir.path()).err().unwrap().to_string();
        assert!(
            error.contains("models.json") && error.contains("pwf eval"),
            "{error}"
        );
        models().save(dir.path()).unwrap();
        let card = dir.path().join(CARD);
        let text = std::fs::read_to_string(&card).unwrap();
        std::fs::write(&card, text.replace("\"format\": 1", "\"format\": 9")).unwrap();
        let error = LiveModels::load(dir.path()).err().unwrap().to_string();
        assert!(error.contains("format 9"), "{error}");
        std::fs::write(&card, &text).unwrap();
        std::fs::remove_file(dir.path().join("head-p.bpk")).unwrap();
        let error = LiveModels::load(dir.path()).err().unwrap().to_string();
        assert!(error.contains("head-p.bpk"), "{error}");
    }
}
