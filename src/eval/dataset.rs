//! The evaluation's samples, read from recordings: each trial's labels and
//! features (the analyzer's offline pipeline, as `pwf features` computes
//! them) and the overhead colour image taken before the play.
//!
//! The image of a trial is the overhead camera's frame captured within the
//! trial's `capture_before` action, bracketed by the conductor's events.
//! Trials that lack the image, `P` or `A_play` are left out and counted, each
//! with its reason. `A_cut` is there when the recordings cut the slices
//! (`pwf rig up --cutting`); cutting trials themselves are not samples.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use image::RgbImage;
use pwf_analyzer::captures::CaptureWindows;
use pwf_analyzer::embedding::decode_color;
use pwf_analyzer::features::FeatureConfig;
use pwf_analyzer::offline::Offline;
use pwf_analyzer::sources::Sources;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::{Image, Trial, TrialFeatures, TrialKind};
use rayon::prelude::*;

/// One trial the evaluation can use.
pub struct Sample {
    /// Labels and features; `P` and `A_play` are complete.
    pub features: TrialFeatures,
    /// The overhead colour image before the play.
    pub image: RgbImage,
}

impl Sample {
    /// `[z_f, Δz, w_g]`, m.
    pub fn proprio(&self) -> [f64; 3] {
        let f = &self.features;
        [f.z_f_m, f.delta_z_m, f.w_g_m].map(|v| v.expect("complete samples have P"))
    }

    /// The summarised MFCCs.
    pub fn a_play(&self) -> &[f64] {
        self.features
            .a_play
            .as_deref()
            .expect("complete samples have A_play")
    }

    /// The summarised MFCCs of the cut that made the slice, when it was cut
    /// in the recordings.
    pub fn a_cut(&self) -> Option<&[f64]> {
        self.features.a_cut.as_deref()
    }

    /// The food item: `apple`, or `apple (boiled)`.
    pub fn food_item(&self) -> String {
        let t = &self.features.trial;
        match t.cooked {
            true => format!("{} (boiled)", t.food),
            false => t.food.clone(),
        }
    }
}

/// What [`load`] found.
pub struct Dataset {
    /// The usable trials, in the recordings' order.
    pub samples: Vec<Sample>,
    /// Trial id and why it was left out.
    pub dropped: Vec<(String, String)>,
    /// The recordings' simulated-world seeds, one per recording (a split
    /// recording's files are one): `None` for a real rig's, or for one
    /// recorded before `pwf rig up` kept the seed.
    pub world_seeds: Vec<Option<u64>>,
}

/// Each recording's world seed, from its files' `pwf.run` metadata: the
/// splits of one recording repeat the same record (rig and start time), so
/// they count once.
fn world_seeds(files: &[PathBuf]) -> Result<Vec<Option<u64>>> {
    let mut runs = std::collections::BTreeMap::new();
    for file in files {
        let run = pwf_recorder::read::run_metadata(file)?.unwrap_or_default();
        let seed = match run.get("world_seed") {
            Some(seed) => Some(seed.parse::<u64>().with_context(|| {
                format!(
                    "{}: world_seed {seed:?} is not an unsigned integer",
                    file.display()
                )
            })?),
            None => None,
        };
        // A file without pwf.run is a recording of its own.
        let key = match (run.get("rig"), run.get("started_ns")) {
            (Some(rig), Some(started)) => format!("{rig} started {started}"),
            _ => file.display().to_string(),
        };
        runs.insert(key, seed);
    }
    Ok(runs.into_values().collect())
}

/// The recordings behind `paths`: a file as it is, a directory's `.mcap`
/// files in name order (the order a split recording's parts continue).
pub fn recordings(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let mut inside: Vec<PathBuf> = std::fs::read_dir(path)
                .with_context(|| format!("reading {}", path.display()))?
                .filter_map(|entry| entry.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            inside.sort();
            if inside.is_empty() {
                bail!("{} holds no .mcap recordings", path.display());
            }
            files.extend(inside);
        } else {
            files.push(path.clone());
        }
    }
    Ok(files)
}

