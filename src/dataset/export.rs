//! `pwf export FILE.mcap... --out DIR`: recordings as a dataset in the
//! paper's layout (see `README.md` beside this file).
//!
//! Trials are cut out of the recordings by the analyzer's own offline
//! pipeline ([`Trials`]), so a trial's files hold exactly the samples its
//! features are computed from, and `pwf import` gives them back. What
//! else a trial's folder holds (the cameras' frames, and for a cutting
//! trial the knife's and the tongs' states) is kept beside it until the
//! trial is written: a frame may reach the recorder after the events that
//! end its trial.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use pwf_analyzer::audio_features::frame_span;
use pwf_analyzer::offline::Trials;
use pwf_analyzer::sources::{agent_list, SourceArgs, Sources};
use pwf_analyzer::trial::{action_name, TrialData};
use pwf_protocol::codec::AnySample;
use pwf_protocol::keys::{AgentName, StreamKey};
use pwf_protocol::messages::{
    Action, ActionWindow, ArmState, AudioChunk, Image, ImageEncoding, SampleFormat, TrialKind,
};
use pwf_protocol::Sample;

use super::layout::{self, ArmFile, ImageFile, Labels, MicFiles, WavFile};

/// Options of `pwf export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Recordings, in order (a split recording's files continue each other;
    /// its first file brings the rest).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// The dataset folder to write; it must not exist or be empty.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub sources: SourceArgs,
    /// The overhead camera whose colour and depth frames are exported.
    #[arg(long, default_value = "cam-overhead")]
    pub overhead: String,
    /// The cutting rig's tool arms, comma-separated: a cutting trial's
    /// folder holds each one's state.
    #[arg(long, default_value = "knife,tongs")]
    pub tools: String,
    /// The cutting rig's wrist cameras, comma-separated: a cutting trial's
    /// folder holds every frame of each.
    #[arg(long, default_value = "cam-knife,cam-tongs")]
    pub wrist_cameras: String,
}

/// How far, in capture time, the recording must have gone past a trial's
/// end before it is written: its overhead frames have arrived by then.
const FRAME_GRACE_NS: i64 = 5_000_000_000;

/// Longest span of frames and tool states kept while no trial needs them,
/// ns: as long as the longest trial the trial cutter keeps samples for.
const KEPT_NS: i64 = pwf_analyzer::trial::MAX_BUFFER_NS;

/// One frame of the overhead camera or of a wrist camera.
struct Frame {
    agent: String,
    stream: String,
    t_ns: i64,
    image: Image,
}

/// The export in progress.
struct Export {
    root: PathBuf,
    sources: Sources,
    overhead: AgentName,
    tools: Vec<String>,
    wrist_cameras: Vec<String>,
    source: Vec<String>,
    rig: Option<String>,
    /// The overhead and wrist cameras' frames, by arrival.
    frames: VecDeque<Frame>,
    /// Each tool's states, by arrival.
    tool_states: BTreeMap<String, VecDeque<Sample<ArmState>>>,
    /// Trials complete but perhaps still waiting for their frames.
    waiting: Vec<TrialData>,
    latest_capture_ns: i64,
    written: usize,
}

impl Export {
    /// Takes a recorded message the trial cutter does not: the rig's name,
    /// the cameras' frames, the tools' states, the progress of capture
    /// time (on the sources' clock: other agents', the recorder's own, may
    /// be far off).
    fn message(&mut self, topic: &str, schema: &str, data: &[u8], t_ns: i64) {
        let Ok(key) = StreamKey::parse(topic) else {
            return;
        };
        self.rig.get_or_insert_with(|| key.rig.to_string());
        let agent = key.agent.as_str();
        let frame = match key.stream.as_str() {
            "color" | "depth" if agent == self.overhead.as_str() => true,
            "color" => self.wrist_cameras.iter().any(|c| c == agent),
            _ => false,
        };
        let tool = key.stream == "state" && self.tools.iter().any(|t| t == agent);
        if frame || tool || self.sources.route(topic).is_some() {
            self.latest_capture_ns = self.latest_capture_ns.max(t_ns);
        }
        if !(frame || tool) {
            // Decoded by the trial cutter if it needs it; nothing kept here.
            return;
        }
        match AnySample::decode(schema, data) {
            Ok(AnySample::Image(sample)) if frame => self.frames.push_back(Frame {
                agent: agent.to_owned(),
                stream: key.stream.clone(),
                t_ns: sample.t_ns,
                image: sample.body,
            }),
            Ok(AnySample::ArmState(sample)) if tool => self
                .tool_states
                .entry(agent.to_owned())
                .or_default()
                .push_back(sample),
            _ => {}
        }
    }

