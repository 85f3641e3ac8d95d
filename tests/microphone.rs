//! Real capture through cpal. The test starts its own PulseAudio server
//! (a null sink, a unix socket), generates a WAV (a 440 Hz tone, then a
//! chirp), plays it into the sink with `paplay --latency-msec=10`, and the
//! microphone agent captures the sink's monitor through cpal, publishing
//! to a recorder behind zenohd. What was recorded must be what was played.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;
use pwf_protocol::codec::AnySample;
use pwf_protocol::messages::AudioChunk;

const RATE: u32 = 48_000;
const TONE_HZ: f64 = 440.0;
const TONE_AMPLITUDE: f64 = 0.5;
const TONE_S: f64 = 2.0;
const CHIRP_S: f64 = 1.0;
const SINK: &str = "pwf_null";

/// A PulseAudio server of the test's own, killed when dropped.
struct PulseServer {
    child: Child,
    dir: PathBuf,
    /// `unix:<socket>`, for `PULSE_SERVER`.
    address: String,
}

impl PulseServer {
    fn start(dir: &Path) -> Self {
        let socket = dir.join("pulse.sock");
        let config = dir.join("pulse.pa");
        std::fs::write(
            &config,
            format!(
                "load-module module-native-protocol-unix socket={} auth-anonymous=1\n\
                 load-module module-null-sink sink_name={SINK} format=float32le rate={RATE} channels=1\n",
                socket.display()
            ),
        )
        .unwrap();
        // At real-time priority, like the player: a mixing thread preempted
        // on this shared machine starves the sink as an underrun does.
        let child = Command::new("chrt")
            .args(["--fifo", "10", "pulseaudio", "-n", "-F"])
            .arg(&config)
            .args(["--daemonize=no", "--exit-idle-time=-1", "--disallow-exit"])
            .env("HOME", dir)
            .env("XDG_RUNTIME_DIR", dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            // Kept with the scratch directory when the test fails.
            .stderr(std::fs::File::create(dir.join("mic.log")).unwrap())
            .spawn()
            .expect("pulseaudio is not installed: .ci/run installs it");
        let server = Self {
            child,
            dir: dir.to_owned(),
            address: format!("unix:{}", socket.display()),
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        while !server.pactl(&["info"]).status.success() {
            assert!(
                Instant::now() < deadline,
                "PulseAudio did not come up within 20 s"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        server
    }

    /// A client command of this server.
    fn client(&self, program: &str) -> Command {
        let mut command = Command::new(program);
        command
            .env("PULSE_SERVER", &self.address)
            .env("HOME", &self.dir)
            .stdin(Stdio::null());
        command
    }

    fn pactl(&self, args: &[&str]) -> Output {
        self.client("pactl")
            .args(args)
            .output()
            .expect("pactl is not installed: .ci/run installs pulseaudio-utils")
    }

    /// Plays a WAV file into the null sink, as the issue says: 10 ms
    /// latency. At real-time priority (the tests run as root): at 10 ms a
    /// player preempted on this shared machine underruns, and the sink
    /// then plays silence into the very signal being measured.
    fn play(&self, wav: &Path) {
        let output = self
            .client("chrt")
            .args(["--fifo", "10", "paplay", "--latency-msec=10", "-d", SINK])
            .arg(wav)
            .output()
            .expect("paplay is not installed: .ci/run installs pulseaudio-utils");
        assert!(output.status.success(), "paplay: {output:?}");
    }
}

/// One PulseAudio test at a time: the tone's measurements need the CPU.
fn one_server_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static ONE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Waits until cpal, through the server, lists the null sink's monitor:
/// a server just started may not answer a new client's probe at once.
fn wait_for_monitor(pulse: &PulseServer) {
    wait_until("cpal listing the null sink's monitor", || {
        let listed = pwf()
            .args(["mic", "--list"])
            .env("PULSE_SERVER", &pulse.address)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        String::from_utf8_lossy(&listed.stdout).contains("pwf_null.monitor")
    });
}

impl Drop for PulseServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The tone's sample `n`: TONE_S of 440 Hz, then CHIRP_S sweeping 200 Hz → 2 kHz.
fn source_sample(n: u32) -> f64 {
    let t = f64::from(n) / f64::from(RATE);
    let phase = if t < TONE_S {
        TONE_HZ * t
    } else {
        let c = t - TONE_S;
        200.0 * c + 0.5 * (1800.0 / CHIRP_S) * c * c
    };
    TONE_AMPLITUDE * (2.0 * std::f64::consts::PI * phase).sin()
}

fn write_source_wav(path: &Path) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: RATE,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut wav = hound::WavWriter::create(path, spec).unwrap();
    for n in 0..(f64::from(RATE) * (TONE_S + CHIRP_S)) as u32 {
        wav.write_sample((source_sample(n) * 32767.0).round() as i16)
            .unwrap();
    }
    wav.finalize().unwrap();
}

/// The frequency of the strongest component of `x` near `guess_hz`,
/// from a Hann-windowed DFT evaluated every 0.01 Hz.
fn peak_frequency(x: &[f32], guess_hz: f64) -> f64 {
    let n = x.len() as f64;
    let windowed: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n).cos();
            f64::from(v) * w
        })
        .collect();
    let power = |f: f64| {
        let step = 2.0 * std::f64::consts::PI * f / f64::from(RATE);
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in windowed.iter().enumerate() {
            let (s, c) = (step * i as f64).sin_cos();
            re += v * c;
            im -= v * s;
        }
        re * re + im * im
    };
    (0..=2000)
        .map(|k| guess_hz - 10.0 + f64::from(k) * 0.01)
        .max_by(|a, b| power(*a).total_cmp(&power(*b)))
        .unwrap()
}

