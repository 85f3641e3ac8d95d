//! The CLI as a user meets it: listing live agents, inspecting files, and
//! one clear error line for bad input.

use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::common::*;

#[test]
fn pwf_ls_lists_live_agents_with_their_streams() {
    let zenohd = Zenohd::start();
    let mut mic = spawn_pwf(
        &["agent", "mic", "--name", "mic-board"],
        &zenohd.endpoint,
        Stdio::inherit(),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let listing = loop {
        let output = run_ok(pwf().arg("ls").args(on_router(&zenohd.endpoint)));
        let text = String::from_utf8_lossy(&output.stdout).into_owned();
        if text.contains("mic-board") || Instant::now() > deadline {
            break text;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(
        terminate(&mut mic).code(),
        Some(0),
        "the agent stops cleanly on SIGTERM"
    );
    assert!(listing.contains("mic-board (microphone sim)"), "{listing}");
    assert!(listing.contains("pwf/lab1/mic-board/audio"), "{listing}");
    assert!(listing.contains("pwf.AudioChunk/1"), "{listing}");
}

#[test]
fn pwf_info_shows_channels_counts_rates_and_recorder_counters() {
    let dir = scratch("info");
    rig_up(
        &dir,
        &[
            "--foods", "pear", "--slices", "1", "--trials", "1", "--speed", "max",
        ],
        None,
    );
    let output = run_ok(pwf().arg("info").arg(dir.join("lab1.mcap")));
    let text = String::from_utf8_lossy(&output.stdout);
    let arm = text
        .lines()
        .find(|l| l.starts_with("pwf/lab1/arm/state"))
        .expect("no arm channel line");
    let columns: Vec<&str> = arm.split_whitespace().collect();
    assert_eq!(columns[1], "pwf.ArmState/1");
    assert_eq!(columns[4], "1000.00", "arm rate: {arm}");
    assert_eq!(columns[6], "0", "arm gaps: {arm}");
    assert!(text.contains("recorder counters:"), "{text}");
}

#[test]
fn bad_input_gets_one_clear_error_line() {
    let dir = scratch("bad-input");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "info".into(),
                dir.join("missing.mcap").display().to_string(),
            ],
            "missing.mcap",
        ),
        (
            vec![
                "rig".into(),
                "up".into(),
                "--sim".into(),
                "--foods".into(),
                "durian".into(),
                "--out".into(),
                dir.display().to_string(),
            ],
            "unknown food \"durian\"",
        ),
        (
            vec!["rig".into(), "up".into(), "--foods".into(), "apple".into()],
            "add --sim",
        ),
        (
            vec![
                "features".into(),
                dir.join("missing.mcap").display().to_string(),
                "--out".into(),
                dir.join("features").display().to_string(),
            ],
            "missing.mcap: No such file or directory (os error 2)",
        ),
        (
            vec![
                "agent".into(),
                "analyzer".into(),
                "--mics".into(),
                "Mic!".into(),
            ],
            "invalid agent name \"Mic!\"",
        ),
        (
            vec![
                "tap".into(),
                "pwf/lab1/**".into(),
                "--connect".into(),
                "nonsense".into(),
            ],
            "invalid endpoint \"nonsense\"",
        ),
        // The V4L2 backend (built by the test command's --all-features):
        // no device, and a file that is not one.
        (
            vec![
                "agent".into(),
                "camera".into(),
                "--device".into(),
                "/dev/video-none".into(),
            ],
            "no V4L2 camera at /dev/video-none",
        ),
        (
            vec![
                "agent".into(),
                "camera".into(),
                "--device".into(),
                "/dev/null".into(),
            ],
            "/dev/null is not a V4L2 device",
        ),
    ];
    std::fs::write(dir.join("garbage.mcap"), b"not an mcap file").unwrap();
    let garbage = vec![
        "info".into(),
        dir.join("garbage.mcap").display().to_string(),
    ];
    for (args, needle) in cases
        .into_iter()
        .chain([(garbage, "not a readable MCAP file")])
    {
        let output = pwf().args(&args).stdin(Stdio::null()).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(
            lines.len(),
            1,
            "{args:?} printed more than one line: {stderr}"
        );
        assert!(
            lines[0].starts_with("pwf: ") && lines[0].contains(needle),
            "{args:?}: {stderr}"
        );
        let parts: Vec<&str> = lines[0].split(": ").collect();
        assert!(
            parts.windows(2).all(|w| w[0] != w[1]),
            "{args:?}: a cause is printed twice: {stderr}"
        );
    }
}

#[test]
fn pwf_mfcc_writes_librosa_mfccs_of_a_wav_channel_as_float32_npy() {
    let dir = scratch("mfcc");
    let wav = dir.join("stereo.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 22_050,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut writer = hound::WavWriter::create(&wav, spec).unwrap();
    for n in 0..22_050 {
        let t = n as f64 / 22_050.0;
        let left = 0.5 * (std::f64::consts::TAU * 440.0 * t).sin();
        let right = 0.3 * (std::f64::consts::TAU * (200.0 + 2000.0 * t) * t).sin();
        writer.write_sample((left * 32767.0) as i16).unwrap();
        writer.write_sample((right * 32767.0) as i16).unwrap();
    }
    writer.finalize().unwrap();
    for (flag, which) in [(vec!["--channel", "1"], "1"), (vec!["--mix"], "mix")] {
        let npy = dir.join(format!("out-{which}.npy"));
        run_ok(pwf().arg("mfcc").arg(&wav).arg(&npy).args(&flag));
        let output = run_ok(
            std::process::Command::new(python())
                .arg(python_script("check_mfcc_npy.py"))
                .arg(&wav)
                .arg(&npy)
                .arg(which),
        );
        let diff: f64 = String::from_utf8_lossy(&output.stdout)
            .trim()
            .parse()
            .unwrap();
        // float32 output of values up to a few hundred: ~1e-4 of rounding.
        assert!(diff <= 1e-3, "{which}: max |pwf - librosa| = {diff}");
    }
    let refused = pwf()
        .arg("mfcc")
        .arg(&wav)
        .arg(dir.join("x.npy"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("has 2 channels: pass --channel K (0..1) or --mix"),
        "{stderr}"
    );
}

#[test]
fn ci_runs_the_readme_s_test_command() {
    let readme = std::fs::read_to_string(source_tree().join("README.md")).unwrap();
    let after = readme
        .split_once("Run the tests:")
        .expect("the README says how to run the tests")
        .1;
    let block = after
        .split_once("```sh\n")
        .and_then(|(_, rest)| rest.split_once("```"))
        .expect("a sh block after \"Run the tests:\"")
        .0;
    let ci = std::fs::read_to_string(source_tree().join(".ci/run")).unwrap();
    let ci_commands: Vec<&str> = ci
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    let commands: Vec<&str> = block
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    assert!(!commands.is_empty());
    for command in commands {
        assert!(
            ci_commands.contains(&command),
            ".ci/run does not run the README's `{command}`:\n{ci}"
        );
    }
}
