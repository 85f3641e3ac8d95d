//! `pwf features FILE.mcap... --out DIR`: the paper's per-trial features
//! from recordings, in files pandas and numpy read directly. Row `i` of
//! every matrix is row `i` of `trials.csv`.
//!
//! - `trials.csv`: one row per trial: id, kind (`play`, or `cut` for a
//!   cutting trial) and the cutting trial of its slice, labels, `P`
//!   (`z_f_m`, `delta_z_m`, `w_g_m`, empty when missing), whether `A_play`
//!   and `A_cut` are complete, and the missing features with their reasons;
//! - `a_play.npy`: float64, trials × features, NaN rows where incomplete
//!   (and for cutting trials); `a_play_columns.txt` names the columns (see
//!   [`pwf_analyzer::audio_features`] for the layout);
//! - `a_play_pca.json`: the PCA fitted on the complete playing rows, which
//!   `pwf agent analyzer --pca` (and `pwf rig up --pca`) load;
//! - `a_play_pca.npy`: float64, trials × components, the rows projected;
//! - when the recordings have cutting trials, the same four files of
//!   `A_cut` (`a_cut.npy`, …, its PCA fitted on the cutting trials, which
//!   `--cut-pca` loads): a cutting trial's row is its cut, and each playing
//!   trial's row is its slice's cut again.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use pwf_analyzer::audio_features;
use pwf_analyzer::features::FeatureConfig;
use pwf_analyzer::offline::{Offline, Prepared};
use pwf_analyzer::pca::Pca;
use pwf_analyzer::sources::SourceArgs;
use pwf_analyzer::trial::{CUT_FEATURE_ACTIONS, FEATURE_ACTIONS};
use pwf_protocol::messages::{TrialFeatures, TrialKind};

/// Options of `pwf features`.
#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// Recordings, in order (a split recording's files continue each other;
    /// its first file brings the rest).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub sources: SourceArgs,
    /// Principal components of `A_play` to keep (at most the number of
    /// complete trials and of features).
    #[arg(long, default_value_t = 10)]
    pub pca_components: usize,
}

/// One row of `trials.csv`, its columns in the order named. Missing
/// values serialise as empty fields, which pandas reads as NaN.
#[derive(serde::Serialize)]
struct TrialRow<'a> {
    trial_id: &'a str,
    kind: &'static str,
    cut_trial: &'a str,
    food: &'a str,
    cooked: bool,
    slice_type: u8,
    trial: u32,
    hardness: &'static str,
    juiciness: &'static str,
    thickness_mm: f64,
    angle_deg: f64,
    in_hand: bool,
    z_f_m: Option<f64>,
    delta_z_m: Option<f64>,
    w_g_m: Option<f64>,
    a_play_complete: bool,
    a_cut_complete: bool,
    missing: String,
}

/// `trials.csv`, quoted by the `csv` crate wherever a label holds a comma,
/// a quote or a line break.
fn trials_csv(features: &[TrialFeatures]) -> Result<Vec<u8>> {
    let mut csv = csv::Writer::from_writer(Vec::new());
    for f in features {
        let t = &f.trial;
        let missing: Vec<String> = f
            .missing
            .iter()
            .map(|m| format!("{}: {}", m.feature, m.reason))
            .collect();
        csv.serialize(TrialRow {
            trial_id: &t.id,
            kind: kind_name(t.kind),
            cut_trial: t.cut_trial.as_deref().unwrap_or_default(),
            food: &t.food,
            cooked: t.cooked,
            slice_type: t.slice_type,
            trial: t.trial,
            hardness: t.hardness.label(),
            juiciness: t.juiciness.label(),
            thickness_mm: t.thickness_mm,
            angle_deg: t.angle_deg,
            in_hand: t.in_hand,
            z_f_m: f.z_f_m,
            delta_z_m: f.delta_z_m,
            w_g_m: f.w_g_m,
            a_play_complete: f.a_play.is_some(),
            a_cut_complete: f.a_cut.is_some(),
            missing: missing.join("; "),
        })?;
    }
    Ok(csv.into_inner()?)
}

