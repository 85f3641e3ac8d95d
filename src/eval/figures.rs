//! Figure 7: samples in the space of their top three principal components,
//! drawn as the three pairwise planes, coloured by food; boiled items are
//! drawn as crosses, raw ones as dots.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;

use super::dataset::Sample;

/// Distinct colours for up to a few dozen foods: hues around the circle,
/// alternating in lightness.
fn palette(i: usize, n: usize) -> HSLColor {
    let lightness = if i.is_multiple_of(2) { 0.42 } else { 0.6 };
    HSLColor(i as f64 / n.max(1) as f64, 0.75, lightness)
}

/// Draws `points` (at least 3 columns) of `samples` into a PNG at `path`.
pub fn pca_scatter(
    path: &Path,
    title: &str,
    points: &[Vec<f64>],
    samples: &[&Sample],
) -> Result<()> {
    let error = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    let foods: Vec<String> = {
        let set: std::collections::BTreeSet<String> = samples
            .iter()
            .map(|s| s.features.trial.food.clone())
            .collect();
        set.into_iter().collect()
    };
    let colour: BTreeMap<&str, HSLColor> = foods
        .iter()
        .enumerate()
        .map(|(i, f)| (f.as_str(), palette(i, foods.len())))
        .collect();
    let root = BitMapBackend::new(path, (1800, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| error(&e))?;
    let (plots, legend) = root.split_horizontally(1500);
    let titled = plots
        .titled(title, ("sans-serif", 26))
        .map_err(|e| error(&e))?;
    let panels = titled.split_evenly((1, 3));
    let dims = points.first().map_or(0, Vec::len).min(3);
    let pairs = [(0, 1), (0, 2), (1, 2)];
    for (panel, &(x, y)) in panels.iter().zip(&pairs) {
        if x >= dims || y >= dims {
            continue;
        }
        let range = |c: usize| {
            let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                (lo.min(p[c]), hi.max(p[c]))
            });
            let pad = (hi - lo).max(1e-9) * 0.05;
            lo - pad..hi + pad
        };
        let mut chart = ChartBuilder::on(panel)
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(range(x), range(y))
            .map_err(|e| error(&e))?;
        chart
            .configure_mesh()
            .x_desc(format!("PC{}", x + 1))
            .y_desc(format!("PC{}", y + 1))
            .light_line_style(WHITE)
            .draw()
            .map_err(|e| error(&e))?;
        for (point, sample) in points.iter().zip(samples) {
            let c = colour[sample.features.trial.food.as_str()];
            let at = (point[x], point[y]);
            if sample.features.trial.cooked {
                chart
                    .draw_series(std::iter::once(Cross::new(at, 4, c.stroke_width(2))))
                    .map_err(|e| error(&e))?;
            } else {
                chart
                    .draw_series(std::iter::once(Circle::new(at, 3, c.filled())))
                    .map_err(|e| error(&e))?;
            }
        }
    }
    let style = ("sans-serif", 15).into_font();
    for (i, food) in foods.iter().enumerate() {
        let y = 40 + i as i32 * 22;
        legend
            .draw(&Circle::new((20, y), 5, colour[food.as_str()].filled()))
            .map_err(|e| error(&e))?;
        legend
            .draw(&Text::new(food.clone(), (34, y - 8), style.clone()))
            .map_err(|e| error(&e))?;
    }
    let y = 40 + foods.len() as i32 * 22 + 14;
    legend
        .draw(&Circle::new((20, y), 4, BLACK.filled()))
        .map_err(|e| error(&e))?;
    legend
        .draw(&Text::new("raw", (34, y - 8), style.clone()))
        .map_err(|e| error(&e))?;
    legend
        .draw(&Cross::new((20, y + 22), 4, BLACK.stroke_width(2)))
        .map_err(|e| error(&e))?;
    legend
        .draw(&Text::new("boiled", (34, y + 14), style))
        .map_err(|e| error(&e))?;
    root.present().map_err(|e| error(&e))
}
