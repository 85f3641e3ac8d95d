//! The dataset's folders and files, shared by export and import so the two
//! cannot disagree: where a trial lives, what `labels.json` holds, and the
//! columns of the CSV files. `README.md` beside this file is the user's
//! description of the same layout, copied into every exported dataset.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use pwf_protocol::messages::{
    Action, ActionWindow, ArmState, MissingFeature, SampleFormat, Trial, TrialKind, JOINTS,
};
use serde::{Deserialize, Serialize};

/// The README written at the top of every exported dataset.
pub const README: &str = include_str!("README.md");

/// `format` of the labels this version writes.
pub const FORMAT: &str = "pwf-dataset/2";

/// The first format, which this version still reads: playing trials only,
/// with one `arm` where format 2 lists `arms`.
const FORMAT_1: &str = "pwf-dataset/1";

/// Each trial's index file.
pub const LABELS_FILE: &str = "labels.json";
/// The playing arm's state over a playing trial.
pub const ARM_FILE: &str = "arm_state.csv";
/// Which recorded audio chunks each WAV file is made of.
pub const CHUNKS_FILE: &str = "audio_chunks.csv";

/// One row of [`CHUNKS_FILE`]: the frames of a WAV file that one recorded
/// audio chunk holds, and its capture time. The header is these names.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChunkRow {
    /// The WAV file, relative to the trial's folder.
    pub file: String,
    /// The chunk's first frame, in the microphone's frame count.
    pub first_frame: u64,
    /// Frames it holds.
    pub frames: u64,
    /// Its capture time, ns.
    pub t_ns: i64,
}

/// The header of [`CHUNKS_FILE`]: [`ChunkRow`]'s fields.
const CHUNKS_COLUMNS: [&str; 4] = ["file", "first_frame", "frames", "t_ns"];

/// A writer of [`CHUNKS_FILE`]'s rows, its header written even when no row
/// follows (a trial without microphones), so that every reader finds one.
pub fn chunks_csv() -> Result<csv::Writer<Vec<u8>>> {
    let mut csv = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    csv.write_record(CHUNKS_COLUMNS)?;
    Ok(csv)
}

/// Reads the rows of a CSV file with a header; an error names the file
/// and the line.
pub fn read_rows<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let text = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    csv_reader(&text)
        .deserialize()
        .collect::<Result<_, _>>()
        .with_context(|| format!("reading {}", path.display()))
}

/// The one way pwf reads its CSV files: a header line, whitespace around
/// fields ignored, and rows of any length, which each reader checks (a
/// missing field fails deserialising; the arm's rows are counted) so that
/// the error says what was short.
fn csv_reader(text: &[u8]) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text)
}

/// The folder of one trial: `<food>[_boiled]/slice_<NN>/trial_<k>` for a
/// playing trial, `…/slice_<NN>/cut` for the cut that made the slice, with
/// spaces in food names as underscores.
pub fn trial_dir(root: &Path, trial: &Trial) -> PathBuf {
    let mut food = trial.food.replace(' ', "_");
    if trial.cooked {
        food.push_str("_boiled");
    }
    let slice = root
        .join(food)
        .join(format!("slice_{:02}", trial.slice_type));
    match trial.kind {
        TrialKind::Play => slice.join(format!("trial_{}", trial.trial)),
        TrialKind::Cut => slice.join("cut"),
    }
}

/// The state file of arm agent `agent` in a cutting trial's folder
/// (`knife_state.csv`, `tongs_state.csv`); a playing trial's arm has
/// [`ARM_FILE`].
pub fn tool_file(agent: &str) -> String {
    format!("{agent}_state.csv")
}

/// The file of frame `index` of a wrist camera `agent` in a cutting
/// trial's folder: `<agent>/<index>.jpg` (`.png` for frames not recorded
/// as JPEG).
pub fn wrist_frame_file(agent: &str, index: usize, jpeg: bool) -> String {
    let extension = if jpeg { "jpg" } else { "png" };
    format!("{agent}/{index:05}.{extension}")
}

