//! The simulated contact microphone agent: `audio` in 10 ms chunks of f32
//! PCM at 48 kHz, synthesised from the contact physics of the scene
//! (see [`crate::world::sound`]).

use anyhow::Result;
use pwf_protocol::messages::{AudioChunk, SampleFormat};

use crate::connect::ConnectArgs;
use crate::runtime::{Agent, Stream, StreamSpec};
use crate::sim::{self, Grid, SimAgent, SimArgs, SimState};
use crate::world::sound::{self, Mount, PlacedCue};

/// Chunks per second: 10 ms chunks.
pub const CHUNKS_PER_S: u32 = 100;

/// Where the microphone is mounted (what it hears loudest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MountArg {
    /// Under the cutting board.
    Board,
    /// On the gripper.
    Hand,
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
    /// Sample rate, Hz; a multiple of 100 so chunks are whole frames.
    #[arg(long, default_value_t = 48_000)]
    pub sample_rate_hz: u32,
    #[command(flatten)]
    pub connect: ConnectArgs,
    #[command(flatten)]
    pub sim: SimArgs,
}

struct SimMic {
    audio: Stream<AudioChunk>,
    mount: Mount,
    rate_hz: u32,
    epoch_ns: i64,
    /// Chunk k is complete at epoch + (k+1)·10 ms.
    chunk_ends: Grid,
    cues: Vec<PlacedCue>,
    cue_origin_ns: Option<i64>,
}

impl SimAgent for SimMic {
    async fn on_tick(&mut self, state: &SimState, _from: i64, to_ns: i64) -> Result<()> {
        if let Some((phase, plan)) = state.plan() {
            if self.cue_origin_ns != Some(phase.start_ns) {
                let origin_s = (phase.start_ns - self.epoch_ns) as f64 * 1e-9;
                self.cues.extend(PlacedCue::from_plan(plan, origin_s));
                self.cue_origin_ns = Some(phase.start_ns);
            }
        }
        let frames = (self.rate_hz / CHUNKS_PER_S) as usize;
        let mut pcm = vec![0.0f32; frames];
        for (k, _) in self.chunk_ends.take_until(to_ns) {
            let first_frame = k * frames as u64;
            let t_first_ns = self.epoch_ns + (k as i64) * 1_000_000_000 / i64::from(CHUNKS_PER_S);
            let now_s = (t_first_ns - self.epoch_ns) as f64 * 1e-9;
            self.cues.retain(|c| c.span_s().1 >= now_s);
            sound::render(
                &mut pcm,
                first_frame,
                self.rate_hz,
                state.seed(),
                self.mount,
                &self.cues,
            );
            let chunk = AudioChunk {
                sample_rate_hz: self.rate_hz,
                channels: 1,
                format: SampleFormat::F32le,
                first_frame,
                data: pcm.iter().flat_map(|x| x.to_le_bytes()).collect(),
            };
            self.audio.publish(t_first_ns, &chunk).await?;
        }
        Ok(())
    }
}

/// Runs a simulated contact microphone until SIGINT/SIGTERM.
pub async fn run(args: MicArgs) -> Result<()> {
    anyhow::ensure!(
        args.sample_rate_hz % CHUNKS_PER_S == 0 && args.sample_rate_hz > 0,
        "--sample-rate-hz {} is not a positive multiple of {CHUNKS_PER_S}",
        args.sample_rate_hz
    );
    let agent = Agent::start(&args.connect, &args.name, "microphone", "sim").await?;
    agent.calibrate("sample_rate_hz", args.sample_rate_hz);
    agent.calibrate("mount", format!("{:?}", args.mount).to_lowercase());
    let audio = agent
        .stream::<AudioChunk>(
            "audio",
            StreamSpec {
                rate_hz: f64::from(CHUNKS_PER_S),
                units: "f32 PCM, full scale 1",
                lossless: true,
            },
        )
        .await?;
    let epoch_ns = args.sim.epoch_ns;
    let mic = SimMic {
        audio,
        mount: match args.mount {
            MountArg::Board => Mount::Board,
            MountArg::Hand => Mount::Hand,
        },
        rate_hz: args.sample_rate_hz,
        epoch_ns,
        chunk_ends: Grid::new(
            epoch_ns + 1_000_000_000 / i64::from(CHUNKS_PER_S),
            CHUNKS_PER_S,
        ),
        cues: Vec::new(),
        cue_origin_ns: None,
    };
    sim::serve(&agent, &args.sim, true, mic).await?;
    agent.close().await
}
