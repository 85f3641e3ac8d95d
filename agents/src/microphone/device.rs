//! A real input device through cpal.
//!
//! The device is found by name ([`Source::open`]), and its format is
//! negotiated: the asked rate and channel count in f32, i16 or i32 if the
//! device can, else its own default. The cpal callback only copies frames
//! into a bounded queue, numbered by the device's count; the capture loop
//! ([`capture`]) cuts them into the stream's 10 ms chunks and stamps each
//! from its frame position through a [`FrameClock`] anchored to the wall
//! clock.
//!
//! Nothing is lost without being counted. Frames the queue had no room for,
//! and frames the device or audio server dropped (an overflow shows as
//! frames arriving later on the wall clock than their position says), are
//! skipped in the frame numbering, so `first_frame` gaps say where, and are
//! counted with the xruns the backend reports. A device that disappears
//! (an error, or no frames for [`STALL`]) is reopened by the same name as
//! soon as it is back. The counts are in the agent's manifest and logged
//! when they change.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use pwf_protocol::messages::{AudioChunk, SampleFormat};
use pwf_protocol::time;
use tokio::sync::mpsc;

use super::CHUNKS_PER_S;
use crate::frame_clock::FrameClock;
use pwf_agent::{Agent, Stream};

/// No frames for this long: the device is gone, reopen it.
pub const STALL: Duration = Duration::from_secs(2);
/// How often a vanished device is looked for again.
pub const REOPEN_EVERY: Duration = Duration::from_millis(500);
/// Frames arriving this much later than their position says were preceded
/// by frames the device or server dropped. Well above scheduling jitter.
pub const OVERFLOW_NS: i64 = 100_000_000;
/// Deliveries the queue holds (4 s of 10 ms callbacks).
const QUEUE_DEPTH: usize = 400;

/// Sample formats taken from a device, best first.
const FORMATS: [cpal::SampleFormat; 3] = [
    cpal::SampleFormat::F32,
    cpal::SampleFormat::I16,
    cpal::SampleFormat::I32,
];

/// An input device and the format negotiated with it.
pub(super) struct Source {
    /// The backend it was found on, and what the user asked for: to find
    /// the device again.
    host: cpal::HostId,
    query: String,
    device: cpal::Device,
    label: String,
    config: cpal::StreamConfig,
    format: cpal::SampleFormat,
}

impl Source {
    /// Finds the input device `query` names (its id, its name, a unique
    /// part of either, or `default`) and negotiates `rate_hz` × `channels`.
    pub(super) fn open(query: &str, rate_hz: u32, channels: u16) -> Result<Self> {
        Self::open_on(&cpal::default_host(), query, rate_hz, channels)
    }

    fn open_on(host: &cpal::Host, query: &str, rate_hz: u32, channels: u16) -> Result<Self> {
        let device = find(host, query)?;
        let label = label(&device);
        let (config, format) = negotiate(&device, rate_hz, channels)
            .with_context(|| format!("negotiating a format with {label}"))?;
        if config.sample_rate != rate_hz || config.channels != channels {
            tracing::warn!(
                "{label} cannot capture {rate_hz} Hz × {channels} ch; using {} Hz × {} ch",
                config.sample_rate,
                config.channels
            );
        }
        Ok(Self {
            host: host.id(),
            query: query.to_owned(),
            device,
            label,
            config,
            format,
        })
    }

    /// The negotiated rate, frames per second.
    pub(super) fn sample_rate_hz(&self) -> u32 {
        self.config.sample_rate
    }

    /// The same device on the same backend, found again and capturing in
    /// the same format, once it is back. Blocking (backends wait for their
    /// servers): call it off the async threads.
    fn reopen(&self) -> Result<(Self, Started)> {
        let host = cpal::host_from_id(self.host)?;
        let again = Self::open_on(
            &host,
            &self.query,
            self.config.sample_rate,
            self.config.channels,
        )?;
        if (
            again.config.sample_rate,
            again.config.channels,
            again.wire_format(),
        ) != (
            self.config.sample_rate,
            self.config.channels,
            self.wire_format(),
        ) {
            bail!(
                "{} is back, but not in the format the stream has",
                again.label
            );
        }
        let started = again.start()?;
        Ok((again, started))
    }

