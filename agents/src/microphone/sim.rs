//! Simulated contact sound: 10 ms chunks of f32 PCM synthesised from the
//! contact physics of the scene (see [`crate::world::sound`]), published as
//! the rig clock's ticks reach them.

use anyhow::Result;
use pwf_protocol::messages::{AudioChunk, SampleFormat};

use super::{MicArgs, MountArg, CHUNKS_PER_S};
use crate::sim::{self, Plan, SimAgent, SimState};
use crate::world::sound::{self, Mount, PlacedCue};
use pwf_agent::{Agent, Grid, OnCommand, Stream, Window};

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

impl OnCommand for SimMic {}

impl SimAgent for SimMic {
    async fn on_tick(&mut self, state: &SimState, window: Window) -> Result<()> {
        let to_ns = window.to_ns;
        if let Some((phase, plan)) = state.plan() {
            if self.cue_origin_ns != Some(phase.start_ns) {
                let origin_s = (phase.start_ns - self.epoch_ns) as f64 * 1e-9;
                match plan {
                    Plan::Play(plan) => self.cues.extend(PlacedCue::from_plan(plan, origin_s)),
                    Plan::Cut(cut) => self.cues.push(PlacedCue::from_cut(cut.clone(), origin_s)),
                }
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

/// Publishes simulated contact sound on `audio` as the rig clock's ticks
/// advance, until SIGINT/SIGTERM.
pub(super) async fn serve(agent: &Agent, args: &MicArgs, audio: Stream<AudioChunk>) -> Result<()> {
    let epoch_ns = args.sim.epoch_ns;
    let mic = SimMic {
        audio,
        mount: match args.mount {
            MountArg::Board => Mount::Board,
            MountArg::Hand => Mount::Hand,
            MountArg::Knife => Mount::Knife,
            MountArg::Tongs => Mount::Tongs,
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
    sim::serve(agent, &args.sim, true, mic).await
}