    /// Writes the trials whose frames have had time to arrive (all of
    /// them when `all`), and forgets frames no trial will need.
    fn write_ready(&mut self, all: bool) -> Result<()> {
        let horizon = self.latest_capture_ns.saturating_sub(FRAME_GRACE_NS);
        let (ready, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.waiting)
            .into_iter()
            .partition(|t| all || t.end_ns < horizon);
        self.waiting = later;
        for data in &ready {
            self.write_trial(data)?;
        }
        let oldest_needed = self
            .waiting
            .iter()
            .filter_map(|t| t.windows.first().map(|w| w.start_ns))
            .min()
            .unwrap_or(self.latest_capture_ns.saturating_sub(KEPT_NS));
        while self.frames.front().is_some_and(|f| f.t_ns < oldest_needed) {
            self.frames.pop_front();
        }
        for states in self.tool_states.values_mut() {
            while states.front().is_some_and(|s| s.t_ns < oldest_needed) {
                states.pop_front();
            }
        }
        Ok(())
    }

    fn write_trial(&mut self, data: &TrialData) -> Result<()> {
        let dir = layout::trial_dir(&self.root, &data.trial);
        if dir.exists() {
            bail!(
                "trial {} appears twice in the recordings (two runs?): export each run to its own --out",
                data.trial.id
            );
        }
        std::fs::create_dir_all(dir.join("audio"))
            .with_context(|| format!("creating {}", dir.display()))?;
        let mut labels = Labels::new(
            data.trial.clone(),
            data.windows.clone(),
            data.end_ns,
            data.problems.clone(),
        );
        labels.rig = self.rig.clone().unwrap_or_default();
        labels.source = self.source.clone();
        let span = trial_span(data);
        match data.trial.kind {
            TrialKind::Play => labels.arms.push(write_arm(
                &dir,
                self.sources.arm.as_str(),
                layout::ARM_FILE,
                &data.arm,
            )?),
            TrialKind::Cut => {
                for tool in &self.tools {
                    let states: Vec<_> = self
                        .tool_states
                        .get(tool)
                        .into_iter()
                        .flatten()
                        .filter(|s| span.contains(&s.t_ns))
                        .cloned()
                        .collect();
                    if !states.is_empty() {
                        let file = layout::tool_file(tool);
                        labels.arms.push(write_arm(&dir, tool, &file, &states)?);
                    }
                }
            }
        }

        let mut chunks_csv = layout::chunks_csv()?;
        for (mic, chunks) in &data.audio {
            if let Some(files) = write_mic_audio(&dir, mic, chunks, &data.windows, &mut chunks_csv)
                .with_context(|| format!("trial {}, microphone {mic}", data.trial.id))?
            {
                labels.microphones.push(files);
            }
        }
        write(&dir.join(layout::CHUNKS_FILE), &chunks_csv.into_inner()?)?;

        for window in &data.windows {
            if matches!(window.action, Action::CaptureBefore | Action::CaptureAfter) {
                labels
                    .images
                    .extend(self.write_overhead_frames(&dir, window)?);
            }
        }
        if data.trial.kind == TrialKind::Cut {
            for camera in &self.wrist_cameras {
                labels
                    .images
                    .extend(self.write_wrist_frames(&dir, camera, data)?);
            }
        }

        let json = serde_json::to_string_pretty(&labels).expect("labels serialise");
        write(&dir.join(layout::LABELS_FILE), json.as_bytes())?;
        self.written += 1;
        Ok(())
    }

