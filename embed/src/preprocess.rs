//! Images to the normalised tensors a trunk takes.
//!
//! The whole overhead frame is resized (not cropped) to a square input: the
//! slice can lie anywhere on the board, and a crop could cut it off. The
//! resize is a bilinear (triangle) convolution whose support widens with the
//! scale factor, so a downscaled frame is averaged, not sampled; the
//! SIMD resizer of `fast_image_resize` does it in a fraction of a
//! millisecond, a tenth of `image`'s time for the same filter, which
//! matters when every overhead image must be embedded within 50 ms.

use burn::prelude::*;
use fast_image_resize::images::{Image, ImageRef};
use fast_image_resize::{FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer};
use image::RgbImage;

use crate::trunk::TrunkKind;

/// `image` resized to `size`×`size`, RGB bytes.
fn resized(image: &RgbImage, size: u32) -> Vec<u8> {
    let source = ImageRef::new(
        image.width(),
        image.height(),
        image.as_raw(),
        PixelType::U8x3,
    )
    .expect("an RgbImage's buffer holds its pixels");
    let mut target = Image::new(size, size, PixelType::U8x3);
    Resizer::new()
        .resize(
            &source,
            &mut target,
            &ResizeOptions::new().resize_alg(ResizeAlg::Convolution(FilterType::Bilinear)),
        )
        .expect("RGB to RGB of nonzero size");
    target.into_vec()
}

/// Resizes each image to `size`×`size`, normalises it as `kind`'s weights
/// expect, and stacks them into `[n, 3, size, size]`.
pub fn batch(images: &[&RgbImage], size: u32, kind: TrunkKind, device: &Device) -> Tensor<4> {
    let (mean, std) = kind.normalization();
    let plane = (size * size) as usize;
    let mut values = vec![0f32; images.len() * 3 * plane];
    for (image, out) in images.iter().zip(values.chunks_exact_mut(3 * plane)) {
        for (i, pixel) in resized(image, size).chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[c * plane + i] = (f32::from(pixel[c]) - mean[c]) / std[c];
            }
        }
    }
    let size = size as usize;
    Tensor::from_data(
        TensorData::new(values, [images.len(), 3, size, size]),
        device,
    )
}
