//! One realistic value of every message type, and hostile edits of their
//! bytes, shared by the protocol tests and the root's handler fuzz
//! (`tests/handlers_fuzz.rs`, which includes this file by path).

use pwf_protocol::messages::*;
use pwf_protocol::Sample;

pub fn trial() -> Trial {
    Trial {
        id: "bell-pepper/s03/t1".into(),
        kind: TrialKind::Play,
        cut_trial: Some("bell-pepper/s03/cut".into()),
        food: "bell pepper".into(),
        cooked: false,
        slice_type: 3,
        trial: 1,
        hardness: Hardness::Medium,
        juiciness: Juiciness::Juicy,
        thickness_mm: 12.5,
        angle_deg: -15.0,
        in_hand: false,
    }
}

pub fn arm_state() -> Sample<ArmState> {
    Sample {
        seq: 41,
        t_ns: 1_700_000_000_123_456_789,
        body: ArmState {
            joint_position_rad: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            joint_velocity_rad_s: [0.01; 7],
            joint_torque_nm: [-1.5, 2.0, 0.3, 4.1, 0.0, 0.2, 0.1],
            ee_position_m: [0.5, 0.0, 0.031],
            ee_orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
            wrench: [0.1, -0.2, 9.99, 0.0, 0.01, 0.0],
            gripper_width_m: 0.08,
            gripper_force_n: 0.0,
        },
    }
}

pub fn image() -> Sample<Image> {
    Sample {
        seq: 2,
        t_ns: 5,
        body: Image {
            width: 4,
            height: 2,
            encoding: ImageEncoding::Mono16,
            frame_id: "cam-overhead_depth".into(),
            data: (0..16).collect(),
        },
    }
}

pub fn audio() -> Sample<AudioChunk> {
    Sample {
        seq: 7,
        t_ns: 6,
        body: AudioChunk {
            sample_rate_hz: 48_000,
            channels: 1,
            format: SampleFormat::F32le,
            first_frame: 3360,
            data: [0.5f32, -0.25, 0.0]
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        },
    }
}

pub fn event() -> Sample<Event> {
    Sample {
        seq: 3,
        t_ns: 7,
        body: Event {
            kind: EventKind::ActionStart,
            trial: Some(trial()),
            action: Some(Action::Grasp),
            detail: Some("until 60 N".into()),
        },
    }
}

pub fn trial_features() -> Sample<TrialFeatures> {
    Sample {
        seq: 5,
        t_ns: 9,
        body: TrialFeatures {
            trial: trial(),
            windows: vec![ActionWindow {
                action: Action::Push,
                start_ns: 1,
                end_ns: 2,
            }],
            z_f_m: Some(0.0121),
            delta_z_m: Some(0.0004),
            w_g_m: None,
            a_play_mics: vec!["mic-board".into()],
            n_mfcc: 1,
            a_play: Some(vec![-1.5, 0.25, 2.0, 0.5, -3.0, 0.75]),
            a_play_pca: None,
            a_cut_mics: Vec::new(),
            a_cut: None,
            a_cut_pca: None,
            missing: vec![MissingFeature {
                feature: "w_g".into(),
                reason: "the grasp never reached 60 N".into(),
            }],
        },
    }
}

pub fn embedding() -> Sample<Embedding> {
    Sample {
        seq: 2,
        t_ns: 11,
        body: Embedding {
            metric: "A_play+P".into(),
            camera: "cam-overhead".into(),
            image_seq: 7,
            trunk: "efficientnet-lite0".into(),
            input_size: 160,
            values: vec![0.5, -1.25, 3.0],
            inference_ms: 31.5,
        },
    }
}

pub fn trial_predictions() -> Sample<TrialPredictions> {
    Sample {
        seq: 1,
        t_ns: 11,
        body: TrialPredictions {
            trial: trial(),
            image_seq: 7,
            predictions: vec![Prediction {
                task: "hardness".into(),
                metric: "P".into(),
                class: "hard".into(),
                probability: 0.875,
            }],
        },
    }
}

pub fn agent_info() -> Sample<AgentInfo> {
    Sample {
        seq: 0,
        t_ns: 8,
        body: AgentInfo {
            name: "mic-board".into(),
            kind: "microphone".into(),
            backend: "sim".into(),
            version: "0.1.0".into(),
            host: "rig-pc".into(),
            pid: 4242,
            session: "2fa1c0de".into(),
            streams: vec![StreamInfo {
                key: "pwf/lab1/mic-board/audio".into(),
                schema: "pwf.AudioChunk/1".into(),
                rate_hz: 100.0,
                units: "f32 PCM".into(),
                lossless: true,
                published: 12,
                json_schema: None,
            }],
            inputs: Vec::new(),
            calibration: [("gain_db".to_string(), "0".to_string())].into(),
        },
    }
}

pub fn sim_tick() -> Sample<SimTick> {
    Sample {
        seq: 9,
        t_ns: 10,
        body: SimTick {
            until_ns: 10,
            scene: Some(Scene {
                trial: trial(),
                phase: Some(ActionPhase {
                    action: Action::Push,
                    start_ns: 3,
                }),
            }),
        },
    }
}

pub fn commands() -> Vec<Command> {
    vec![
        Command::Skill {
            action: Action::Push,
            trial: trial(),
            start_ns: 11,
            goal: "conductor/1f2e/1".into(),
        },
        Command::Capture {
            trial: trial(),
            action: Action::CaptureAfter,
            t_ns: 12,
            goal: "conductor/1f2e/2".into(),
        },
        Command::Status,
        Command::Result {
            goal: "conductor/1f2e/1".into(),
        },
        Command::Cancel {
            goal: "conductor/1f2e/1".into(),
        },
        Command::Stop,
        Command::Resume,
    ]
}

pub fn clock_offset() -> Sample<ClockOffset> {
    Sample {
        seq: 4,
        t_ns: 1_767_225_600_000_000_000,
        body: ClockOffset {
            agent: "mic-board".into(),
            offset_ns: 250_000_123,
            rtt_ns: 180_000,
            exchanges: 8,
        },
    }
}

/// `seed` with 1 to 4 hostile edits: flipped bits, random bytes, a cut,
/// an inserted byte, or a huge CBOR length that tries to make a decoder
/// allocate.
pub fn mutate(rng: &mut impl rand::Rng, seed: &[u8]) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        match rng.random_range(0..5) {
            0 if !bytes.is_empty() => {
                let i = rng.random_range(0..bytes.len());
                bytes[i] ^= 1 << rng.random_range(0..8);
            }
            1 if !bytes.is_empty() => {
                let i = rng.random_range(0..bytes.len());
                bytes[i] = rng.random();
            }
            2 => bytes.truncate(rng.random_range(0..=bytes.len())),
            3 => {
                let i = rng.random_range(0..=bytes.len());
                bytes.insert(i, rng.random());
            }
            _ => {
                // A huge definite length: tries to make the decoder allocate.
                let i = rng.random_range(0..=bytes.len());
                bytes.splice(i..i, [0x5b, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xf0]);
            }
        }
    }
    bytes
}
