//! The embedding network: pretrained weights load for real, and
//! torchvision-named weights set every trunk tensor.

use std::path::{Path, PathBuf};
use std::process::Command;

use npyz::WriterBuilder;

use burn::prelude::*;
use pwf_agents::world::{catalog, render};
use pwf_embed::preprocess;
use pwf_embed::trunk::{Trunk, TrunkKind};
use pwf_embed::weights;

/// Two rendered overhead images of different foods.
fn overhead_images() -> Vec<image::RgbImage> {
    ["orange", "cucumber"]
        .iter()
        .map(|name| {
            let food = catalog::food(name, false).unwrap();
            let trial = catalog::trial(&food, 1, 0);
            render::overhead(7, &trial, false, 320, 240).0
        })
        .collect()
}

fn write_npy(path: &Path, shape: &[u64], values: &[f32]) {
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(std::fs::File::create(path).unwrap())
        .begin_nd()
        .unwrap();
    writer.extend(values.iter().copied()).unwrap();
    writer.finish().unwrap();
}

fn read_npy(path: &Path) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap();
    npyz::NpyFile::new(&bytes[..]).unwrap().into_vec().unwrap()
}

fn to_vec(tensor: Tensor<2>) -> Vec<f32> {
    tensor.into_data().try_into_vec().unwrap()
}

/// Largest |a − b| relative to the largest |b|.
fn relative_difference(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - y).abs())
        .fold(0f64, f64::max)
        / scale
}

fn top5(logits: &[f32]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..logits.len()).collect();
    order.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]));
    order.truncate(5);
    order
}

#[test]
fn pretrained_efficientnet_lite0_agrees_with_an_independent_numpy_forward_pass() {
    let python = crate::common::python();
    let weights_file = weights::packaged_efficientnet_lite0(&python).unwrap();
    let device = Device::flex();
    let kind = TrunkKind::EfficientnetLite0;
    let mut trunk = Trunk::new(kind, &device);
    let untrained = Trunk::new(kind, &device);
    let loaded = weights::load(&mut trunk, &weights_file).unwrap();
    // 296 tensors, less the 49 batch-norm counters burn has no place for.
    assert_eq!(loaded.applied, 247, "{loaded:?}");
    assert!(loaded.classifier);
    assert!(loaded
        .unused
        .iter()
        .all(|t| t.ends_with("num_batches_tracked")));

    let images = overhead_images();
    let refs: Vec<&image::RgbImage> = images.iter().collect();
    let input = preprocess::batch(&refs, 224, kind, &device);
    let dir = tempfile::tempdir().unwrap();
    let input_npy = dir.path().join("input.npy");
    write_npy(
        &input_npy,
        &[2, 3, 224, 224],
        &input.to_data().try_into_vec::<f32>().unwrap(),
    );
    let (features_npy, logits_npy) = (dir.path().join("f.npy"), dir.path().join("l.npy"));
    let status = Command::new(&python)
        .arg(crate::common::python_script("efficientnet_reference.py"))
        .args([&input_npy, &features_npy, &logits_npy])
        .status()
        .unwrap();
    assert!(status.success(), "the NumPy reference failed");
    let (expected_features, expected_logits) = (read_npy(&features_npy), read_npy(&logits_npy));

    let features = to_vec(trunk.features(input.clone()));
    let logits = to_vec(trunk.logits(input.clone()));
    let feature_error = relative_difference(&features, &expected_features);
    let logit_error = relative_difference(&logits, &expected_logits);
    assert!(feature_error < 1e-4, "features differ by {feature_error:e}");
    assert!(logit_error < 1e-4, "logits differ by {logit_error:e}");
    let expected_f32: Vec<f32> = expected_logits.iter().map(|&v| v as f32).collect();
    for row in 0..2 {
        let span = row * 1000..(row + 1) * 1000;
        assert_eq!(top5(&logits[span.clone()]), top5(&expected_f32[span]));
    }
    // Folding the batch norms into the convolutions changes nothing but
    // rounding.
    let folded = trunk.clone().folded();
    let folded_error = relative_difference(&to_vec(folded.logits(input.clone())), &expected_logits);
    assert!(
        folded_error < 1e-4,
        "folded logits differ by {folded_error:e}"
    );
    // The comparison can fail: random weights are far from the reference.
    let random_error = relative_difference(&to_vec(untrained.logits(input)), &expected_logits);
    assert!(random_error > 0.1, "{random_error}");
}