/// The name of an overhead frame's file: `overhead_before.png`,
/// `depth_after.png`, and `_2`, `_3`, … after the first of a capture.
pub fn image_file(stream: &str, action: Action, index: usize) -> String {
    let kind = if stream == "depth" {
        "depth"
    } else {
        "overhead"
    };
    let when = if action == Action::CaptureAfter {
        "after"
    } else {
        "before"
    };
    match index {
        0 => format!("{kind}_{when}.png"),
        n => format!("{kind}_{when}_{}.png", n + 1),
    }
}

/// The WAV of microphone `mic` over `action`, relative to the trial folder.
pub fn wav_file(mic: &str, action: &str) -> String {
    format!("audio/{mic}_{action}.wav")
}

/// What `labels.json` holds: the trial's labels, its action windows, and
/// an index of its files with what is needed to turn them back into
/// samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Labels {
    /// [`FORMAT`].
    pub format: String,
    /// The trial and its human labels.
    pub trial: Trial,
    /// The rig the trial was recorded on.
    pub rig: String,
    /// The recordings it was exported from.
    pub source: Vec<String>,
    /// The conductor's action windows, capture time, in protocol order.
    pub actions: Vec<ActionWindow>,
    /// Capture time of the trial's end event, ns.
    pub end_ns: i64,
    /// What the recording lacked for this trial, with reasons.
    pub problems: Vec<MissingFeature>,
    /// The arms' state files: the playing arm's in a playing trial, the
    /// knife's and the tongs' in a cutting one.
    #[serde(default)]
    pub arms: Vec<ArmFile>,
    /// Format 1's single arm, moved into `arms` on reading.
    #[serde(default, skip_serializing)]
    arm: Option<ArmFile>,
    /// Each microphone's WAV files.
    pub microphones: Vec<MicFiles>,
    /// The camera frames: the overhead camera's captures, and in a cutting
    /// trial every frame of the wrist cameras.
    pub images: Vec<ImageFile>,
}

/// One arm's state over the trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmFile {
    /// The arm agent.
    pub agent: String,
    /// [`ARM_FILE`].
    pub file: String,
    /// Rows in the file.
    pub samples: usize,
}

/// One microphone's audio, a WAV file per action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MicFiles {
    /// The microphone agent.
    pub agent: String,
    /// Frames per second.
    pub sample_rate_hz: u32,
    /// Interleaved channels per frame.
    pub channels: u16,
    /// The recorded sample format, which the WAV files keep.
    pub format: SampleFormat,
    /// One per action the microphone heard.
    pub wavs: Vec<WavFile>,
}

/// One action's audio of one microphone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WavFile {
    /// The action.
    pub action: Action,
    /// The file, relative to the trial folder.
    pub file: String,
    /// The stream's index of the file's first frame.
    pub first_frame: u64,
    /// Frames in the file.
    pub frames: u64,
    /// Frames of the action the recording lacked (silence in the file, or
    /// past its ends).
    pub missing_frames: u64,
}

/// One camera frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageFile {
    /// The capture it belongs to.
    pub action: Action,
    /// The camera agent.
    pub agent: String,
    /// `color` or `depth` (16-bit grey, millimetres).
    pub stream: String,
    /// The file, relative to the trial folder: PNG, or for a wrist
    /// camera's JPEG frame the JPEG as recorded.
    pub file: String,
    /// Capture time, ns.
    pub t_ns: i64,
    /// The optical frame it was taken in.
    pub frame_id: String,
    /// How the camera encoded it (the overhead camera's `jpeg` frames are
    /// decoded into the PNG).
    pub recorded_as: String,
}

impl Labels {
    /// The labels of a trial, with its files still to be listed.
    pub fn new(
        trial: Trial,
        actions: Vec<ActionWindow>,
        end_ns: i64,
        problems: Vec<MissingFeature>,
    ) -> Self {
        Self {
            format: FORMAT.to_owned(),
            trial,
            rig: String::new(),
            source: Vec::new(),
            actions,
            end_ns,
            problems,
            arms: Vec::new(),
            arm: None,
            microphones: Vec::new(),
            images: Vec::new(),
        }
    }

