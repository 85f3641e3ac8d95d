//! Hostile samples and commands through the code that handles them, past
//! the decoder (whose own fuzz test is `protocol/tests/decode_fuzz.rs`):
//! mutated payloads of every kind a peer can publish go through the
//! recorder's write path (decoding, per-publisher accounting, Foxglove
//! views), the analyzer's trial collector and feature extraction, and the
//! simulated agents' checks of skills and ticks with the planning behind
//! them. None may panic; the recorder accounts for every input.

#[path = "../protocol/tests/examples/mod.rs"]
#[allow(dead_code)] // the protocol tests' examples: not every one is used here
mod examples;

use std::sync::Mutex;

use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::messages::{
    Action, ArmState, AudioChunk, Command, Image, ImageEncoding, Message, SimTick, TrialKind,
};
use pwf_protocol::Sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mutated inputs per handler.
const INPUTS: u64 = 1_000_000;

/// A seed payload: its key, schema and valid bytes.
struct Seed {
    key: &'static str,
    schema: String,
    bytes: Vec<u8>,
}

fn seed<T: Message>(key: &'static str, sample: &Sample<T>) -> Seed {
    Seed {
        key,
        schema: T::wire_schema(),
        bytes: codec::encode(sample),
    }
}

/// A 16-bit grey PNG, as the overhead camera's depth: the one image a
/// Foxglove view decodes.
fn depth_png() -> Sample<Image> {
    let depth = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(8, 4, |x, y| {
        image::Luma([(x * 100 + y) as u16])
    });
    let mut data = Vec::new();
    depth
        .write_to(
            &mut std::io::Cursor::new(&mut data),
            image::ImageFormat::Png,
        )
        .unwrap();
    Sample {
        seq: 0,
        t_ns: 1,
        body: Image {
            width: 8,
            height: 4,
            encoding: ImageEncoding::Png,
            frame_id: "cam-overhead_depth".into(),
            data,
        },
    }
}

/// The samples a rig's streams carry, on their keys.
fn stream_seeds() -> Vec<Seed> {
    let mut rgb = examples::image();
    rgb.body.encoding = ImageEncoding::Rgb8;
    rgb.body.data = vec![7; 4 * 2 * 3];
    vec![
        seed("pwf/lab1/arm/state", &examples::arm_state()),
        seed("pwf/lab1/mic-board/audio", &examples::audio()),
        seed("pwf/lab1/mic-hand/audio", &examples::audio()),
        seed("pwf/lab1/events", &examples::event()),
        seed("pwf/lab1/cam-overhead/depth", &examples::image()),
        seed("pwf/lab1/cam-overhead/depth", &depth_png()),
        seed("pwf/lab1/cam-side/color", &rgb),
    ]
}

fn mutated<'a>(rng: &mut ChaCha8Rng, seeds: &'a [Seed]) -> (&'a Seed, Vec<u8>) {
    let seed = &seeds[rng.random_range(0..seeds.len())];
    (seed, examples::mutate(rng, &seed.bytes))
}

#[test]
fn mutated_samples_through_the_recorders_write_path_are_written_or_counted() {
    use pwf_recorder::write_path::{prepare, Received};
    let seeds = stream_seeds();
    let mut rng = ChaCha8Rng::seed_from_u64(0x7ec0);
    let stats = Mutex::default();
    let mut written = 0u64;
    for i in 0..INPUTS {
        let (seed, payload) = mutated(&mut rng, &seeds);
        let received = Received {
            key: seed.key.to_owned(),
            publisher: format!("peer-{}", i % 3),
            encoding: format!("{};{}", codec::ENCODING, seed.schema),
            payload,
            log_time_ns: i as i64,
        };
        if prepare(&stats, received, true).is_some() {
            written += 1;
        }
    }
    let stats = stats.into_inner().unwrap();
    let (mut received, mut refused) = (0, 0);
    for (key, s) in &stats {
        received += s.received;
        refused += s.duplicates + s.malformed;
        // Gaps are kept as ranges: absurd seq jumps cost a range, not
        // memory per missing sample.
        assert!(
            s.gap_ranges().len() as u64 <= s.received + 1,
            "{key}: {} gap ranges for {} samples",
            s.gap_ranges().len(),
            s.received
        );
    }
    assert_eq!(received + refused, INPUTS, "every input accounted for");
    assert_eq!(received, written, "every sample received is written");
    assert!(
        written > 0 && refused > 0,
        "{written} written, {refused} refused"
    );
}