/// `rows` as one row-major matrix of `width` columns, NaN rows where a
/// trial has none.
fn matrix(rows: &[Option<Vec<f64>>], width: usize) -> Vec<f64> {
    rows.iter()
        .flat_map(|row| match row {
            Some(values) => values.clone(),
            None => vec![f64::NAN; width],
        })
        .collect()
}

/// An audio feature's vector in a trial's features, and its projection.
type FeatureParts = fn(&mut TrialFeatures) -> (&Option<Vec<f64>>, &mut Option<Vec<f64>>);

/// One audio feature of the trials: its name (`a_play`, `a_cut`), its
/// columns, and which trials its PCA is fitted on.
struct AudioFeature {
    name: &'static str,
    columns: Vec<String>,
    /// The paper's name, for what is printed.
    title: &'static str,
    /// The field and its projection.
    parts: FeatureParts,
    /// The trials whose vectors the PCA is fitted on: each cut once (its
    /// cutting trial), not again for every playing trial of the slice.
    fitted_on: TrialKind,
}

fn a_play_parts(f: &mut TrialFeatures) -> (&Option<Vec<f64>>, &mut Option<Vec<f64>>) {
    (&f.a_play, &mut f.a_play_pca)
}

fn a_cut_parts(f: &mut TrialFeatures) -> (&Option<Vec<f64>>, &mut Option<Vec<f64>>) {
    (&f.a_cut, &mut f.a_cut_pca)
}

impl AudioFeature {
    /// Fits the PCA, projects every trial that has the feature, and writes
    /// the matrix, its columns, the model and the projection into `out`.
    fn write(&self, out: &Path, features: &mut [TrialFeatures], components: usize) -> Result<()> {
        let fit_rows: Vec<Vec<f64>> = features
            .iter_mut()
            .filter(|f| f.trial.kind == self.fitted_on)
            .filter_map(|f| (self.parts)(f).0.clone())
            .collect();
        let (name, width) = (self.name, self.columns.len());
        write(
            out,
            &format!("{name}_columns.txt"),
            self.columns.join("\n") + "\n",
        )?;
        let rows: Vec<Option<Vec<f64>>> = features
            .iter_mut()
            .map(|f| (self.parts)(f).0.clone())
            .collect();
        crate::npy::write(
            &out.join(format!("{name}.npy")),
            &[rows.len() as u64, width as u64],
            matrix(&rows, width),
        )?;
        println!(
            "{} of {} trials with complete {} → {name}.npy ({} × {width})",
            rows.iter().flatten().count(),
            rows.len(),
            self.title,
            rows.len()
        );
        if fit_rows.len() < 2 {
            println!(
                "PCA of {} not fitted: it needs at least 2 {} trials with it complete",
                self.title,
                kind_name(self.fitted_on)
            );
            return Ok(());
        }
        let pca = Pca::fit(&fit_rows, components.min(fit_rows.len()).min(width))?;
        let mut projected = Vec::with_capacity(features.len());
        for f in features.iter_mut() {
            let (vector, projection) = (self.parts)(f);
            *projection = vector.as_ref().map(|v| pca.transform(v)).transpose()?;
            projected.push(projection.clone());
        }
        let k = pca.components.len();
        pca.save(&out.join(format!("{name}_pca.json")))?;
        crate::npy::write(
            &out.join(format!("{name}_pca.npy")),
            &[features.len() as u64, k as u64],
            matrix(&projected, k),
        )?;
        let ratios: Vec<String> = pca
            .explained_variance_ratio
            .iter()
            .map(|r| format!("{r:.3}"))
            .collect();
        println!(
            "PCA of {}: {k} components fitted on {} {} trials, explained variance ratio {} → {name}_pca.json, {name}_pca.npy",
            self.title,
            fit_rows.len(),
            kind_name(self.fitted_on),
            ratios.join(" ")
        );
        Ok(())
    }
}

/// A trial kind as `trials.csv` spells it.
fn kind_name(kind: TrialKind) -> &'static str {
    match kind {
        TrialKind::Play => "play",
        TrialKind::Cut => "cut",
    }
}