    /// The wire format the device's samples are published in.
    fn wire_format(&self) -> SampleFormat {
        match self.format {
            cpal::SampleFormat::I16 => SampleFormat::S16le,
            _ => SampleFormat::F32le,
        }
    }

    /// Starts capturing into a fresh queue.
    pub(super) fn start(&self) -> Result<Started> {
        let (tx, rx) = mpsc::channel(QUEUE_DEPTH);
        let errors = tx.clone();
        let channels = usize::from(self.config.channels);
        let device_frames = Arc::new(AtomicU64::new(0));
        let stream = self
            .device
            .build_input_stream_raw(
                self.config,
                self.format,
                move |data: &cpal::Data, info: &cpal::InputCallbackInfo| {
                    let now_ns = time::now_ns();
                    let stamp = info.timestamp();
                    let latency = stamp.callback.saturating_duration_since(stamp.capture);
                    let frames = (data.len() / channels) as u64;
                    let first = device_frames.fetch_add(frames, Ordering::Relaxed);
                    // A full queue loses these frames; the next delivery's
                    // device count shows how many.
                    let _ = tx.try_send(Delivery::Frames {
                        device_frame: first,
                        frames,
                        captured_ns: now_ns - latency.as_nanos() as i64,
                        data: to_wire(data),
                    });
                },
                move |error| {
                    let _ = errors.try_send(Delivery::Failed(error));
                },
                Some(Duration::from_secs(5)),
            )
            .with_context(|| format!("opening a capture stream on {}", self.label))?;
        stream
            .play()
            .with_context(|| format!("starting capture on {}", self.label))?;
        Ok((stream, rx))
    }
}

/// A capture stream running, and the queue its callbacks fill.
pub(super) type Started = (cpal::Stream, mpsc::Receiver<Delivery>);

/// What the cpal callbacks hand the capture loop.
pub(super) enum Delivery {
    /// `frames` frames, the device's frames `device_frame..`, whose first
    /// was captured at `captured_ns` on the wall clock.
    Frames {
        device_frame: u64,
        frames: u64,
        captured_ns: i64,
        data: Vec<u8>,
    },
    /// The backend reported an error.
    Failed(cpal::Error),
}

/// Samples as the stream's wire format: i16 as they are, others as f32.
fn to_wire(data: &cpal::Data) -> Vec<u8> {
    if let Some(samples) = data.as_slice::<i16>() {
        samples.iter().flat_map(|s| s.to_le_bytes()).collect()
    } else if let Some(samples) = data.as_slice::<f32>() {
        samples.iter().flat_map(|s| s.to_le_bytes()).collect()
    } else if let Some(samples) = data.as_slice::<i32>() {
        samples
            .iter()
            .flat_map(|&s| (s as f32 / 2_147_483_648.0).to_le_bytes())
            .collect()
    } else {
        unreachable!("the stream was opened in one of FORMATS")
    }
}

/// How a device is shown: its id and its name.
fn label(device: &cpal::Device) -> String {
    let id = device
        .id()
        .map_or_else(|_| "?".to_owned(), |id| id.to_string());
    match device.description() {
        Ok(description) => format!("{id} ({})", description.name()),
        Err(_) => id,
    }
}