#[test]
fn mutated_trials_through_the_analyzers_collector_and_features_never_panic() {
    use pwf_analyzer::features::{Extractor, FeatureConfig};
    use pwf_analyzer::sources::{Source, Sources};
    use pwf_analyzer::trial::Collector;
    use pwf_protocol::messages::{Event, EventKind};
    let sources = Sources {
        arm: pwf_protocol::keys::AgentName::new("arm").unwrap(),
        mics: vec!["mic-board".into(), "mic-hand".into()],
        cut_mics: vec!["mic-board".into()],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0xa1a1);
    let mut collector = Collector::new(sources);
    let mut extractor = Extractor::new(FeatureConfig {
        mfcc: Default::default(),
        pca: None,
        cut_pca: None,
    });
    let (mut fed, mut computed) = (0u64, 0u64);
    // Each round is a genuine trial (its events) whose push the mutated
    // arm states and audio fall into; then every trial heard of (hostile
    // events make others) is handed out and its features computed.
    const PER_TRIAL: u64 = 500;
    for round in 0..INPUTS / PER_TRIAL {
        let base = round as i64 * 10_000_000_000;
        let trial = pwf_protocol::messages::Trial {
            id: format!("apple/s01/t{round}"),
            food: "apple".into(),
            cut_trial: None,
            ..examples::trial()
        };
        let event = |kind, action, t_ns| Sample {
            seq: 0,
            t_ns,
            body: Event {
                kind,
                trial: Some(trial.clone()),
                action,
                detail: None,
            },
        };
        collector.event(&event(EventKind::TrialStart, None, base));
        collector.event(&event(
            EventKind::ActionStart,
            Some(Action::Push),
            base + 100_000_000,
        ));
        let mut arm = examples::arm_state();
        let mut audio = examples::audio();
        let mut hostile_event = examples::event();
        for i in 0..PER_TRIAL {
            let t_ns = base + 100_000_000 + i as i64 * 1_000_000;
            arm.t_ns = t_ns;
            audio.t_ns = t_ns;
            hostile_event.t_ns = t_ns;
            let (key, source, schema, bytes) = match rng.random_range(0..4) {
                0 => (
                    "arm",
                    Source::Arm,
                    ArmState::wire_schema(),
                    codec::encode(&arm),
                ),
                1 => (
                    "events",
                    Source::Events,
                    Event::wire_schema(),
                    codec::encode(&hostile_event),
                ),
                mic => {
                    let mic = if mic == 2 { "mic-board" } else { "mic-hand" };
                    (
                        mic,
                        Source::Mic(mic.into()),
                        AudioChunk::wire_schema(),
                        codec::encode(&audio),
                    )
                }
            };
            let payload = examples::mutate(&mut rng, &bytes);
            if let Ok(sample) = AnySample::decode(&schema, &payload) {
                collector
                    .feed(&source, "peer", sample)
                    .unwrap_or_else(|e| panic!("{key}: {e}"));
                fed += 1;
            }
        }
        collector.event(&event(
            EventKind::ActionEnd,
            Some(Action::Push),
            base + 900_000_000,
        ));
        collector.event(&event(EventKind::TrialEnd, None, base + 1_000_000_000));
        for window in collector.take_complete_windows() {
            extractor.work_ahead(&window);
        }
        let mut trials = collector.take_complete();
        for id in collector.waiting() {
            trials.extend(collector.take_now(&id));
        }
        for trial in &trials {
            extractor.compute(trial);
            computed += 1;
        }
    }
    assert!(fed > INPUTS / 100, "only {fed} samples fed");
    assert!(computed >= INPUTS / PER_TRIAL, "{computed} trials computed");
    eprintln!("analyzer: {fed} mutated samples fed, {computed} trials computed");
}

#[test]
fn mutated_skills_and_ticks_are_refused_or_planned_by_the_simulated_agents() {
    use pwf_agents::sim::{Plan, SimArgs, SimState};
    use pwf_agents::world::catalog;
    let mut rng = ChaCha8Rng::seed_from_u64(0x5111);
    let args = SimArgs {
        seed: 1,
        epoch_ns: 0,
    };
    let mut commands: Vec<Vec<u8>> = examples::commands().iter().map(codec::encode).collect();
    let mut playable = examples::trial();
    playable.food = "apple".into();
    for cut in [false, true] {
        let trial = pwf_protocol::messages::Trial {
            kind: if cut { TrialKind::Cut } else { TrialKind::Play },
            ..playable.clone()
        };
        commands.push(codec::encode(&Command::Skill {
            action: if cut { Action::Cut } else { Action::Push },
            trial,
            start_ns: 0,
            goal: format!("fuzz/{cut}"),
        }));
    }
    let mut tick = examples::sim_tick();
    if let Some(scene) = &mut tick.body.scene {
        scene.trial = playable.clone();
    }
    let ticks = [
        codec::encode(&tick.body),
        codec::encode(&examples::sim_tick().body),
    ];
    let (mut planned, mut refused) = (0u64, 0u64);
    for i in 0..INPUTS / 10 {
        if i % 2 == 0 {
            let pick = rng.random_range(0..commands.len());
            let bytes = examples::mutate(&mut rng, &commands[pick]);
            let Ok(command) = codec::decode_message::<Command>(&bytes) else {
                continue;
            };
            let (Command::Skill { trial, action, .. } | Command::Capture { trial, action, .. }) =
                command
            else {
                continue;
            };
            match catalog::check_simulable(&trial) {
                Ok(()) => {
                    let _ = Plan::new(args.seed, &trial, action);
                    planned += 1;
                }
                Err(_) => refused += 1,
            }
        } else {
            let pick = rng.random_range(0..ticks.len());
            let bytes = examples::mutate(&mut rng, &ticks[pick]);
            let Ok(tick) = codec::decode_message::<SimTick>(&bytes) else {
                continue;
            };
            let mut state = SimState::new(&args);
            match state.check(&tick) {
                Ok(()) => {
                    state.advance(&tick);
                    planned += 1;
                }
                Err(_) => refused += 1,
            }
        }
    }
    assert!(
        planned > 0 && refused > 0,
        "{planned} planned, {refused} refused"
    );
    // A trial that names a food the catalog lacks is refused, with the food.
    let unknown = pwf_protocol::messages::Trial {
        food: "banana split".into(),
        ..playable
    };
    let why = catalog::check_simulable(&unknown).unwrap_err();
    assert!(why.contains("banana split"), "{why}");
}
