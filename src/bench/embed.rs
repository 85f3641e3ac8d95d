//! `pwf bench embed`: the live embedding's cost per overhead image —
//! JPEG decode, resize and normalisation, the folded trunk and five heads,
//! one image at a time as the analyzer sees them — against the same
//! pretrained network run by the independent NumPy implementation of the
//! tests (float64, so an upper bound; PyTorch cannot be installed here).

use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::prelude::*;
use pwf_agents::world::{catalog, render};
use pwf_embed::live::{HeadCard, LiveModels};
use pwf_embed::mlp::Mlp;
use pwf_embed::net::head_shape;
use pwf_embed::trunk::{Trunk, TrunkKind};
use pwf_embed::{preprocess, weights};

use super::{percentile, BenchArgs};

/// Images timed per input size.
const IMAGES: usize = 30;

/// Rendered, JPEG-encoded overhead frames of different foods, as the
/// camera publishes them.
fn frames() -> Result<Vec<Vec<u8>>> {
    catalog::raw_foods()
        .iter()
        .cycle()
        .take(IMAGES)
        .enumerate()
        .map(|(i, food)| {
            let trial = catalog::trial(food, 1 + (i % 10) as u8, 0);
            let (color, _) = render::overhead(0, &trial, false, 640, 480);
            let mut jpeg = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85)
                .encode_image(&color)?;
            Ok(jpeg)
        })
        .collect()
}

/// Seconds per image of the NumPy forward pass at `size`: the time for five
/// images less the time for one, over four (weight loading cancels out).
fn numpy_seconds_per_image(python: &str, input: &[f32], size: usize) -> Result<f64> {
    let dir = std::env::temp_dir().join(format!("pwf-bench-embed-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let run = |count: usize| -> Result<f64> {
        let path = dir.join(format!("input-{count}.npy"));
        crate::npy::write(
            &path,
            &[count as u64, 3, size as u64, size as u64],
            std::iter::repeat_n(input, count).flatten().copied(),
        )?;
        let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("python/tests/efficientnet_reference.py");
        let start = Instant::now();
        let status = Command::new(python)
            .arg(&script)
            .arg(&path)
            .arg(dir.join("f.npy"))
            .arg(dir.join("l.npy"))
            .status()
            .with_context(|| format!("running {python}"))?;
        if !status.success() {
            bail!("{} failed", script.display());
        }
        Ok(start.elapsed().as_secs_f64())
    };
    let timed = run(1).and_then(|one| Ok((run(5)? - one) / 4.0));
    let _ = std::fs::remove_dir_all(&dir);
    timed
}

/// Five heads (untrained: the time is the same) over the loaded trunk,
/// as `pwf eval` writes them, at `size`.
fn live_models(trunk: &Trunk, size: u32) -> LiveModels {
    let kind = trunk.kind();
    let heads = ["a_play", "p", "a_play_p", "f", "s"]
        .iter()
        .enumerate()
        .map(|(seed, key)| {
            let card = HeadCard {
                metric: (*key).into(),
                key: (*key).into(),
                shape: head_shape(kind),
            };
            (
                card,
                Mlp::seeded(head_shape(kind), seed as u64, &Device::flex()),
            )
        })
        .collect();
    LiveModels::new(
        trunk.clone(),
        size,
        "pwf bench embed".into(),
        heads,
        Vec::new(),
    )
}

/// Runs `pwf bench embed`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let python = args.python();
    let kind = TrunkKind::EfficientnetLite0;
    let device = Device::flex();
    let mut trunk = Trunk::new(kind, &device);
    weights::load(
        &mut trunk,
        &weights::packaged_efficientnet_lite0(python.as_ref())?,
    )?;
    let frames = frames()?;
    println!(
        "pwf bench embed — {kind}, the live analyzer's models (folded trunk + 5 embedding heads), \
         one 640×480 JPEG overhead frame at a time (decode, resize, normalise, forward), \
         {IMAGES} frames after 3 warm-up, {} threads",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!();
    println!("| input | pwf p50 | pwf p99 | NumPy reference (float64) | speed-up | target |");
    println!("|---|---|---|---|---|---|");
    for size in [224u32, 160] {
        let models = live_models(&trunk, size);
        let embed = |jpeg: &[u8]| -> Result<Vec<Vec<f32>>> {
            Ok(models.embed(&image::load_from_memory(jpeg)?.to_rgb8()))
        };
        for jpeg in frames.iter().take(3) {
            embed(jpeg)?;
        }
        let mut times: Vec<f64> = frames
            .iter()
            .map(|jpeg| {
                let start = Instant::now();
                embed(jpeg)?;
                Ok(start.elapsed().as_secs_f64() * 1e3)
            })
            .collect::<Result<_>>()?;
        times.sort_by(f64::total_cmp);
        let image = image::load_from_memory(&frames[0])?.to_rgb8();
        let input: Vec<f32> = preprocess::batch(&[&image], size, kind, &device)
            .into_data()
            .try_into_vec()
            .expect("floats");
        let numpy_ms = numpy_seconds_per_image(&python, &input, size as usize)? * 1e3;
        let p50 = percentile(&times, 0.5);
        println!(
            "| {size}×{size} | {p50:.1} ms | {:.1} ms | {numpy_ms:.0} ms | {:.1}× | ≤ 50 ms |",
            percentile(&times, 0.99),
            numpy_ms / p50
        );
    }
    Ok(())
}
