//! `pwf foxglove`, the live bridge: a simulated rig runs behind zenohd,
//! and a Python Foxglove WebSocket client subscribes to the bridge's image
//! and audio channels and decodes what it receives with Foxglove's own
//! protobuf classes.

use std::io::{BufRead, BufReader};
use std::process::Stdio;

use crate::common::*;

/// A child killed when dropped: a failing test leaves no bridge behind.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_foxglove_websocket_client_receives_live_images_and_audio() {
    let dir = scratch("foxglove");
    let zenohd = Zenohd::start();
    let port = free_port();
    let mut bridge = KillOnDrop(
        pwf()
            .args(["foxglove", "--port", &port.to_string()])
            .args(on_router(&zenohd.endpoint))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut announced = String::new();
    BufReader::new(bridge.0.stdout.take().unwrap())
        .read_line(&mut announced)
        .unwrap();
    assert!(
        announced.contains(&format!("ws://127.0.0.1:{port}")),
        "{announced}"
    );
    let mut client = KillOnDrop(
        std::process::Command::new(python())
            .arg(python_script("foxglove_client.py"))
            .args([
                &format!("ws://127.0.0.1:{port}"),
                "20",
                "foxglove.CompressedImage",
                "foxglove.RawAudio",
            ])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut lines = BufReader::new(client.0.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "connected");

    // A real-time trial: the side camera streams, the microphones hear.
    let protocol = [
        "--foods", "apple", "--slices", "1", "--trials", "1", "--speed", "1",
    ];
    rig_up(&dir, &protocol, Some(&zenohd.endpoint));
    let report: serde_json::Value =
        serde_json::from_str(&lines.next().expect("the client printed no report").unwrap())
            .unwrap();
    assert!(client.0.wait().unwrap().success());
    assert_eq!(terminate(&mut bridge.0).code(), Some(0));

    assert_eq!(report["problems"], serde_json::json!([]), "{report}");
    for schema in ["foxglove.CompressedImage", "foxglove.RawAudio"] {
        assert!(
            report["counts"][schema].as_u64().unwrap() >= 20,
            "{schema}: {report}"
        );
    }
    let image = &report["examples"]["foxglove.CompressedImage"];
    assert_eq!(image["format"], "jpeg");
    assert_eq!(image["magic"], "ffd8ff");
    let audio = &report["examples"]["foxglove.RawAudio"];
    assert_eq!(audio["format"], "pcm-s16");
    assert_eq!(audio["sample_rate"], 48_000);
    assert_eq!(audio["frames"], 480);
    eprintln!("Foxglove client received: {}", report["topics"]);
}
