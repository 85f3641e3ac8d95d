//! `pwf import DIR --out FILE.mcap`: a dataset in the paper's layout, as
//! `pwf export` writes it, back into a recording.
//!
//! Every trial folder under DIR becomes its samples again on the keys of
//! the rig it was recorded on: the conductor's events, the arms' states
//! (the playing arm's, or a cut's knife and tongs), each microphone's
//! chunks as recorded (from `audio_chunks.csv` and the WAV files) and the
//! camera frames (overhead, and a cut's wrist cameras), written as the
//! recorder writes them, with their Foxglove views. Trials go in order of capture time.
//! Sequence numbers count the dataset's samples per stream, so the file
//! shows nothing missed; log times are the capture times, as there was no
//! receive.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::keys::RigName;
use pwf_protocol::messages::{
    Action, AudioChunk, Event, EventKind, Image, ImageEncoding, Message, SampleFormat,
};
use pwf_protocol::Sample;
use pwf_recorder::sink::{ChunkCompression, McapSink, Prepared, SinkOptions};
use pwf_recorder::stats::Stats;

use super::layout::{self, Labels, MicFiles};
use crate::progress::{Progress, Unit};

/// Options of `pwf import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// The dataset folder.
    pub dir: PathBuf,
    /// The recording to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Leave out the Foxglove views (images, audio, arm and events again in
    /// Foxglove's schemas).
    #[arg(long)]
    pub no_foxglove: bool,
}

/// Every `labels.json` under `dir`.
fn find_labels(dir: &Path, found: &mut Vec<PathBuf>) -> Result<()> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    for entry in entries {
        let path = entry?.path();
        if path.is_dir() {
            find_labels(&path, found)?;
        } else if path.file_name().is_some_and(|n| n == layout::LABELS_FILE) {
            found.push(path);
        }
    }
    Ok(())
}

/// The recording being written.
struct Writer {
    sink: McapSink,
    rig: RigName,
    views: bool,
    stats: Stats,
    /// Per microphone, the frame after the last chunk written: a chunk two
    /// trials share is written once.
    audio_until: HashMap<String, u64>,
}

/// The publisher of every imported sample: the import itself.
const IMPORTER: &str = "pwf-import";

impl Writer {
    /// Writes `body` as the next sample of `key`.
    fn emit<T: Message>(&mut self, key: &str, t_ns: i64, body: T) -> Result<()>
    where
        AnySample: From<Sample<T>>,
    {
        let stream = self.stats.entry(key.to_owned()).or_default();
        let seq = stream.received;
        stream.observe(IMPORTER, seq);
        let sample = Sample { seq, t_ns, body };
        let payload = codec::encode(&sample);
        let sample = AnySample::from(sample);
        self.sink.write_prepared(
            &Prepared::new(
                key.to_owned(),
                IMPORTER.to_owned(),
                T::wire_schema(),
                &sample,
                payload,
                t_ns,
                self.views,
            ),
            None,
        )?;
        Ok(())
    }

    fn key(&self, agent: &str, stream: &str) -> String {
        format!("pwf/{}/{agent}/{stream}", self.rig)
    }

