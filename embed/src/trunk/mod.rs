//! The pretrained image trunks an embedding is built on.
//!
//! The paper's trunk is ResNet-34 pretrained on ImageNet with its last layer
//! removed. No ResNet-34 weights can be obtained on our CI machine, so the
//! CPU default is EfficientNet-Lite0, whose real ImageNet weights ship in a
//! PyPI wheel; ResNet-34 takes a user's torchvision weights. Both end in
//! global average pooling: [`Trunk::features`] is the trunk "with its last
//! layer removed", [`Trunk::logits`] keeps the ImageNet classifier.

pub mod efficientnet;
mod folding;
pub mod resnet;

use std::fmt;
use std::str::FromStr;

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use efficientnet::EfficientNetLite0;
use resnet::ResNet34;

/// Which trunk, as named on the command line and in model files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrunkKind {
    /// EfficientNet-Lite0, 1280 features; the CPU default.
    EfficientnetLite0,
    /// ResNet-34 in torchvision's layout, 512 features; the paper's.
    Resnet34,
}

impl TrunkKind {
    /// Every trunk, for help texts.
    pub const ALL: [TrunkKind; 2] = [TrunkKind::EfficientnetLite0, TrunkKind::Resnet34];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            TrunkKind::EfficientnetLite0 => "efficientnet-lite0",
            TrunkKind::Resnet34 => "resnet34",
        }
    }

    /// Length of [`Trunk::features`].
    pub fn feature_dim(self) -> usize {
        match self {
            TrunkKind::EfficientnetLite0 => efficientnet::FEATURE_DIM,
            TrunkKind::Resnet34 => resnet::FEATURE_DIM,
        }
    }

    /// Per-channel (mean, std) of the input normalisation the weights were
    /// trained with, in 0–255 pixel units: TensorFlow's Lite preprocessing
    /// for EfficientNet-Lite, torchvision's ImageNet statistics for ResNet.
    pub fn normalization(self) -> ([f32; 3], [f32; 3]) {
        match self {
            TrunkKind::EfficientnetLite0 => ([127.0; 3], [128.0; 3]),
            TrunkKind::Resnet34 => (
                [0.485 * 255.0, 0.456 * 255.0, 0.406 * 255.0],
                [0.229 * 255.0, 0.224 * 255.0, 0.225 * 255.0],
            ),
        }
    }
}

impl fmt::Display for TrunkKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TrunkKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = Self::ALL.iter().map(|k| k.name()).collect();
                format!("unknown trunk {s:?} (expected one of {})", names.join(", "))
            })
    }
}

/// A trunk network of either kind.
// A process holds one or two trunks; boxing the larger variant would save
// nothing that matters (and burn's derive does not see through a Box).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Trunk {
    /// See [`efficientnet`].
    EfficientnetLite0(EfficientNetLite0),
    /// See [`resnet`].
    Resnet34(ResNet34),
}

impl Trunk {
    /// A randomly initialised trunk; load weights with [`crate::weights`].
    pub fn new(kind: TrunkKind, device: &Device) -> Self {
        match kind {
            TrunkKind::EfficientnetLite0 => {
                Trunk::EfficientnetLite0(EfficientNetLite0::new(device))
            }
            TrunkKind::Resnet34 => Trunk::Resnet34(ResNet34::new(device)),
        }
    }

    /// Which trunk this is.
    pub fn kind(&self) -> TrunkKind {
        match self {
            Trunk::EfficientnetLite0(_) => TrunkKind::EfficientnetLite0,
            Trunk::Resnet34(_) => TrunkKind::Resnet34,
        }
    }

    /// Pooled features `[batch, feature_dim]` of normalised images
    /// `[batch, 3, h, w]` (see [`crate::preprocess`]).
    pub fn features(&self, images: Tensor<4>) -> Tensor<2> {
        match self {
            Trunk::EfficientnetLite0(net) => net.features(images),
            Trunk::Resnet34(net) => net.features(images),
        }
    }

    /// ImageNet logits `[batch, 1000]`.
    pub fn logits(&self, images: Tensor<4>) -> Tensor<2> {
        match self {
            Trunk::EfficientnetLite0(net) => net.logits(images),
            Trunk::Resnet34(net) => net.logits(images),
        }
    }

    /// The same trunk for inference only, its batch norms folded into the
    /// convolutions (see [`folding`]): faster, and no longer trainable
    /// or loadable from torch weights.
    pub fn folded(mut self) -> Self {
        match &mut self {
            Trunk::EfficientnetLite0(net) => net.fold_batch_norms(),
            Trunk::Resnet34(net) => net.fold_batch_norms(),
        }
        self
    }
}