/// The input device `query` names: `default`, an exact id or name, or the
/// one device whose id or name contains it (case-insensitively).
fn find(host: &cpal::Host, query: &str) -> Result<cpal::Device> {
    if query == "default" {
        return host
            .default_input_device()
            .ok_or_else(|| anyhow!("{:?} has no default input device", host.id()));
    }
    let devices: Vec<(cpal::Device, String, String)> = host
        .input_devices()
        .with_context(|| format!("listing the input devices of {:?}", host.id()))?
        .map(|d| {
            let id = d.id().map(|id| id.to_string()).unwrap_or_default();
            let name = d
                .description()
                .map(|n| n.name().to_owned())
                .unwrap_or_default();
            (d, id, name)
        })
        .collect();
    if let Some((device, ..)) = devices
        .iter()
        .find(|(_, id, name)| id == query || name == query)
    {
        return Ok(device.clone());
    }
    let needle = query.to_lowercase();
    let matching: Vec<&(cpal::Device, String, String)> = devices
        .iter()
        .filter(|(_, id, name)| {
            id.to_lowercase().contains(&needle) || name.to_lowercase().contains(&needle)
        })
        .collect();
    match matching.as_slice() {
        [(device, ..)] => Ok(device.clone()),
        [] => bail!(
            "no input device matches {query:?}; `pwf agent mic --list` shows {} device(s): {}",
            devices.len(),
            devices
                .iter()
                .map(|(_, id, _)| id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        several => bail!(
            "{query:?} matches {} input devices: {}; name one",
            several.len(),
            several
                .iter()
                .map(|(_, id, _)| id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `rate_hz` × `channels` in the best format the device has, else the
/// device's default rate and channels in the best format it has at them.
fn negotiate(
    device: &cpal::Device,
    rate_hz: u32,
    channels: u16,
) -> Result<(cpal::StreamConfig, cpal::SampleFormat)> {
    let ranges: Vec<cpal::SupportedStreamConfigRange> = device.supported_input_configs()?.collect();
    let fits = |range: &cpal::SupportedStreamConfigRange, rate: u32, channels: u16| {
        range.channels() == channels
            && range.min_sample_rate() <= rate
            && rate <= range.max_sample_rate()
    };
    let default = device.default_input_config()?;
    let wanted = [
        (rate_hz, channels),
        (default.sample_rate(), default.channels()),
    ];
    for (rate, channels) in wanted {
        for format in FORMATS {
            if let Some(range) = ranges
                .iter()
                .find(|r| r.sample_format() == format && fits(r, rate, channels))
            {
                let chunk = rate / CHUNKS_PER_S;
                let buffer_size = match range.buffer_size() {
                    cpal::SupportedBufferSize::Range { min, max }
                        if (*min..=*max).contains(&chunk) =>
                    {
                        cpal::BufferSize::Fixed(chunk)
                    }
                    _ => cpal::BufferSize::Default,
                };
                let config = cpal::StreamConfig {
                    channels,
                    sample_rate: rate,
                    buffer_size,
                };
                return Ok((config, format));
            }
        }
    }
    bail!(
        "it offers no f32, i16 or i32 capture at {rate_hz} Hz × {channels} ch nor at its default {} Hz × {} ch",
        default.sample_rate(),
        default.channels()
    )
}

/// Prints every input device of the default host with its default format.
pub fn print_list() -> Result<()> {
    let host = cpal::default_host();
    println!("host {:?}", host.id());
    let devices: Vec<cpal::Device> = host
        .input_devices()
        .with_context(|| format!("listing the input devices of {:?}", host.id()))?
        .collect();
    if devices.is_empty() {
        println!("  no input devices");
    }
    for device in devices {
        let default = device.default_input_config().map_or_else(
            |e| format!("no default format: {e}"),
            |c| {
                format!(
                    "{} Hz × {} ch {}",
                    c.sample_rate(),
                    c.channels(),
                    c.sample_format()
                )
            },
        );
        println!("  {}  default {default}", label(&device));
    }
    Ok(())
}

/// What capture has had to count, reported in the manifest.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
struct Counts {
    /// Xruns the backend reported.
    xruns: u64,
    /// Frames never received (dropped by the device, the server, or a full
    /// queue), skipped in the frame numbering.
    lost_frames: u64,
    /// Times the device was reopened.
    reopens: u64,
}

impl Counts {
    fn report(&self, agent: &Agent) {
        agent.calibrate("capture_xruns", self.xruns);
        agent.calibrate("capture_lost_frames", self.lost_frames);
        agent.calibrate("capture_reopens", self.reopens);
    }
}

/// Cuts a run of frames into chunks of `chunk_frames`, numbering them.
struct Chunker {
    rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    chunk_frames: usize,
    pending: Vec<u8>,
    /// Stream frame of `pending`'s first frame.
    next_frame: u64,
}

impl Chunker {
    fn frame_bytes(&self) -> usize {
        self.format.bytes_per_sample() * usize::from(self.channels)
    }

    /// The stream frame the next pushed frame will be.
    fn position(&self) -> u64 {
        self.next_frame + (self.pending.len() / self.frame_bytes()) as u64
    }

    fn chunk(&self, first_frame: u64, data: Vec<u8>) -> AudioChunk {
        AudioChunk {
            sample_rate_hz: self.rate_hz,
            channels: self.channels,
            format: self.format,
            first_frame,
            data,
        }
    }

    /// Adds frames; returns the chunks they complete.
    fn push(&mut self, data: &[u8]) -> Vec<AudioChunk> {
        self.pending.extend_from_slice(data);
        let chunk_bytes = self.chunk_frames * self.frame_bytes();
        let mut chunks = Vec::new();
        while self.pending.len() >= chunk_bytes {
            let rest = self.pending.split_off(chunk_bytes);
            let data = std::mem::replace(&mut self.pending, rest);
            chunks.push(self.chunk(self.next_frame, data));
            self.next_frame += self.chunk_frames as u64;
        }
        chunks
    }

    /// `frames` frames will never come: the partial chunk before the gap
    /// is cut short, and numbering resumes after it.
    fn skip(&mut self, frames: u64) -> Option<AudioChunk> {
        let resume = self.position() + frames;
        let short = (!self.pending.is_empty()).then(|| {
            let data = std::mem::take(&mut self.pending);
            self.chunk(self.next_frame, data)
        });
        self.next_frame = resume;
        short
    }
}

/// The capture loop's state across deliveries and reopenings.
struct Capture<'a> {
    audio: &'a Stream<AudioChunk>,
    chunker: Chunker,
    clock: FrameClock,
    counts: Counts,
    /// Device frames of the current stream delivered or lost so far.
    stream_frames: u64,
    /// The backend reported an xrun since the last delivery: frames are
    /// missing, however few.
    xrun_pending: bool,
}

impl Capture<'_> {
    /// Takes the next delivery and publishes the chunks it completes.
    /// Returns why the stream ended, if it did.
    async fn take(&mut self, queue: &mut mpsc::Receiver<Delivery>) -> Result<Option<String>> {
        let delivery = match tokio::time::timeout(STALL, queue.recv()).await {
            Err(_) => return Ok(Some(format!("no frames for {STALL:?}"))),
            Ok(None) => return Ok(Some("the stream closed".to_owned())),
            Ok(Some(delivery)) => delivery,
        };
        let (device_frame, frames, captured_ns, data) = match delivery {
            Delivery::Failed(e) => {
                return Ok(match e.kind() {
                    cpal::ErrorKind::Xrun => {
                        self.counts.xruns += 1;
                        self.xrun_pending = true;
                        None
                    }
                    cpal::ErrorKind::DeviceNotAvailable | cpal::ErrorKind::StreamInvalidated => {
                        Some(format!("the device failed: {e}"))
                    }
                    _ => {
                        tracing::warn!("capture error: {e}");
                        None
                    }
                })
            }
            Delivery::Frames {
                device_frame,
                frames,
                captured_ns,
                data,
            } => (device_frame, frames, captured_ns, data),
        };
        tracing::trace!(device_frame, frames, captured_ns, "delivery");
        // Frames the queue had no room for, then frames dropped before the
        // callback, which make these arrive late for their position.
        let mut lost = device_frame.saturating_sub(self.stream_frames);
        let position = self.chunker.position() + lost;
        // After an xrun even a short lateness is frames lost: half a chunk.
        let threshold_ns = if std::mem::take(&mut self.xrun_pending) {
            5_000_000
        } else {
            OVERFLOW_NS
        };
        if let Some(expected_ns) = self.clock.predict(position) {
            let late_ns = captured_ns - expected_ns;
            if late_ns > threshold_ns {
                lost += (late_ns as f64 * f64::from(self.chunker.rate_hz) * 1e-9).round() as u64;
            }
        }
        let mut chunks = Vec::new();
        if lost > 0 {
            self.counts.lost_frames += lost;
            chunks.extend(self.chunker.skip(lost));
        }
        self.clock.observe(self.chunker.position(), captured_ns);
        chunks.extend(self.chunker.push(&data));
        self.stream_frames = device_frame + frames;
        for chunk in chunks {
            let t_ns = self
                .clock
                .time_of(chunk.first_frame)
                .expect("observed before");
            self.audio.publish(t_ns, &chunk).await?;
        }
        Ok(None)
    }
}

/// Captures from `source` onto `audio` until the process is stopped,
/// reopening the device whenever it goes away.
pub(super) async fn capture(
    agent: &Agent,
    audio: &Stream<AudioChunk>,
    mut source: Source,
    started: Started,
) -> Result<()> {
    let rate_hz = source.sample_rate_hz();
    agent.calibrate("device", &source.label);
    agent.calibrate("channels", source.config.channels);
    agent.calibrate("device_format", source.format);
    let mut capture = Capture {
        audio,
        chunker: Chunker {
            rate_hz,
            channels: source.config.channels,
            format: source.wire_format(),
            chunk_frames: (rate_hz / CHUNKS_PER_S).max(1) as usize,
            pending: Vec::new(),
            next_frame: 0,
        },
        clock: FrameClock::new(rate_hz),
        counts: Counts::default(),
        stream_frames: 0,
        xrun_pending: false,
    };
    capture.counts.report(agent);
    let (mut stream, mut queue) = started;
    let mut drift_reported = tokio::time::Instant::now();
    loop {
        let before = capture.counts;
        let ended = capture.take(&mut queue).await?;
        if drift_reported.elapsed() >= Duration::from_secs(1) {
            agent.calibrate(
                "capture_drift_ppm",
                format!("{:.1}", capture.clock.drift_ppm()),
            );
            drift_reported = tokio::time::Instant::now();
        }
        if capture.counts != before {
            capture.counts.report(agent);
            tracing::warn!("{}: {:?}", source.label, capture.counts);
        }
        let Some(why) = ended else { continue };
        tracing::warn!("{}: {why}; reopening it when it is back", source.label);
        drop(stream);
        let source_ref = Arc::new(source);
        (source, (stream, queue)) = loop {
            tokio::time::sleep(REOPEN_EVERY).await;
            let looking = source_ref.clone();
            match tokio::task::spawn_blocking(move || looking.reopen()).await? {
                Ok(reopened) => break reopened,
                Err(e) => tracing::debug!("{} is not back: {e:#}", source_ref.label),
            }
        };
        capture.stream_frames = 0;
        capture.counts.reopens += 1;
        capture.counts.report(agent);
        tracing::info!("{}: reopened", source.label);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunker() -> Chunker {
        Chunker {
            rate_hz: 1000,
            channels: 2,
            format: SampleFormat::S16le,
            chunk_frames: 10,
            pending: Vec::new(),
            next_frame: 0,
        }
    }

    #[test]
    fn frames_are_cut_into_numbered_chunks_across_deliveries() {
        let mut chunker = chunker();
        // 7 frames of 4 bytes, then 25: chunks at 0, 10, 20; 2 pending.
        assert!(chunker.push(&[0; 28]).is_empty());
        let chunks = chunker.push(&[1; 100]);
        let firsts: Vec<u64> = chunks.iter().map(|c| c.first_frame).collect();
        assert_eq!(firsts, [0, 10, 20]);
        assert!(chunks.iter().all(|c| c.frames() == 10));
        assert_eq!(chunker.position(), 32);
    }

    #[test]
    fn a_gap_cuts_the_partial_chunk_short_and_shows_in_the_numbering() {
        let mut chunker = chunker();
        chunker.push(&[0; 12]);
        let short = chunker.skip(100).unwrap();
        assert_eq!((short.first_frame, short.frames()), (0, 3));
        assert_eq!(chunker.position(), 103);
        let chunks = chunker.push(&[0; 40]);
        assert_eq!(chunks[0].first_frame, 103);
        assert!(chunker.skip(5).is_none());
        assert_eq!(chunker.position(), 118);
    }
}
