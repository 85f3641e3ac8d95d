//! A researcher's laptop taps the live rig: pwf's Python package and
//! `pwf tap`, both through zenohd; and the Python package's own tests.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use crate::common::*;

#[test]
fn the_python_packages_own_suite_passes() {
    let suite = python_script("");
    let out = Command::new(python())
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(&suite)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "pytest failed:\n{said}");
    // Every test ran: none was skipped or deselected.
    let summary = said.lines().last().unwrap_or_default();
    assert!(
        summary.contains(" passed") && !summary.contains("skipped"),
        "{summary}"
    );
}

#[test]
fn pythons_tap_decodes_live_samples_through_the_router() {
    let dir = scratch("python-tap");
    let zenohd = Zenohd::start();
    let mut tap = Command::new(python())
        .arg(python_script("tap_live.py"))
        .args([&zenohd.endpoint, "2000", "200"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(tap.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "subscribed");
    rig_up(
        &dir,
        &[
            "--foods", "banana", "--slices", "2", "--trials", "1", "--speed", "max",
        ],
        Some(&zenohd.endpoint),
    );
    let report = lines
        .next()
        .expect("the Python tap printed nothing")
        .unwrap();
    assert!(tap.wait().unwrap().success());
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["problems"], serde_json::json!([]), "{report}");
    assert!(
        report["counts"]["pwf/lab1/arm/state"].as_u64().unwrap() >= 2000,
        "{report}"
    );
    assert!(
        report["counts"]["pwf/lab1/mic-board/audio"]
            .as_u64()
            .unwrap()
            >= 100,
        "{report}"
    );
}

#[test]
fn pwf_tap_prints_decoded_samples_with_rate_and_gap_statistics() {
    let dir = scratch("pwf-tap");
    let zenohd = Zenohd::start();
    let tap = pwf()
        .args([
            "tap",
            "pwf/lab1/arm/state",
            "--count",
            "3000",
            "--duration-s",
            "120",
        ])
        .args(on_router(&zenohd.endpoint))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drain the tap's output while the rig runs, as a terminal would.
    let reader = std::thread::spawn(move || tap.wait_with_output().unwrap());
    std::thread::sleep(std::time::Duration::from_secs(1));
    rig_up(
        &dir,
        &[
            "--foods", "banana", "--slices", "2", "--trials", "1", "--speed", "max",
        ],
        Some(&zenohd.endpoint),
    );
    let output = reader.join().unwrap();
    assert!(
        output.status.success(),
        "pwf tap failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = String::from_utf8_lossy(&output.stdout);
    let decoded = text
        .lines()
        .filter(|l| l.starts_with("pwf/lab1/arm/state #") && l.contains("Fz="))
        .count();
    let odd: Vec<&str> = text
        .lines()
        .filter(|l| !l.contains("Fz="))
        .take(8)
        .collect();
    assert!(
        decoded >= 3000,
        "only {decoded} decoded lines; others: {odd:?}"
    );
    let total = text
        .lines()
        .find(|l| l.starts_with("[total] pwf/lab1/arm/state"))
        .expect("no totals line");
    assert!(
        total.contains("0 gaps") && total.contains("0 malformed"),
        "{total}"
    );
}