/// Runs `pwf features`.
pub fn run(args: &FeaturesArgs) -> Result<()> {
    let sources = args.sources.sources()?;
    let mut offline = Offline::new(sources.clone(), FeatureConfig::default());
    // Decoded on every core; fed to the trials in file order.
    crate::progress::map_recordings(
        "reading",
        &args.files,
        |m| {
            let begins = m.first_in_file.then_some(m.publish_time_ns);
            let prepared = Prepared::new(&sources, &m.channel.topic, &m.channel.schema, m.data);
            (begins.is_some() || prepared.is_some())
                .then(|| (Arc::clone(m.channel), begins, prepared))
        },
        |(channel, begins, prepared)| {
            if let Some(first_ns) = begins {
                offline.begin_file(i64::try_from(first_ns).unwrap_or(i64::MAX));
            }
            if let Some(prepared) = prepared {
                offline.prepared(&channel.topic, &channel.publisher, prepared);
            }
        },
    )?;
    if let (n @ 1.., Some(first)) = offline.refused() {
        eprintln!("warning: {n} source messages could not be used; the first: {first}");
    }
    let mut features = offline.finish();
    if features.is_empty() {
        bail!(
            "no trials in {}: a recording needs the conductor's events on pwf/<rig>/events",
            args.files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let n_mfcc = features[0].n_mfcc as usize;
    let mut audio = vec![AudioFeature {
        name: "a_play",
        title: "A_play",
        columns: audio_features::column_names(&sources.mics, &FEATURE_ACTIONS, n_mfcc),
        parts: a_play_parts,
        fitted_on: TrialKind::Play,
    }];
    if features.iter().any(|f| f.trial.kind == TrialKind::Cut) {
        audio.push(AudioFeature {
            name: "a_cut",
            title: "A_cut",
            columns: audio_features::column_names(&sources.cut_mics, &CUT_FEATURE_ACTIONS, n_mfcc),
            parts: a_cut_parts,
            fitted_on: TrialKind::Cut,
        });
    }
    for feature in &audio {
        feature.write(&args.out, &mut features, args.pca_components)?;
    }
    write(&args.out, "trials.csv", trials_csv(&features)?)?;
    println!(
        "{} trials → {}: trials.csv",
        features.len(),
        args.out.display()
    );
    Ok(())
}

fn write(dir: &Path, name: &str, text: impl AsRef<[u8]>) -> Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pwf_protocol::messages::{Hardness, Juiciness, MissingFeature, Trial};

    #[test]
    fn labels_with_commas_quotes_and_line_breaks_read_back_whole() {
        let food = "pepper, \"red\"\nhot";
        let trial = Trial {
            id: format!("{food}/s01/t0"),
            kind: TrialKind::Play,
            cut_trial: None,
            food: food.to_owned(),
            cooked: false,
            slice_type: 1,
            trial: 0,
            hardness: Hardness::Medium,
            juiciness: Juiciness::Juicy,
            thickness_mm: 10.5,
            angle_deg: 0.0,
            in_hand: false,
        };
        let mut features = TrialFeatures::of_trial(trial, Vec::new(), 13);
        features.z_f_m = Some(0.0125);
        features.missing = vec![MissingFeature {
            feature: "w_g".into(),
            reason: "no grasp, \"dropped\"".into(),
        }];
        let text = trials_csv(&[features]).unwrap();
        let mut reader = csv::Reader::from_reader(&text[..]);
        let header = reader.headers().unwrap().clone();
        let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 1, "{}", String::from_utf8_lossy(&text));
        let field = |name: &str| &rows[0][header.iter().position(|h| h == name).unwrap()];
        assert_eq!(field("food"), food);
        assert_eq!(field("trial_id"), format!("{food}/s01/t0"));
        assert_eq!(field("missing"), "w_g: no grasp, \"dropped\"");
        assert_eq!(field("z_f_m").parse::<f64>().unwrap(), 0.0125);
        assert_eq!(field("delta_z_m"), "", "a missing value is an empty field");
        assert_eq!(field("hardness"), "medium");
        assert_eq!(header.len(), 18);
    }
}