    /// Writes the overhead frames captured within `window` as PNG.
    fn write_overhead_frames(&self, dir: &Path, window: &ActionWindow) -> Result<Vec<ImageFile>> {
        let mut files = Vec::new();
        for stream in ["color", "depth"] {
            let within = self.frames.iter().filter(|f| {
                f.agent == self.overhead.as_str()
                    && f.stream == stream
                    && (window.start_ns..=window.end_ns).contains(&f.t_ns)
            });
            for (index, frame) in within.enumerate() {
                let file = layout::image_file(stream, window.action, index);
                write(&dir.join(&file), &png_of(&frame.image)?)?;
                files.push(image_file(frame, window.action, file));
            }
        }
        Ok(files)
    }

    /// Writes every frame of wrist camera `camera` over a cutting trial:
    /// JPEG frames as recorded, others as PNG.
    fn write_wrist_frames(
        &self,
        dir: &Path,
        camera: &str,
        data: &TrialData,
    ) -> Result<Vec<ImageFile>> {
        let span = trial_span(data);
        let within = self
            .frames
            .iter()
            .filter(|f| f.agent == camera && span.contains(&f.t_ns));
        let mut files = Vec::new();
        for (index, frame) in within.enumerate() {
            let jpeg = frame.image.encoding == ImageEncoding::Jpeg;
            let file = layout::wrist_frame_file(camera, index, jpeg);
            if index == 0 {
                let folder = dir.join(camera);
                std::fs::create_dir_all(&folder)
                    .with_context(|| format!("creating {}", folder.display()))?;
            }
            let bytes = if jpeg {
                frame.image.data.clone()
            } else {
                png_of(&frame.image)?
            };
            write(&dir.join(&file), &bytes)?;
            // The action under way when the frame was captured.
            let action = data
                .windows
                .iter()
                .rev()
                .find(|w| w.start_ns <= frame.t_ns)
                .map_or(Action::CaptureBefore, |w| w.action);
            files.push(image_file(frame, action, file));
        }
        Ok(files)
    }
}

/// Capture times from a trial's first action's start to its last's end.
fn trial_span(data: &TrialData) -> std::ops::RangeInclusive<i64> {
    let start = data.windows.first().map_or(data.end_ns, |w| w.start_ns);
    let end = data.windows.last().map_or(data.end_ns, |w| w.end_ns);
    start..=end
}

/// The labels' entry of a frame written into `file`.
fn image_file(frame: &Frame, action: Action, file: String) -> ImageFile {
    ImageFile {
        action,
        agent: frame.agent.clone(),
        stream: frame.stream.clone(),
        file,
        t_ns: frame.t_ns,
        frame_id: frame.image.frame_id.clone(),
        recorded_as: format!("{:?}", frame.image.encoding).to_lowercase(),
    }
}

