//! `pwf features FILE.mcap... --out DIR`: the paper's per-trial features
//! from recordings, in files pandas and numpy read directly.
//!
//! - `trials.csv`: one row per trial: id, labels, `P` (`z_f_m`,
//!   `delta_z_m`, `w_g_m`, empty when missing), whether `A_play` is
//!   complete, and the missing features with their reasons;
//! - `a_play.npy`: float64, trials × features, NaN rows where incomplete;
//!   `a_play_columns.txt` names the columns (see
//!   [`pwf_analyzer::play_audio`] for the layout);
//! - `a_play_pca.json`: the PCA fitted on the complete rows, which
//!   `pwf agent analyzer --pca` (and `pwf rig up --pca`) load;
//! - `a_play_pca.npy`: float64, trials × components, the rows projected.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use pwf_analyzer::features::FeatureConfig;
use pwf_analyzer::offline::Offline;
use pwf_analyzer::pca::Pca;
use pwf_analyzer::play_audio;
use pwf_analyzer::sources::SourceArgs;
use pwf_protocol::messages::TrialFeatures;

/// Options of `pwf features`.
#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// Recordings, in order (a split recording's files continue each other).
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

/// A CSV field, quoted when it must be.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

/// A value for the CSV: shortest round-trip text, empty when missing.
fn csv_number(value: Option<f64>) -> String {
    value.map_or(String::new(), |v| v.to_string())
}

fn trials_csv(features: &[TrialFeatures]) -> String {
    let mut csv = String::from(
        "trial_id,food,cooked,slice_type,trial,hardness,juiciness,thickness_mm,angle_deg,in_hand,\
         z_f_m,delta_z_m,w_g_m,a_play_complete,missing\n",
    );
    for f in features {
        let t = &f.trial;
        let missing: Vec<String> = f
            .missing
            .iter()
            .map(|m| format!("{}: {}", m.feature, m.reason))
            .collect();
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&t.id),
            csv_field(&t.food),
            t.cooked,
            t.slice_type,
            t.trial,
            t.hardness.label(),
            t.juiciness.label(),
            t.thickness_mm,
            t.angle_deg,
            t.in_hand,
            csv_number(f.z_f_m),
            csv_number(f.delta_z_m),
            csv_number(f.w_g_m),
            f.a_play.is_some(),
            csv_field(&missing.join("; "))
        );
    }
    csv
}

/// Rows of `A_play`, NaN where a trial's is incomplete.
fn matrix(
    features: &[TrialFeatures],
    width: usize,
    row: impl Fn(&TrialFeatures) -> Option<&Vec<f64>>,
) -> Vec<f64> {
    features
        .iter()
        .flat_map(|f| match row(f) {
            Some(values) => values.clone(),
            None => vec![f64::NAN; width],
        })
        .collect()
}

/// Runs `pwf features`.
pub fn run(args: &FeaturesArgs) -> Result<()> {
    let sources = args.sources.sources()?;
    let mut offline = Offline::new(sources.clone(), FeatureConfig::default());
    for file in &args.files {
        let mut first = true;
        pwf_recorder::read::for_each_message(file, |m| {
            if std::mem::take(&mut first) {
                offline.begin_file(i64::try_from(m.publish_time_ns).unwrap_or(i64::MAX));
            }
            offline.message(&m.topic, &m.schema, &m.data);
        })?;
    }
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
    let columns = play_audio::column_names(&sources.mics, n_mfcc);
    let complete: Vec<Vec<f64>> = features.iter().filter_map(|f| f.a_play.clone()).collect();
    let pca = if complete.len() >= 2 {
        let k = args.pca_components.min(complete.len()).min(columns.len());
        let pca = Pca::fit(&complete, k)?;
        for f in &mut features {
            f.a_play_pca = f.a_play.as_ref().map(|v| pca.transform(v)).transpose()?;
        }
        Some(pca)
    } else {
        None
    };
    write(&args.out, "trials.csv", trials_csv(&features))?;
    write(&args.out, "a_play_columns.txt", columns.join("\n") + "\n")?;
    crate::npy::write(
        &args.out.join("a_play.npy"),
        &[features.len() as u64, columns.len() as u64],
        matrix(&features, columns.len(), |f| f.a_play.as_ref()),
    )?;
    println!(
        "{} trials ({} with complete A_play) → {}: trials.csv, a_play.npy ({} × {})",
        features.len(),
        complete.len(),
        args.out.display(),
        features.len(),
        columns.len()
    );
    match pca {
        Some(pca) => {
            let k = pca.components.len();
            pca.save(&args.out.join("a_play_pca.json"))?;
            crate::npy::write(
                &args.out.join("a_play_pca.npy"),
                &[features.len() as u64, k as u64],
                matrix(&features, k, |f| f.a_play_pca.as_ref()),
            )?;
            let ratios: Vec<String> = pca
                .explained_variance_ratio
                .iter()
                .map(|r| format!("{:.3}", r))
                .collect();
            println!(
                "PCA of A_play: {k} components, explained variance ratio {} → a_play_pca.json, a_play_pca.npy",
                ratios.join(" ")
            );
        }
        None => {
            println!("PCA of A_play not fitted: it needs at least 2 trials with complete A_play")
        }
    }
    Ok(())
}

fn write(dir: &Path, name: &str, text: String) -> Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}
