use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::Trial;

/// A learned visual embedding of one overhead image, as the live analyzer
/// publishes it on `pwf/<rig>/analyzer/embedding/<modality>`: one per image
/// and per triplet metric of its models. The sample's capture time is the
/// image's, so the two line up on the rig clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Embedding {
    /// The triplet metric the embedding was trained with, in the paper's
    /// notation: `A_play`, `P`, `A_play+P`, `F`, `S`.
    pub metric: String,
    /// The camera agent whose image this is.
    pub camera: String,
    /// The image sample's sequence number on that camera's stream.
    pub image_seq: u64,
    /// The image trunk: `efficientnet-lite0` or `resnet34`.
    pub trunk: String,
    /// Square input size of the trunk, px.
    pub input_size: u32,
    /// The embedding.
    pub values: Vec<f32>,
    /// Decode, preprocessing and forward pass of this image, ms (shared by
    /// the image's embeddings: the trunk runs once).
    pub inference_ms: f64,
}

/// What the live analyzer's classifiers say of one trial's food, from the
/// embeddings of the overhead image taken before the play; published on
/// `pwf/<rig>/analyzer/predictions`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrialPredictions {
    /// The trial, with the labels the conductor announced (so a viewer sees
    /// truth beside prediction).
    pub trial: Trial,
    /// The image's sequence number on the camera's stream.
    pub image_seq: u64,
    /// One prediction per task.
    pub predictions: Vec<Prediction>,
}

/// One classifier's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Prediction {
    /// `food`, `hardness` or `juiciness`.
    pub task: String,
    /// The embedding metric the classifier reads.
    pub metric: String,
    /// The most probable class.
    pub class: String,
    /// Its softmax probability.
    pub probability: f64,
}
