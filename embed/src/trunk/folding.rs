//! Batch norms folded into the convolutions before them, for inference.
//!
//! At inference a batch norm is an affine map per channel, so it can be
//! multiplied into the preceding convolution's weights and added to its
//! bias: one pass over each activation instead of two. On this CPU that is
//! about a fifth of a trunk's forward pass. Training keeps the batch norms
//! (their statistics move), so only a trunk that is no longer trained is
//! folded ([`super::Trunk::folded`]).

use burn::module::Param;
use burn::nn::conv::Conv2d;
use burn::nn::BatchNorm;
use burn::prelude::*;

/// `bn(conv(x))`, or `conv(x)` once the batch norm is folded into `conv`.
pub fn conv_bn(conv: &Conv2d, bn: &Option<BatchNorm>, x: Tensor<4>) -> Tensor<4> {
    let y = conv.forward(x);
    match bn {
        Some(bn) => bn.forward(y),
        None => y,
    }
}

/// Folds `bn` into `conv` and removes it.
pub fn fold(conv: &mut Conv2d, bn: &mut Option<BatchNorm>) {
    let Some(norm) = bn.take() else { return };
    let std = norm.running_var.value().add_scalar(norm.epsilon).sqrt();
    let scale = norm.gamma.val() / std;
    let shift = norm.beta.val() - norm.running_mean.value() * scale.clone();
    let [out, ..] = conv.weight.dims();
    let weight = conv.weight.val() * scale.clone().reshape([out, 1, 1, 1]);
    let bias = match &conv.bias {
        Some(bias) => bias.val() * scale + shift,
        None => shift,
    };
    conv.weight = Param::from_tensor(weight);
    conv.bias = Some(Param::from_tensor(bias));
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::RunningState;
    use burn::nn::conv::Conv2dConfig;
    use burn::nn::{BatchNormConfig, PaddingConfig2d};
    use burn::tensor::Distribution;

    fn values(tensor: Tensor<4>) -> Vec<f32> {
        tensor.into_data().try_into_vec().unwrap()
    }

    #[test]
    fn a_folded_convolution_computes_what_the_pair_did() {
        let device = Device::flex();
        let random = |shape: [usize; 1], low: f64, high: f64| {
            Tensor::<1>::random(shape, Distribution::Uniform(low, high), &device)
        };
        for (groups, bias) in [(1, false), (4, false), (1, true)] {
            let mut conv = Conv2dConfig::new([4, 4], [3, 3])
                .with_groups(groups)
                .with_padding(PaddingConfig2d::Same)
                .with_bias(bias)
                .init(&device);
            let mut norm = BatchNormConfig::new(4).with_epsilon(1e-3).init(&device);
            norm.gamma = Param::from_tensor(random([4], 0.5, 2.0));
            norm.beta = Param::from_tensor(random([4], -1.0, 1.0));
            norm.running_mean = RunningState::new(random([4], -1.0, 1.0));
            norm.running_var = RunningState::new(random([4], 0.1, 3.0));
            let mut bn = Some(norm);
            let x = Tensor::<4>::random([2, 4, 9, 7], Distribution::Default, &device);
            let before = values(conv_bn(&conv, &bn, x.clone()));
            fold(&mut conv, &mut bn);
            assert!(bn.is_none());
            let after = values(conv_bn(&conv, &bn, x));
            let worst = before
                .iter()
                .zip(&after)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "groups {groups}, bias {bias}: {worst}");
        }
    }
}
