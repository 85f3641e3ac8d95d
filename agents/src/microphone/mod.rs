//! The contact microphone agent: one `audio` stream of 10 ms chunks of PCM,
//! each numbered by its first frame, whatever the source:
//!
//! - simulated contact sound, in lock-step with the rig clock ([`sim`]);
//! - a WAV file played as a live stream at its own rate (`--wav`, [`wav`]);
//! - a real input device through cpal (`--device`, `device`), with
//!   format negotiation, xrun and overflow counts, reopening, and capture
//!   times from the stream position anchored to the wall clock.

mod device;
mod sim;
mod wav;

use std::path::PathBuf;

use anyhow::Result;
use pwf_protocol::messages::AudioChunk;

use crate::sim::SimArgs;
use pwf_agent::{serve_free_running, Agent, ConnectArgs, StatusOnly, Stream, StreamSpec};

/// Chunks per second: 10 ms chunks.
pub const CHUNKS_PER_S: u32 = 100;

/// The options that make a microphone follow a real source instead of
/// the simulated world (and so not the rig clock's ticks).
pub const SOURCE_OPTIONS: [&str; 2] = ["wav", "device"];

/// Where the microphone is mounted (what it hears loudest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MountArg {
    /// Under the cutting board.
    Board,
    /// On the gripper.
    Hand,
    /// On the knife of the cutting rig.
    Knife,
    /// On the tongs of the cutting rig.
    Tongs,
}

/// Options of `pwf agent mic`.
#[derive(Debug, Clone, clap::Args)]
pub struct MicArgs {
    /// Agent name.
    #[arg(long, default_value = "mic-board")]
    pub name: String,
    /// Mounting point.
    #[arg(long, value_enum, default_value = "board")]
    pub mount: MountArg,
    /// Sample rate, Hz: the simulated one, or the one asked of a device
    /// (the device's own is taken when it cannot do it).
    #[arg(long, default_value_t = 48_000)]
    pub sample_rate_hz: u32,
    /// Channels asked of a device (its own count is taken when it cannot).
    #[arg(long, default_value_t = 1)]
    pub channels: u16,
    /// Play this WAV file as the microphone, at its own rate, instead of
    /// simulating.
    #[arg(long, conflicts_with = "device")]
    pub wav: Option<PathBuf>,
    /// Play the WAV file over and over, frame numbers running on.
    #[arg(long, requires = "wav")]
    pub repeat: bool,
    /// Capture from this input device: its id or name as `--list` prints
    /// them (a unique part of either will do), or `default`.
    #[arg(long)]
    pub device: Option<String>,
    /// Print the input devices cpal sees, with their default formats, and exit.
    #[arg(long)]
    pub list: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
    #[command(flatten)]
    pub sim: SimArgs,
}

/// Runs a microphone until SIGINT/SIGTERM (or prints the devices, with `--list`).
pub async fn run(args: MicArgs) -> Result<()> {
    if args.list {
        return device::print_list();
    }
    // Sources are opened and checked before joining the rig: a bad file or
    // a missing device is one error line, not an agent that came and went.
    if let Some(path) = &args.wav {
        let clip = wav::Clip::open(path)?;
        let agent = start(&args, "wav", clip.sample_rate_hz()).await?;
        agent.calibrate("file", path.display());
        let audio = audio_stream(&agent).await?;
        serve_free_running(
            &agent,
            wav::play(&audio, &clip, args.repeat),
            &mut StatusOnly,
        )
        .await?;
        return Ok(agent.close().await?);
    }
    if let Some(name) = &args.device {
        let source = device::Source::open(name, args.sample_rate_hz, args.channels)?;
        let started = source.start()?;
        let agent = start(&args, "cpal", source.sample_rate_hz()).await?;
        let audio = audio_stream(&agent).await?;
        let capture = device::capture(&agent, &audio, source, started);
        serve_free_running(&agent, capture, &mut StatusOnly).await?;
        return Ok(agent.close().await?);
    }
    anyhow::ensure!(
        args.sample_rate_hz.is_multiple_of(CHUNKS_PER_S) && args.sample_rate_hz > 0,
        "--sample-rate-hz {} is not a positive multiple of {CHUNKS_PER_S}",
        args.sample_rate_hz
    );
    let agent = start(&args, "sim", args.sample_rate_hz).await?;
    let audio = audio_stream(&agent).await?;
    sim::serve(&agent, &args, audio).await?;
    Ok(agent.close().await?)
}

/// Joins the rig as a microphone with `backend` behind it.
async fn start(args: &MicArgs, backend: &str, sample_rate_hz: u32) -> Result<Agent> {
    let agent = Agent::start(&args.connect, &args.name, "microphone", backend).await?;
    agent.calibrate("sample_rate_hz", sample_rate_hz);
    agent.calibrate("mount", format!("{:?}", args.mount).to_lowercase());
    Ok(agent)
}

/// The microphone's one stream: audio never drops.
async fn audio_stream(agent: &Agent) -> pwf_agent::Result<Stream<AudioChunk>> {
    agent
        .stream::<AudioChunk>(
            "audio",
            StreamSpec {
                rate_hz: f64::from(CHUNKS_PER_S),
                units: "PCM, full scale 1",
                lossless: true,
            },
        )
        .await
}