/// Mean frequency of `x` from its sign changes.
fn zero_crossing_hz(x: &[f32]) -> f64 {
    let crossings = x
        .windows(2)
        .filter(|w| (w[0] < 0.0) != (w[1] < 0.0))
        .count();
    crossings as f64 / 2.0 / (x.len() as f64 / f64::from(RATE))
}

/// `x` without the player's underruns: runs of 16 or more samples of
/// silence, which a 440 Hz tone at 0.5 never has (it crosses zero in one
/// sample) but a sink plays when its player falls behind at 10 ms latency
/// on this shared machine. Returns the rest and how many were cut.
fn without_underruns(x: &[f32]) -> (Vec<f32>, usize) {
    let mut kept = Vec::with_capacity(x.len());
    let mut run = Vec::new();
    let mut cut = 0;
    for &v in x {
        if v.abs() < 1e-4 {
            run.push(v);
            continue;
        }
        if run.len() >= 16 {
            cut += run.len();
        } else {
            kept.extend_from_slice(&run);
        }
        run.clear();
        kept.push(v);
    }
    kept.extend(run);
    (kept, cut)
}

/// What the player played, from the first sound to the last, without the
/// sink's underrun silences (a sink pauses the stream, then plays on from
/// where it was, so cutting them restores the played timeline); and how
/// many samples were cut, at most a tenth of the rest or the test fails.
fn played_signal(captured: &[f32]) -> (Vec<f32>, usize) {
    let sound = |v: &f32| v.abs() > 0.05;
    let onset = captured
        .iter()
        .position(sound)
        .expect("the capture holds only silence");
    let end = captured.iter().rposition(sound).expect("a sound");
    let (played, cut) = without_underruns(&captured[onset..=end]);
    assert!(
        cut < played.len() / 10,
        "{cut} samples of silence within {} played",
        played.len()
    );
    (played, cut)
}

fn rms(x: &[f32]) -> f64 {
    (x.iter().map(|&v| f64::from(v) * f64::from(v)).sum::<f64>() / x.len() as f64).sqrt()
}

/// The audio chunks of one topic, with their capture and receive times.
fn chunks(recording: &pwf_recorder::read::Recording, topic: &str) -> Vec<(i64, u64, AudioChunk)> {
    recording
        .messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| match AnySample::decode(&m.schema, &m.data).unwrap() {
            AnySample::AudioChunk(s) => (s.t_ns, m.log_time_ns, s.body),
            other => panic!("{topic} holds {other:?}"),
        })
        .collect()
}

/// A test's capture rig: its own PulseAudio server, the source WAV, a
/// zenohd with a recorder behind it, and the microphone agent capturing
/// the null sink's monitor (named by a part of its name, as a user would),
/// logging into the scratch directory.
struct CaptureRig {
    recorder: Child,
    mic: Child,
    session: zenoh::Session,
    recording: PathBuf,
    wav: PathBuf,
    zenohd: Zenohd,
    pulse: PulseServer,
    _dir: Scratch,
}

impl CaptureRig {
    /// Starts it and waits until the microphone publishes.
    fn start(name: &str) -> Self {
        let dir = scratch(name);
        let pulse = PulseServer::start(&dir);
        wait_for_monitor(&pulse);
        let wav = dir.join("source.wav");
        write_source_wav(&wav);
        let zenohd = Zenohd::start();
        let recording = dir.join("capture.mcap");
        let recorder = start_recorder(&recording, &zenohd.endpoint, "recorder");
        let mic = pwf()
            .args(["mic", "--name", "mic-pa", "--device", "pwf_null.monitor"])
            .args(on_router(&zenohd.endpoint))
            .env("PULSE_SERVER", &pulse.address)
            .stdin(Stdio::null())
            .stderr(std::fs::File::create(dir.join("agent.log")).unwrap())
            .spawn()
            .unwrap();
        let session = zenoh_client(&zenohd.endpoint);
        let rig = Self {
            recorder,
            mic,
            session,
            recording,
            wav,
            zenohd,
            pulse,
            _dir: dir,
        };
        wait_until("the microphone publishing", || rig.published() > 50);
        rig
    }

