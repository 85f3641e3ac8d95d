//! `pwf bench world`: what the simulated world costs per frame and per
//! chunk, against the encoding each frame goes through anyway (the
//! camera's JPEG encoder) and against real time. The world renders every
//! slice as its own item under a key light; this says whether the side
//! camera or the overhead capture could become a rig's bottleneck.

use std::time::Instant;

use anyhow::Result;
use pwf_agents::camera::encode_jpeg;
use pwf_agents::world::catalog;
use pwf_agents::world::plan::ActionPlan;
use pwf_agents::world::render::{self, SideRenderer};
use pwf_agents::world::sound::{self, Mount, PlacedCue};
use pwf_protocol::messages::Action;

use super::{median, BenchArgs};

/// Seconds per call of `work`, the median of `runs` calls.
fn per_call(runs: usize, mut work: impl FnMut(usize)) -> f64 {
    median(
        (0..runs)
            .map(|i| {
                let start = Instant::now();
                work(i);
                start.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Runs `pwf bench world` and prints its table.
pub fn run(args: &BenchArgs) -> Result<()> {
    let runs = ((40.0 * args.scale).round() as usize).max(3);
    let foods = catalog::raw_foods();
    let trial_of = |i: usize| catalog::trial(&foods[i % foods.len()], 1 + (i % 10) as u8, 0);
    let overhead = per_call(runs, |i| {
        std::hint::black_box(render::overhead(1, &trial_of(i), false, 640, 480));
    });
    let (frame, _) = render::overhead(1, &trial_of(0), false, 640, 480);
    let overhead_jpeg = per_call(runs, |_| {
        std::hint::black_box(encode_jpeg(&frame).expect("a frame encodes"));
    });
    let side = SideRenderer::new(1, 1280, 720);
    let trial = trial_of(3);
    let grasp = ActionPlan::new(1, &trial, Action::Grasp);
    let side_frame = |i: usize| side.render(1, i as u64, Some(&trial), &grasp.at(i as f64 / 30.0));
    let side_s = per_call(runs * 4, |i| {
        std::hint::black_box(side_frame(i));
    });
    let side_image = side_frame(0);
    let side_jpeg = per_call(runs * 4, |_| {
        std::hint::black_box(encode_jpeg(&side_image).expect("a frame encodes"));
    });
    let push = ActionPlan::new(1, &trial, Action::Push);
    let cues = PlacedCue::from_plan(&push, 0.0);
    let mut pcm = vec![0.0f32; 480];
    let chunks = (push.duration_s() * 100.0) as usize;
    let chunk = per_call(runs * 4, |i| {
        sound::render(
            &mut pcm,
            (i % chunks * 480) as u64,
            48_000,
            1,
            Mount::Hand,
            &cues,
        );
        std::hint::black_box(&pcm);
    });
    println!("| work | per call | baseline (same run) | ratio | real-time budget |");
    println!("|---|---|---|---|---|");
    println!(
        "| overhead capture, 640×480 RGB + depth | {:.2} ms | JPEG encode of it: {:.2} ms | {:.1}× | 2 captures a trial |",
        overhead * 1e3,
        overhead_jpeg * 1e3,
        overhead / overhead_jpeg
    );
    println!(
        "| side frame, 1280×720 | {:.2} ms | JPEG encode of it: {:.2} ms | {:.1}× | 33.3 ms at 30 fps |",
        side_s * 1e3,
        side_jpeg * 1e3,
        side_s / side_jpeg
    );
    println!(
        "| microphone chunk, 10 ms at 48 kHz, during a push | {:.1} µs | real time: 10 000 µs | {:.4}× | |",
        chunk * 1e6,
        chunk / 0.010
    );
    Ok(())
}