/// The overhead frames and the `capture_before` windows of a recording.
#[derive(Default)]
struct Captures {
    /// Capture time and frame.
    frames: Vec<(i64, Image)>,
    windows: CaptureWindows,
}

impl Captures {
    fn message(&mut self, topic: &str, camera_topic_suffix: &str, schema: &str, data: &[u8]) {
        let is_camera = topic.ends_with(camera_topic_suffix);
        if !is_camera && !topic.ends_with("/events") {
            return;
        }
        match AnySample::decode(schema, data) {
            Ok(AnySample::Image(sample)) if is_camera => {
                self.frames.push((sample.t_ns, sample.body))
            }
            Ok(AnySample::Event(sample)) => {
                self.windows.event(sample.t_ns, &sample.body);
            }
            // Malformed samples are the offline pipeline's to count.
            _ => {}
        }
    }

    /// The frame captured within `trial_id`'s window.
    fn frame_of(&self, trial_id: &str) -> Result<&Image, String> {
        let (start, end) = self.windows.window(trial_id)?;
        self.frames
            .iter()
            .find(|(t, _)| (start..=end).contains(t))
            .map(|(_, image)| image)
            .ok_or_else(|| "no overhead frame within capture_before".into())
    }
}

/// Reads every trial of `files` (see [`recordings`]); `camera` names the
/// overhead camera agent.
pub fn load(files: &[PathBuf], sources: &Sources, camera: &str) -> Result<Dataset> {
    let camera_suffix = format!("/{camera}/color");
    let mut offline = Offline::new(sources.clone(), FeatureConfig::default());
    let mut captures = Captures::default();
    crate::progress::read_recordings("reading", files, |m, first| {
        if first {
            offline.begin_file(i64::try_from(m.publish_time_ns).unwrap_or(i64::MAX));
        }
        offline.message(&m.topic, &m.publisher, &m.schema, &m.data);
        captures.message(&m.topic, &camera_suffix, &m.schema, &m.data);
    })?;
    let files = pwf_recorder::read::with_splits(files);
    let features = offline.finish();
    if features.is_empty() {
        bail!(
            "no trials in {}: a recording needs the conductor's events on pwf/<rig>/events",
            list(&files)
        );
    }
    let mut dataset = Dataset {
        samples: Vec::new(),
        dropped: Vec::new(),
        world_seeds: world_seeds(&files)?,
    };
    // A cutting trial is not a sample: its A_cut is its slice's playing
    // trials' too.
    for f in features
        .into_iter()
        .filter(|f| f.trial.kind == TrialKind::Play)
    {
        let id = f.trial.id.clone();
        let incomplete =
            f.z_f_m.is_none() || f.delta_z_m.is_none() || f.w_g_m.is_none() || f.a_play.is_none();
        let image = if incomplete {
            let reasons: Vec<String> = f
                .missing
                .iter()
                .map(|m| format!("{}: {}", m.feature, m.reason))
                .collect();
            Err(format!("incomplete features ({})", reasons.join("; ")))
        } else {
            captures
                .frame_of(&id)
                .and_then(|frame| decode_color(frame).map_err(|e| format!("overhead frame: {e}")))
        };
        match image {
            Ok(image) => dataset.samples.push(Sample { features: f, image }),
            Err(reason) => dataset.dropped.push((id, reason)),
        }
    }
    Ok(dataset)
}

/// The trials of the simulated world of `seed`, computed as the rig would
/// compute them but with no fabric ([`crate::calibration`]): each trial's
/// features through the analyzer's extractor and its overhead capture, on
/// every core. A full set is a few minutes instead of a recording's half
/// hour, which is what tuning the world needs; the reported tables stay
/// those of recordings, whose agents add their clocks and transport.
pub fn simulated(seed: u64, trials: &[Trial]) -> Dataset {
    let features = crate::calibration::simulate_all(seed, trials);
    let samples = features
        .into_par_iter()
        .map(|features| {
            let image = crate::calibration::overhead_image(seed, &features.trial);
            Sample { features, image }
        })
        .collect();
    Dataset {
        samples,
        dropped: Vec::new(),
        world_seeds: vec![Some(seed)],
    }
}

fn list(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