    /// Chunks the microphone says it has published.
    fn published(&self) -> u64 {
        status(&self.session, "mic-pa")
            .and_then(|c| c.get("pwf/lab1/mic-pa/audio").copied())
            .unwrap_or(0)
    }

    /// Stops the microphone, then the recorder once it holds every chunk
    /// the microphone published; returns the recorded chunks.
    fn stop(&mut self) -> Vec<(i64, u64, AudioChunk)> {
        let sent = self.published();
        assert_eq!(terminate(&mut self.mic).code(), Some(0));
        wait_until("the recorder holding every chunk", || {
            status(&self.session, "recorder")
                .is_some_and(|c| c.get("pwf/lab1/mic-pa/audio").copied().unwrap_or(0) >= sent)
        });
        assert_eq!(terminate(&mut self.recorder).code(), Some(0));
        let chunks = chunks(&read(&self.recording), "pwf/lab1/mic-pa/audio");
        assert!(chunks.len() as u64 >= sent, "{} of {sent}", chunks.len());
        chunks
    }
}

#[test]
fn a_tone_played_into_pulseaudio_is_captured_published_and_recorded_faithfully() {
    let _one = one_server_at_a_time();
    let mut rig = CaptureRig::start("microphone");
    rig.pulse.play(&rig.wav);
    // Silence after the sound: the capture spans about 6 s.
    std::thread::sleep(Duration::from_secs(2));
    let manifest = run_ok(pwf().arg("ls").args(on_router(&rig.zenohd.endpoint)));
    let chunks = rig.stop();

    let listed = String::from_utf8_lossy(&manifest.stdout);
    assert!(
        listed.contains("mic-pa (microphone cpal)")
            && listed.contains("device=pulseaudio:pwf_null.monitor")
            && listed.contains("capture_lost_frames=0"),
        "{listed}"
    );
    let first = &chunks[0].2;
    assert_eq!((first.sample_rate_hz, first.channels), (RATE, 1));
    // Frame indices have no gaps, and capture times only go forward.
    for pair in chunks.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        assert_eq!(b.2.first_frame, a.2.first_frame + a.2.frames() as u64);
        assert!(b.0 > a.0, "capture times went back: {} then {}", a.0, b.0);
    }
    // Capture times keep pace with the wall clock. The null sink runs on
    // the system clock, so its frame count is wall time: stamps must not
    // drift from it by 1 ms per second. And they stay anchored: each chunk
    // reached the recorder soon after its stamp (past the first second's
    // settling), whatever PulseAudio's block sizes did meanwhile.
    let settled: Vec<&(i64, u64, AudioChunk)> = chunks
        .iter()
        .filter(|c| c.0 > chunks[0].0 + 1_000_000_000)
        .collect();
    let (first, last) = (settled[0], settled[settled.len() - 1]);
    let span_s = (last.0 - first.0) as f64 * 1e-9;
    let frames_s = (last.2.first_frame - first.2.first_frame) as f64 / f64::from(RATE);
    let drift_ms_per_s = (span_s - frames_s) * 1e3 / span_s;
    let latency_ms: Vec<f64> = settled
        .iter()
        .map(|c| (c.1 as i64 - c.0) as f64 * 1e-6)
        .collect();
    let (least, most) = latency_ms
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &l| (lo.min(l), hi.max(l)));
    assert!(
        drift_ms_per_s.abs() < 1.0,
        "stamps drifted {drift_ms_per_s:.3} ms/s from the frame count over {span_s:.1} s"
    );
    assert!(
        least > -2.0 && most < 100.0,
        "received {least:.1}..{most:.1} ms after the capture stamps"
    );

    // The tone: where the signal starts, then its frequency and level.
    let samples: Vec<f32> = chunks.iter().flat_map(|c| c.2.samples_f32()).collect();
    let (samples, underrun) = played_signal(&samples);
    let at = |s: f64| (s * f64::from(RATE)) as usize;
    let tone = &samples[at(0.25)..at(TONE_S - 0.25)];
    let frequency = peak_frequency(tone, TONE_HZ);
    let level = rms(tone);
    let expected_rms = TONE_AMPLITUDE / 2f64.sqrt();
    assert!((frequency - TONE_HZ).abs() < 1.0, "tone at {frequency} Hz");
    assert!(
        (level / expected_rms - 1.0).abs() < 0.02,
        "tone RMS {level}, played {expected_rms}"
    );
    // The chirp follows, rising: about 380 Hz, then 1730 Hz, on average
    // over these windows.
    let chirp_start = zero_crossing_hz(&samples[at(TONE_S + 0.05)..at(TONE_S + 0.15)]);
    let chirp_end = zero_crossing_hz(&samples[at(TONE_S + 0.8)..at(TONE_S + 0.9)]);
    assert!(
        (330.0..430.0).contains(&chirp_start) && (1650.0..1810.0).contains(&chirp_end),
        "chirp {chirp_start} Hz → {chirp_end} Hz"
    );
    eprintln!(
        "captured {} chunks: tone {frequency:.2} Hz (played {TONE_HZ}), RMS {level:.4} \
         (played {expected_rms:.4}; {underrun} samples of sink underrun cut), stamps drift {drift_ms_per_s:.4} ms/s over {span_s:.1} s, \
         received {least:.1}..{most:.1} ms after capture",
        chunks.len()
    );
}

