//! The embedding network: a trunk and the paper's three-layer head.

use burn::prelude::*;
use image::RgbImage;

use crate::mlp::{Mlp, MlpShape};
use crate::preprocess;
use crate::trunk::{Trunk, TrunkKind};

/// Hidden widths of the embedding head.
pub const HEAD_HIDDEN: [usize; 2] = [512, 256];

/// Size of an embedding: small enough for the 3-layer classifiers to train
/// on a thousand samples, large enough to keep the food's 21 kinds apart.
pub const EMBEDDING_DIM: usize = 64;

/// The head's shape for a trunk.
pub fn head_shape(kind: TrunkKind) -> MlpShape {
    MlpShape {
        input: kind.feature_dim(),
        hidden: HEAD_HIDDEN,
        output: EMBEDDING_DIM,
    }
}

/// Trunk (last layer removed) followed by a three-layer head: the
/// embedding head, or a fine-tuned baseline's classifier
/// ([`crate::fine_tune`]).
#[derive(Module, Debug)]
pub struct EmbeddingNet {
    trunk: Trunk,
    head: Mlp,
}

impl EmbeddingNet {
    /// Puts a trunk and a head together.
    pub fn new(trunk: Trunk, head: Mlp) -> Self {
        Self { trunk, head }
    }

    /// Which trunk the network has.
    pub fn trunk_kind(&self) -> TrunkKind {
        self.trunk.kind()
    }

    /// The head's outputs `[batch, head outputs]` of normalised images:
    /// embeddings, `EMBEDDING_DIM` wide, for an embedding head.
    pub fn embed(&self, images: Tensor<4>) -> Tensor<2> {
        self.head.forward(self.trunk.features(images))
    }
}

/// Images and the square input size they are resized to.
pub struct ImageSet {
    /// One per sample.
    pub images: Vec<RgbImage>,
    /// Input side, px.
    pub size: u32,
}

impl ImageSet {
    /// The chosen images as a normalised batch for `kind`.
    pub fn batch(&self, kind: TrunkKind, indices: &[usize], device: &Device) -> Tensor<4> {
        let chosen: Vec<&RgbImage> = indices.iter().map(|&i| &self.images[i]).collect();
        preprocess::batch(&chosen, self.size, kind, device)
    }
}