    /// Reads and checks a trial's `labels.json`.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut labels: Labels = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a pwf labels file", path.display()))?;
        if labels.format != FORMAT && labels.format != FORMAT_1 {
            bail!(
                "{} is in format {:?}; this pwf reads {FORMAT:?} and {FORMAT_1:?}",
                path.display(),
                labels.format
            );
        }
        labels.arms.extend(labels.arm.take());
        Ok(labels)
    }
}

/// Columns of [`ARM_FILE`]: capture time, then every field of the arm
/// state with its unit.
pub fn arm_columns() -> Vec<String> {
    let mut columns = vec!["t_ns".to_owned()];
    for (name, count) in [
        ("joint_position_rad", JOINTS),
        ("joint_velocity_rad_s", JOINTS),
        ("joint_torque_nm", JOINTS),
    ] {
        columns.extend((0..count).map(|i| format!("{name}_{i}")));
    }
    columns.extend(["ee_x_m", "ee_y_m", "ee_z_m"].map(String::from));
    columns.extend(["ee_qx", "ee_qy", "ee_qz", "ee_qw"].map(String::from));
    columns.extend(
        [
            "force_x_n",
            "force_y_n",
            "force_z_n",
            "torque_x_nm",
            "torque_y_nm",
            "torque_z_nm",
        ]
        .map(String::from),
    );
    columns.extend(["gripper_width_m", "gripper_force_n"].map(String::from));
    columns
}

/// Values of one arm state in [`arm_columns`]' order, after the time.
fn arm_values(state: &ArmState) -> Vec<f64> {
    let mut values = Vec::with_capacity(3 * JOINTS + 15);
    values.extend(state.joint_position_rad);
    values.extend(state.joint_velocity_rad_s);
    values.extend(state.joint_torque_nm);
    values.extend(state.ee_position_m);
    values.extend(state.ee_orientation_xyzw);
    values.extend(state.wrench);
    values.extend([state.gripper_width_m, state.gripper_force_n]);
    values
}

/// [`ARM_FILE`]'s bytes: the header, then one row per state. Values are
/// written in their shortest exact form, so reading them back gives the
/// same bits.
pub fn arm_csv<'a>(states: impl IntoIterator<Item = (i64, &'a ArmState)>) -> Result<Vec<u8>> {
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record(arm_columns())?;
    for (t_ns, state) in states {
        let values = arm_values(state);
        csv.write_record(
            std::iter::once(t_ns.to_string()).chain(values.iter().map(f64::to_string)),
        )?;
    }
    Ok(csv.into_inner()?)
}

/// Reads [`ARM_FILE`]'s bytes back: each state with its capture time. An
/// error names the line.
pub fn read_arm_csv(text: &[u8]) -> Result<Vec<(i64, ArmState)>> {
    let mut reader = csv_reader(text);
    let header = reader.headers()?;
    if header.iter().ne(arm_columns().iter().map(String::as_str)) {
        bail!("the header is not the arm state's columns (t_ns, joint_position_rad_0, …)");
    }
    reader
        .records()
        .map(|record| {
            let record = record?;
            let line = record.position().map_or(0, |p| p.line());
            parse_arm_record(&record).with_context(|| format!("line {line}"))
        })
        .collect()
}