    /// Writes one trial's samples in capture order.
    fn trial(&mut self, dir: &Path, labels: &Labels) -> Result<()> {
        let mut samples: Vec<(i64, String, AnySample)> = Vec::new();
        let events_key = self.rig.events_key();
        let event = |t_ns: i64, kind: EventKind, action: Option<Action>| {
            let body = Event {
                kind,
                trial: Some(labels.trial.clone()),
                action,
                detail: None,
            };
            (
                t_ns,
                events_key.clone(),
                Sample { seq: 0, t_ns, body }.into(),
            )
        };
        let start_ns = labels.actions.first().map_or(labels.end_ns, |w| w.start_ns);
        samples.push(event(start_ns, EventKind::TrialStart, None));
        for window in &labels.actions {
            samples.push(event(
                window.start_ns,
                EventKind::ActionStart,
                Some(window.action),
            ));
            samples.push(event(
                window.end_ns,
                EventKind::ActionEnd,
                Some(window.action),
            ));
        }
        samples.push(event(labels.end_ns, EventKind::TrialEnd, None));

        for arm in &labels.arms {
            let arm_key = self.key(&arm.agent, "state");
            let arm_path = dir.join(&arm.file);
            let arm_csv = std::fs::read(&arm_path)
                .with_context(|| format!("reading {}", arm_path.display()))?;
            let states = layout::read_arm_csv(&arm_csv)
                .with_context(|| format!("reading {}", arm_path.display()))?;
            for (t_ns, state) in states {
                samples.push((
                    t_ns,
                    arm_key.clone(),
                    Sample {
                        seq: 0,
                        t_ns,
                        body: state,
                    }
                    .into(),
                ));
            }
        }

        let rows = chunk_rows(&dir.join(layout::CHUNKS_FILE))?;
        for mic in &labels.microphones {
            let key = self.key(&mic.agent, "audio");
            let until = self.audio_until.entry(mic.agent.clone()).or_default();
            for (t_ns, chunk) in mic_chunks(dir, mic, &rows)? {
                if chunk.first_frame >= *until {
                    *until = chunk.first_frame + chunk.frames() as u64;
                    samples.push((
                        t_ns,
                        key.clone(),
                        Sample {
                            seq: 0,
                            t_ns,
                            body: chunk,
                        }
                        .into(),
                    ));
                }
            }
        }

        for image in &labels.images {
            let path = dir.join(&image.file);
            let data =
                std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            let reader =
                image::ImageReader::new(std::io::Cursor::new(&data)).with_guessed_format()?;
            let encoding = match reader.format() {
                Some(image::ImageFormat::Png) => ImageEncoding::Png,
                Some(image::ImageFormat::Jpeg) => ImageEncoding::Jpeg,
                _ => bail!("{} is neither a PNG nor a JPEG image", path.display()),
            };
            let (width, height) = reader
                .into_dimensions()
                .with_context(|| format!("{} is not a whole image", path.display()))?;
            let body = Image {
                width,
                height,
                encoding,
                frame_id: image.frame_id.clone(),
                data,
            };
            let key = self.key(&image.agent, &image.stream);
            samples.push((
                image.t_ns,
                key,
                Sample {
                    seq: 0,
                    t_ns: image.t_ns,
                    body,
                }
                .into(),
            ));
        }

        // Stable: events at one instant stay in protocol order.
        samples.sort_by_key(|(t_ns, _, _)| *t_ns);
        for (t_ns, key, sample) in samples {
            match sample {
                AnySample::Event(s) => self.emit(&key, t_ns, s.body)?,
                AnySample::ArmState(s) => self.emit(&key, t_ns, s.body)?,
                AnySample::AudioChunk(s) => self.emit(&key, t_ns, s.body)?,
                AnySample::Image(s) => self.emit(&key, t_ns, s.body)?,
                other => unreachable!("a trial holds no {} samples", other.type_name()),
            }
        }
        Ok(())
    }
}

/// A WAV file's chunks as (first frame, frames, capture time), by file.
type ChunkRows = HashMap<String, Vec<(u64, u64, i64)>>;

/// Reads `audio_chunks.csv`, by file.
fn chunk_rows(path: &Path) -> Result<ChunkRows> {
    let mut rows = ChunkRows::new();
    for row in layout::read_rows::<layout::ChunkRow>(path)? {
        rows.entry(row.file)
            .or_default()
            .push((row.first_frame, row.frames, row.t_ns));
    }
    Ok(rows)
}

/// One microphone's recorded chunks, rebuilt from its WAV files, once each
/// and in frame order, with their capture times.
fn mic_chunks(dir: &Path, mic: &MicFiles, rows: &ChunkRows) -> Result<Vec<(i64, AudioChunk)>> {
    let mut chunks = BTreeMap::new();
    for wav in &mic.wavs {
        let path = dir.join(&wav.file);
        let pcm = read_wav(&path, mic)?;
        let width = usize::from(mic.channels.max(1)) * mic.format.bytes_per_sample();
        for &(first_frame, frames, t_ns) in rows.get(&wav.file).into_iter().flatten() {
            let at = first_frame
                .checked_sub(wav.first_frame)
                .map(|f| f as usize * width);
            let bytes = at.and_then(|at| pcm.get(at..at + frames as usize * width));
            let Some(bytes) = bytes else {
                bail!(
                    "{}: the chunk at frame {first_frame} ({frames} frames) is not within the file (frames {}..{})",
                    path.display(),
                    wav.first_frame,
                    wav.first_frame + (pcm.len() / width) as u64
                );
            };
            chunks.entry(first_frame).or_insert_with(|| {
                (
                    t_ns,
                    AudioChunk {
                        sample_rate_hz: mic.sample_rate_hz,
                        channels: mic.channels,
                        format: mic.format,
                        first_frame,
                        data: bytes.to_vec(),
                    },
                )
            });
        }
    }
    Ok(chunks.into_values().collect())
}