/// torchvision's ResNet-34 tensor names and shapes.
fn resnet34_layout() -> Vec<(String, Vec<usize>)> {
    let mut tensors = Vec::new();
    let bn = |tensors: &mut Vec<(String, Vec<usize>)>, name: &str, c: usize| {
        for part in ["weight", "bias", "running_mean", "running_var"] {
            tensors.push((format!("{name}.{part}"), vec![c]));
        }
        tensors.push((format!("{name}.num_batches_tracked"), vec![]));
    };
    tensors.push(("conv1.weight".into(), vec![64, 3, 7, 7]));
    bn(&mut tensors, "bn1", 64);
    let mut input = 64;
    for (layer, (blocks, width)) in [(3, 64), (4, 128), (6, 256), (3, 512)]
        .into_iter()
        .enumerate()
    {
        for block in 0..blocks {
            let p = format!("layer{}.{block}", layer + 1);
            let block_input = if block == 0 { input } else { width };
            tensors.push((format!("{p}.conv1.weight"), vec![width, block_input, 3, 3]));
            bn(&mut tensors, &format!("{p}.bn1"), width);
            tensors.push((format!("{p}.conv2.weight"), vec![width, width, 3, 3]));
            bn(&mut tensors, &format!("{p}.bn2"), width);
            if block == 0 && layer > 0 {
                tensors.push((
                    format!("{p}.downsample.0.weight"),
                    vec![width, block_input, 1, 1],
                ));
                bn(&mut tensors, &format!("{p}.downsample.1"), width);
            }
        }
        input = width;
    }
    tensors.push(("fc.weight".into(), vec![1000, 512]));
    tensors.push(("fc.bias".into(), vec![1000]));
    tensors
}

/// Writes a torchvision-named safetensors file with Python's `safetensors`
/// (value of tensor k, element i: k + i·1e-4), leaving out `drop` and
/// giving `reshape` another shape.
fn torchvision_file(dir: &Path, drop: &[&str], reshape: Option<(&str, Vec<usize>)>) -> PathBuf {
    let mut layout = resnet34_layout();
    layout.retain(|(name, _)| !drop.contains(&name.as_str()));
    if let Some((name, shape)) = &reshape {
        layout.iter_mut().find(|(n, _)| n == name).unwrap().1 = shape.clone();
    }
    let spec: Vec<String> = layout
        .iter()
        .map(|(name, shape)| {
            format!(
                "{name}:{}",
                shape
                    .iter()
                    .map(|d| d.to_string())
                    .collect::<Vec<_>>()
                    .join("x")
            )
        })
        .collect();
    let path = dir.join(format!(
        "resnet34-{}.safetensors",
        drop.len() + reshape.is_some() as usize
    ));
    let script = r#"
import sys, numpy as np
from safetensors.numpy import save_file
tensors = {}
for k, item in enumerate(sys.argv[2:]):
    name, shape = item.split(":")
    shape = [int(d) for d in shape.split("x")] if shape else []
    count = int(np.prod(shape)) if shape else 1
    dtype = np.int64 if name.endswith("num_batches_tracked") else np.float32
    tensors[name] = (k + 1e-4 * np.arange(count)).astype(dtype).reshape(shape)
save_file(tensors, sys.argv[1])
"#;
    let status = Command::new(crate::common::python())
        .args(["-c", script])
        .arg(&path)
        .args(&spec)
        .status()
        .unwrap();
    assert!(status.success());
    path
}

#[test]
fn torchvision_weights_set_every_resnet34_tensor_and_bad_ones_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let device = Device::flex();
    let mut trunk = Trunk::new(TrunkKind::Resnet34, &device);
    let loaded = weights::load(&mut trunk, &torchvision_file(dir.path(), &[], None)).unwrap();
    let layout = resnet34_layout();
    let parameters = layout
        .iter()
        .filter(|(n, _)| !n.ends_with("num_batches_tracked"))
        .count();
    assert_eq!(loaded.applied, parameters);
    assert!(loaded.classifier);
    // Spot-check values through burn's names: a downsample batch norm and a conv.
    let Trunk::Resnet34(net) = &trunk else {
        unreachable!()
    };
    let snapshot = burn::store::ModuleSnapshot::collect(net, None, None, false);
    let value = |burn_name: &str| -> Vec<f32> {
        let tensor = snapshot
            .iter()
            .find(|t| t.name == burn_name)
            .unwrap_or_else(|| panic!("{burn_name}"));
        burn::store::bridge::to_data(tensor)
            .unwrap()
            .try_into_vec()
            .unwrap()
    };
    let index = |torch_name: &str| layout.iter().position(|(n, _)| n == torch_name).unwrap() as f32;
    assert_eq!(
        value("layer2.0.downsample.bn.gamma")[3],
        index("layer2.0.downsample.1.weight") + 3e-4
    );
    assert_eq!(
        value("layer4.2.conv2.weight")[0],
        index("layer4.2.conv2.weight")
    );

    let missing = torchvision_file(dir.path(), &["layer3.1.bn2.running_var"], None);
    let error = weights::load(&mut Trunk::new(TrunkKind::Resnet34, &device), &missing).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("lacks 1 of the trunk's tensors: layer3.1.bn2.running_var"),
        "{error}"
    );

    let misshapen = torchvision_file(
        dir.path(),
        &[],
        Some(("layer1.0.conv1.weight", vec![64, 64, 1, 1])),
    );
    let error =
        weights::load(&mut Trunk::new(TrunkKind::Resnet34, &device), &misshapen).unwrap_err();
    assert!(
        error.to_string().contains("layer1.0.conv1.weight"),
        "{error}"
    );

    // A file without the ImageNet classifier still sets the whole trunk.
    let headless = torchvision_file(dir.path(), &["fc.weight", "fc.bias"], None);
    let loaded = weights::load(&mut Trunk::new(TrunkKind::Resnet34, &device), &headless).unwrap();
    assert!(!loaded.classifier);
}