/// Writes an arm's states as `file` (see [`layout::arm_csv`]).
fn write_arm(dir: &Path, agent: &str, file: &str, states: &[Sample<ArmState>]) -> Result<ArmFile> {
    let csv = layout::arm_csv(states.iter().map(|s| (s.t_ns, &s.body)))?;
    write(&dir.join(file), &csv)?;
    Ok(ArmFile {
        agent: agent.to_owned(),
        file: file.to_owned(),
        samples: states.len(),
    })
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// A frame as PNG bytes: PNG as recorded, anything else re-encoded
/// losslessly (JPEG is decoded first).
fn png_of(image: &Image) -> Result<Vec<u8>> {
    let decoded = match image.encoding {
        ImageEncoding::Png => return Ok(image.data.clone()),
        ImageEncoding::Jpeg => {
            image::load_from_memory_with_format(&image.data, image::ImageFormat::Jpeg)
                .context("decoding a JPEG frame")?
        }
        ImageEncoding::Rgb8 => {
            image::RgbImage::from_raw(image.width, image.height, image.data.clone())
                .map(image::DynamicImage::ImageRgb8)
                .context("an RGB frame shorter than its size")?
        }
        ImageEncoding::Mono16 => {
            let pixels = image
                .data
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect();
            image::ImageBuffer::from_raw(image.width, image.height, pixels)
                .map(image::DynamicImage::ImageLuma16)
                .context("a depth frame shorter than its size")?
        }
    };
    let mut png = Vec::new();
    decoded
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .context("encoding PNG")?;
    Ok(png)
}

/// Writes one microphone's WAV per action window and lists their chunks
/// in `chunks_csv`; `None` when the microphone sent nothing.
fn write_mic_audio(
    dir: &Path,
    mic: &str,
    chunks: &[Sample<AudioChunk>],
    windows: &[ActionWindow],
    chunks_csv: &mut csv::Writer<Vec<u8>>,
) -> Result<Option<MicFiles>> {
    let Some(first) = chunks.first() else {
        return Ok(None);
    };
    let layout_of = |c: &AudioChunk| (c.sample_rate_hz, c.channels, c.format);
    let (sample_rate_hz, channels, format) = layout_of(&first.body);
    if let Some(other) = chunks
        .iter()
        .find(|c| layout_of(&c.body) != layout_of(&first.body))
    {
        bail!(
            "the audio changes from {sample_rate_hz} Hz × {channels} {format:?} to {} Hz × {} {:?} within the trial",
            other.body.sample_rate_hz,
            other.body.channels,
            other.body.format
        );
    }
    let mut wavs = Vec::new();
    for window in windows {
        let span =
            frame_span(chunks, window.start_ns, window.end_ns).map_err(anyhow::Error::msg)?;
        // The anchor fixes the window's frame times; the rest hold its frames.
        let used: Vec<&Sample<AudioChunk>> = chunks
            .iter()
            .enumerate()
            .filter(|(i, c)| *i == span.anchor || span.overlaps(&c.body))
            .map(|(_, c)| c)
            .collect();
        let start = used
            .iter()
            .map(|c| c.body.first_frame)
            .min()
            .expect("the anchor");
        let end = used
            .iter()
            .map(|c| c.body.first_frame.saturating_add(c.body.frames() as u64))
            .max()
            .expect("the anchor");
        // Frame numbers come from the publisher: chunks that claim frames
        // far apart would make the WAV (and its allocation) absurd.
        let held: u64 = used.iter().map(|c| c.body.frames() as u64).sum();
        let window_len = span.last.saturating_sub(span.first).max(0) as u64;
        if end - start > held + window_len {
            bail!(
                "{mic}: the chunks of the {} window claim frames {start}..{end}, more than \
                 they hold ({held}) and the window spans ({window_len}): their frame numbers \
                 are inconsistent",
                action_name(window.action)
            );
        }
        let file = layout::wav_file(mic, action_name(window.action));
        let width = usize::from(channels.max(1)) * format.bytes_per_sample();
        let mut pcm = vec![0u8; (end - start) as usize * width];
        let mut present = vec![false; (end - start) as usize];
        for chunk in &used {
            let at = (chunk.body.first_frame - start) as usize;
            let frames = chunk.body.frames();
            pcm[at * width..(at + frames) * width]
                .copy_from_slice(&chunk.body.data[..frames * width]);
            present[at..at + frames].iter_mut().for_each(|p| *p = true);
            chunks_csv.serialize(layout::ChunkRow {
                file: file.clone(),
                first_frame: chunk.body.first_frame,
                frames: frames as u64,
                t_ns: chunk.t_ns,
            })?;
        }
        write_wav(&dir.join(&file), sample_rate_hz, channels, format, &pcm)?;
        // The window's own frames the recording lacks, within the file or
        // past either end of it.
        let window_frames = (span.first.max(0) as u64)..(span.last.max(0) as u64);
        let held = window_frames
            .clone()
            .filter(|f| (start..end).contains(f) && present[(f - start) as usize])
            .count() as u64;
        wavs.push(WavFile {
            action: window.action,
            file,
            first_frame: start,
            frames: end - start,
            missing_frames: window_frames.count() as u64 - held,
        });
    }
    Ok(Some(MicFiles {
        agent: mic.to_owned(),
        sample_rate_hz,
        channels,
        format,
        wavs,
    }))
}

/// Writes interleaved little-endian samples as a WAV of their format.
fn write_wav(
    path: &Path,
    sample_rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    pcm: &[u8],
) -> Result<()> {
    let spec = hound::WavSpec {
        channels,
        sample_rate: sample_rate_hz,
        bits_per_sample: (format.bytes_per_sample() * 8) as u16,
        sample_format: match format {
            SampleFormat::F32le => hound::SampleFormat::Float,
            SampleFormat::S16le => hound::SampleFormat::Int,
        },
    };
    let mut writer = hound::WavWriter::create(path, spec)
        .with_context(|| format!("creating {}", path.display()))?;
    match format {
        SampleFormat::F32le => {
            for b in pcm.chunks_exact(4) {
                writer.write_sample(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))?;
            }
        }
        SampleFormat::S16le => {
            for b in pcm.chunks_exact(2) {
                writer.write_sample(i16::from_le_bytes([b[0], b[1]]))?;
            }
        }
    }
    writer
        .finalize()
        .with_context(|| format!("writing {}", path.display()))
}