/// One row of [`ARM_FILE`].
fn parse_arm_record(record: &csv::StringRecord) -> Result<(i64, ArmState)> {
    let t_ns: i64 = record
        .get(0)
        .unwrap_or_default()
        .parse()
        .context("t_ns is not an integer")?;
    let values = record
        .iter()
        .skip(1)
        .map(str::parse::<f64>)
        .collect::<Result<Vec<_>, _>>()
        .context("a value is not a number")?;
    let expected = 3 * JOINTS + 15;
    if values.len() != expected {
        bail!("{} values where {expected} belong", values.len());
    }
    let take = |range: std::ops::Range<usize>| values[range].to_vec();
    let array = |range: std::ops::Range<usize>| -> [f64; JOINTS] {
        take(range).try_into().expect("the range has JOINTS values")
    };
    let j = JOINTS;
    Ok((
        t_ns,
        ArmState {
            joint_position_rad: array(0..j),
            joint_velocity_rad_s: array(j..2 * j),
            joint_torque_nm: array(2 * j..3 * j),
            ee_position_m: take(3 * j..3 * j + 3).try_into().expect("3 values"),
            ee_orientation_xyzw: take(3 * j + 3..3 * j + 7).try_into().expect("4 values"),
            wrench: take(3 * j + 7..3 * j + 13).try_into().expect("6 values"),
            gripper_width_m: values[3 * j + 13],
            gripper_force_n: values[3 * j + 14],
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arm_states_read_back_bit_for_bit_and_a_bad_row_names_its_line() {
        let state = ArmState {
            joint_position_rad: [0.1, -0.2, 1.0 / 3.0, 0.0, 1e-300, -7.5, 2.0],
            joint_velocity_rad_s: [0.0; JOINTS],
            joint_torque_nm: [f64::MIN_POSITIVE, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5],
            ee_position_m: [0.45, 0.0, 0.012_345_678_901_234_5],
            ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
            wrench: [0.0, 0.0, 10.000_000_000_000_002, 0.0, 0.0, 0.0],
            gripper_width_m: 0.0123,
            gripper_force_n: 60.0,
        };
        let t_ns = 1_700_000_000_123_456_789;
        let text = arm_csv([(t_ns, &state), (t_ns + 1, &state)]).unwrap();
        assert_eq!(
            read_arm_csv(&text).unwrap(),
            [(t_ns, state.clone()), (t_ns + 1, state)]
        );
        let header = arm_columns().join(",");
        let err = read_arm_csv(format!("{header}\n12,1,2\n").as_bytes()).unwrap_err();
        assert!(format!("{err:#}").contains("line 2"), "{err:#}");
        assert!(read_arm_csv(b"t_ns,x\n12,1\n").is_err());
        assert!(read_arm_csv(format!("{header}\nsoon,1\n").as_bytes()).is_err());
    }

    #[test]
    fn chunk_rows_read_back_with_commas_and_quotes_in_a_file_name() {
        let rows = vec![
            ChunkRow {
                file: "mic, \"left\"/push.wav".into(),
                first_frame: 480,
                frames: 960,
                t_ns: -5,
            },
            ChunkRow {
                file: "mic/drop.wav".into(),
                first_frame: 0,
                frames: 1,
                t_ns: 7,
            },
        ];
        let mut csv = chunks_csv().unwrap();
        rows.iter().for_each(|row| csv.serialize(row).unwrap());
        let dir = std::env::temp_dir().join(format!("pwf-chunks-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(CHUNKS_FILE);
        std::fs::write(&path, csv.into_inner().unwrap()).unwrap();
        assert_eq!(read_rows::<ChunkRow>(&path).unwrap(), rows);
        std::fs::write(&path, "file,first_frame,frames,t_ns\nmic/a.wav,x,1,2\n").unwrap();
        let err = format!("{:#}", read_rows::<ChunkRow>(&path).unwrap_err());
        assert!(err.contains("line: 2"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn trials_live_under_food_slice_and_trial() {
        let trial: Trial = serde_json::from_value(serde_json::json!({
            "id": "bell pepper-boiled/s03/t1", "food": "bell pepper", "cooked": true,
            "slice_type": 3, "trial": 1, "hardness": "soft", "juiciness": "juicy",
            "thickness_mm": 10.0, "angle_deg": 0.0, "in_hand": false
        }))
        .unwrap();
        assert_eq!(
            trial_dir(Path::new("d"), &trial),
            Path::new("d/bell_pepper_boiled/slice_03/trial_1")
        );
        assert_eq!(
            image_file("depth", Action::CaptureAfter, 0),
            "depth_after.png"
        );
        assert_eq!(
            image_file("color", Action::CaptureBefore, 1),
            "overhead_before_2.png"
        );
    }
}