/// The manifest entry `key=value` of `agent` as `pwf ls` prints it.
fn listed_entry(endpoint: &str, agent: &str, key: &str) -> Option<u64> {
    let output = run_ok(pwf().arg("ls").args(on_router(endpoint)));
    let listed = String::from_utf8_lossy(&output.stdout).into_owned();
    let (_, after) = listed.split_once(&format!("{agent} ("))?;
    let (_, value) = after.split_once(&format!("{key}="))?;
    value
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

#[test]
fn b_a_device_that_goes_away_is_reopened_when_it_returns_and_its_absence_counted() {
    let _one = one_server_at_a_time();
    let mut rig = CaptureRig::start("microphone-reopen");
    let (pulse, endpoint) = (&rig.pulse, rig.zenohd.endpoint.clone());

    // The sink goes (an interface unplugged) and, 3 s later, comes back.
    let sink = [
        "module-null-sink".to_owned(),
        format!("sink_name={SINK}"),
        "format=float32le".to_owned(),
        format!("rate={RATE}"),
        "channels=1".to_owned(),
    ];
    let unloaded = pulse.pactl(&["unload-module", "module-null-sink"]);
    assert!(unloaded.status.success(), "{unloaded:?}");
    let gone_ns = pwf_protocol::time::now_ns();
    std::thread::sleep(Duration::from_secs(3));
    let args: Vec<&str> = std::iter::once("load-module")
        .chain(sink.iter().map(String::as_str))
        .collect();
    let loaded = pulse.pactl(&args);
    assert!(loaded.status.success(), "{loaded:?}");
    let back_ns = pwf_protocol::time::now_ns();
    wait_until("the microphone reopened", || {
        listed_entry(&endpoint, "mic-pa", "capture_reopens") == Some(1)
    });
    pulse.play(&rig.wav);
    std::thread::sleep(Duration::from_secs(1));
    let lost = listed_entry(&endpoint, "mic-pa", "capture_lost_frames").unwrap();
    let chunks = rig.stop();
    // Nothing captured while the device was away, nothing hidden: chunks
    // never overlap and their stamps only go forward, and the frames the
    // numbering skips are the frames counted as lost.
    let mut skipped = 0;
    for pair in chunks.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let end = a.2.first_frame + a.2.frames() as u64;
        assert!(
            b.2.first_frame >= end,
            "chunks overlap at frame {}",
            b.2.first_frame
        );
        assert!(b.0 > a.0, "capture times went back: {} then {}", a.0, b.0);
        skipped += b.2.first_frame - end;
    }
    assert_eq!(
        skipped, lost,
        "frames skipped in the numbering against those counted"
    );
    let silence = chunks
        .windows(2)
        .map(|p| (p[1].0 - p[0].0, p[0].0))
        .max()
        .unwrap();
    assert!(
        silence.0 > 2_000_000_000 && (gone_ns - 1_000_000_000..back_ns).contains(&silence.1),
        "the longest pause between chunks is {} ms at {}",
        silence.0 / 1_000_000,
        silence.1
    );
    // Captured again after the return: the tone is there, at its pitch.
    let after: Vec<f32> = chunks
        .iter()
        .filter(|c| c.0 > back_ns)
        .flat_map(|c| c.2.samples_f32())
        .collect();
    let (after, _) = played_signal(&after);
    let at = |s: f64| (s * f64::from(RATE)) as usize;
    let frequency = peak_frequency(&after[at(0.25)..at(TONE_S - 0.25)], TONE_HZ);
    assert!((frequency - TONE_HZ).abs() < 1.0, "tone at {frequency} Hz");
    eprintln!(
        "reopened: {} ms without chunks, {lost} frames counted lost, tone {frequency:.2} Hz after",
        silence.0 / 1_000_000
    );
}