/// Runs `pwf export`; returns how many trials it wrote. A failed export
/// that wrote nothing leaves no folder behind.
pub fn run(args: &ExportArgs) -> Result<usize> {
    let sources = args.sources.sources()?;
    let overhead = AgentName::new(&args.overhead)?;
    if std::fs::read_dir(&args.out).is_ok_and(|mut d| d.next().is_some()) {
        bail!(
            "{} is not empty: export into a new folder",
            args.out.display()
        );
    }
    let created = !args.out.exists();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let exported = export(args, sources, overhead);
    if exported.is_err() && created {
        // Only an empty folder goes: a partial export stays to be seen.
        let _ = std::fs::remove_dir(&args.out);
    }
    exported
}

fn export(args: &ExportArgs, sources: Sources, overhead: AgentName) -> Result<usize> {
    let mut export = Export {
        root: args.out.clone(),
        sources: sources.clone(),
        overhead,
        tools: agent_list(&args.tools)?,
        wrist_cameras: agent_list(&args.wrist_cameras)?,
        source: args
            .files
            .iter()
            .map(|f| {
                f.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect(),
        rig: None,
        frames: VecDeque::new(),
        tool_states: BTreeMap::new(),
        waiting: Vec::new(),
        latest_capture_ns: i64::MIN,
        written: 0,
    };
    let mut trials = Trials::whole(sources.clone());
    let mut failed: Result<()> = Ok(());
    crate::progress::read_recordings("exporting", &args.files, |m, first| {
        if failed.is_err() {
            return;
        }
        let t_ns = i64::try_from(m.publish_time_ns).unwrap_or(i64::MAX);
        if first {
            let unfinished = trials.begin_file(t_ns);
            export.waiting.extend(unfinished);
        }
        export.message(&m.topic, &m.schema, &m.data, t_ns);
        export
            .waiting
            .extend(trials.message(&m.topic, &m.publisher, &m.schema, &m.data));
        failed = export.write_ready(false);
    })?;
    failed?;
    if let (n @ 1.., Some(first)) = trials.refused() {
        eprintln!("warning: {n} source messages could not be used; the first: {first}");
    }
    export.waiting.extend(trials.finish());
    export.write_ready(true)?;
    if export.written == 0 {
        bail!(
            "the recordings hold no trials (no conductor events for arm {} and microphones {})",
            sources.arm,
            sources.mics.join(", ")
        );
    }
    write(&args.out.join("README.md"), layout::README.as_bytes())?;
    Ok(export.written)
}