/// A WAV file's samples as interleaved little-endian bytes, checked
/// against the format the labels give.
fn read_wav(path: &Path, mic: &MicFiles) -> Result<Vec<u8>> {
    let mut reader =
        hound::WavReader::open(path).with_context(|| format!("reading {}", path.display()))?;
    let spec = reader.spec();
    let expected = (
        mic.sample_rate_hz,
        mic.channels,
        (mic.format.bytes_per_sample() * 8) as u16,
    );
    if (spec.sample_rate, spec.channels, spec.bits_per_sample) != expected {
        bail!(
            "{} is {} Hz × {} channels at {} bits, but labels.json says {} Hz × {} channels {:?}",
            path.display(),
            spec.sample_rate,
            spec.channels,
            spec.bits_per_sample,
            mic.sample_rate_hz,
            mic.channels,
            mic.format
        );
    }
    let read = |e: hound::Error| anyhow::anyhow!("reading {}: {e}", path.display());
    Ok(match mic.format {
        SampleFormat::F32le => reader
            .samples::<f32>()
            .map(|s| s.map(f32::to_le_bytes))
            .collect::<Result<Vec<_>, _>>()
            .map_err(read)?
            .concat(),
        SampleFormat::S16le => reader
            .samples::<i16>()
            .map(|s| s.map(i16::to_le_bytes))
            .collect::<Result<Vec<_>, _>>()
            .map_err(read)?
            .concat(),
    })
}

/// Runs `pwf import`; returns how many trials it wrote.
pub fn run(args: &ImportArgs) -> Result<usize> {
    let mut paths = Vec::new();
    find_labels(&args.dir, &mut paths)?;
    if paths.is_empty() {
        bail!(
            "{} holds no trials: no {} under it",
            args.dir.display(),
            layout::LABELS_FILE
        );
    }
    let mut trials = paths
        .iter()
        .map(|p| {
            Ok((
                p.parent().expect("a file's folder").to_owned(),
                Labels::read(p)?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    trials.sort_by_key(|(_, l)| l.actions.first().map_or(l.end_ns, |w| w.start_ns));
    let rig = trials[0].1.rig.clone();
    if let Some((dir, other)) = trials.iter().find(|(_, l)| l.rig != rig) {
        bail!(
            "{} was recorded on rig {:?}, the others on {rig:?}: import each rig's trials apart",
            dir.display(),
            other.rig
        );
    }
    let rig = RigName::new(&rig).with_context(|| format!("the labels' rig {rig:?}"))?;
    let sink = McapSink::create(&args.out, SinkOptions::new(ChunkCompression::Zstd))?;
    let mut writer = Writer {
        sink,
        rig: rig.clone(),
        views: !args.no_foxglove,
        stats: Stats::new(),
        audio_until: HashMap::new(),
    };
    let run: BTreeMap<String, String> = [
        ("rig", rig.to_string()),
        ("recorder_version", env!("CARGO_PKG_VERSION").to_owned()),
        ("subscription", rig.all_data()),
        (
            "log_time",
            "capture time: imported, never received".to_owned(),
        ),
        (
            "publish_time",
            "capture time t_ns on the agent's clock".to_owned(),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    writer
        .sink
        .add_metadata(pwf_recorder::sink::RUN_METADATA, run)?;
    let imported = [
        ("source".to_owned(), args.dir.display().to_string()),
        ("trials".to_owned(), trials.len().to_string()),
    ];
    writer.sink.add_metadata("pwf.imported", imported.into())?;

    let events_key = rig.events_key();
    let first_ns = trials[0]
        .1
        .actions
        .first()
        .map_or(trials[0].1.end_ns, |w| w.start_ns);
    let run_event = |kind| Event {
        kind,
        trial: None,
        action: None,
        detail: Some(format!("imported from {}", args.dir.display())),
    };
    writer.emit(&events_key, first_ns, run_event(EventKind::RunStart))?;
    let progress = Progress::new("importing", trials.len() as u64, Unit::Items("trials"));
    for (done, (dir, labels)) in trials.iter().enumerate() {
        progress.set(done as u64, Some(&labels.trial.id));
        writer
            .trial(dir, labels)
            .with_context(|| format!("importing {}", dir.display()))?;
    }
    progress.set(trials.len() as u64, None);
    progress.finish();
    let last_ns = trials
        .iter()
        .map(|(_, l)| l.end_ns)
        .max()
        .unwrap_or(first_ns);
    writer.emit(&events_key, last_ns, run_event(EventKind::RunEnd))?;
    let Writer { sink, stats, .. } = writer;
    sink.finish(&stats)?;
    Ok(trials.len())
}
