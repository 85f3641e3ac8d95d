//! ResNet-34 (He et al. 2016), the paper's trunk, in torchvision's layout.
//!
//! Field names follow `torchvision.models.resnet34` exactly (`conv1`, `bn1`,
//! `layer1.0.conv1`, …), except that torchvision's `downsample` is an
//! `nn.Sequential` indexed `0` (convolution) and `1` (batch norm), which
//! [`crate::weights`] maps onto the named fields of [`Downsample`]. A user's
//! torchvision checkpoint therefore loads unchanged.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;

use super::folding::{conv_bn, fold};

/// Channels of the pooled feature vector the trunk hands to a head.
pub const FEATURE_DIM: usize = 512;

fn conv(device: &Device, channels: [usize; 2], kernel: usize, stride: usize) -> Conv2d {
    let pad = kernel / 2;
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .with_bias(false)
        .init(device)
}

/// A batch norm; `None` once folded into its convolution.
fn batch_norm(device: &Device, channels: usize) -> Option<BatchNorm> {
    Some(BatchNormConfig::new(channels).init(device))
}

/// The 1×1 projection of a block's input when its shape changes.
#[derive(Module, Debug)]
pub struct Downsample {
    conv: Conv2d,
    bn: Option<BatchNorm>,
}

/// Two 3×3 convolutions with a residual connection.
#[derive(Module, Debug)]
pub struct BasicBlock {
    conv1: Conv2d,
    bn1: Option<BatchNorm>,
    conv2: Conv2d,
    bn2: Option<BatchNorm>,
    downsample: Option<Downsample>,
}

impl BasicBlock {
    fn new(device: &Device, input: usize, output: usize, stride: usize) -> Self {
        let downsample = (stride != 1 || input != output).then(|| Downsample {
            conv: conv(device, [input, output], 1, stride),
            bn: batch_norm(device, output),
        });
        Self {
            conv1: conv(device, [input, output], 3, stride),
            bn1: batch_norm(device, output),
            conv2: conv(device, [output, output], 3, 1),
            bn2: batch_norm(device, output),
            downsample,
        }
    }

    fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        let x = relu(conv_bn(&self.conv1, &self.bn1, input.clone()));
        let x = conv_bn(&self.conv2, &self.bn2, x);
        let identity = match &self.downsample {
            Some(down) => conv_bn(&down.conv, &down.bn, input),
            None => input,
        };
        relu(x + identity)
    }

    fn fold_batch_norms(&mut self) {
        fold(&mut self.conv1, &mut self.bn1);
        fold(&mut self.conv2, &mut self.bn2);
        if let Some(down) = &mut self.downsample {
            fold(&mut down.conv, &mut down.bn);
        }
    }
}

/// One stage: `blocks` basic blocks, the first of which changes the width
/// and (for stride 2) halves the resolution. ResNet-34 stacks [3, 4, 6, 3].
fn layer(
    device: &Device,
    input: usize,
    output: usize,
    blocks: usize,
    stride: usize,
) -> Vec<BasicBlock> {
    (0..blocks)
        .map(|i| match i {
            0 => BasicBlock::new(device, input, output, stride),
            _ => BasicBlock::new(device, output, output, 1),
        })
        .collect()
}

/// The whole network, ImageNet classifier included.
#[derive(Module, Debug)]
pub struct ResNet34 {
    conv1: Conv2d,
    bn1: Option<BatchNorm>,
    maxpool: MaxPool2d,
    layer1: Vec<BasicBlock>,
    layer2: Vec<BasicBlock>,
    layer3: Vec<BasicBlock>,
    layer4: Vec<BasicBlock>,
    fc: Linear,
}

impl ResNet34 {
    /// A randomly initialised network; load weights with [`crate::weights`].
    pub fn new(device: &Device) -> Self {
        Self {
            conv1: conv(device, [3, 64], 7, 2),
            bn1: batch_norm(device, 64),
            maxpool: MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(),
            layer1: layer(device, 64, 64, 3, 1),
            layer2: layer(device, 64, 128, 4, 2),
            layer3: layer(device, 128, 256, 6, 2),
            layer4: layer(device, 256, 512, 3, 2),
            fc: LinearConfig::new(FEATURE_DIM, 1000).init(device),
        }
    }

    /// Globally average-pooled features, `[batch, 512]`, of normalised
    /// `[batch, 3, h, w]` images.
    pub fn features(&self, images: Tensor<4>) -> Tensor<2> {
        let mut x = relu(conv_bn(&self.conv1, &self.bn1, images));
        x = self.maxpool.forward(x);
        for block in self.blocks() {
            x = block.forward(x);
        }
        x.mean_dim(3).mean_dim(2).flatten(1, 3)
    }

    /// ImageNet logits, `[batch, 1000]`.
    pub fn logits(&self, images: Tensor<4>) -> Tensor<2> {
        self.fc.forward(self.features(images))
    }

    fn blocks(&self) -> impl Iterator<Item = &BasicBlock> {
        self.layer1
            .iter()
            .chain(&self.layer2)
            .chain(&self.layer3)
            .chain(&self.layer4)
    }

    /// Folds every batch norm into its convolution (see
    /// [`super::folding`]).
    pub fn fold_batch_norms(&mut self) {
        fold(&mut self.conv1, &mut self.bn1);
        for layer in [
            &mut self.layer1,
            &mut self.layer2,
            &mut self.layer3,
            &mut self.layer4,
        ] {
            layer.iter_mut().for_each(BasicBlock::fold_batch_norms);
        }
    }
}
