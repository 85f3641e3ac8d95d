//! The same seed gives the same data at any rig-clock speed.

use crate::common::*;

#[test]
fn same_seed_gives_identical_bodies_at_real_time_and_at_max_speed() {
    let dir = scratch("determinism");
    let protocol = |speed: &'static str| {
        [
            "--foods", "cucumber", "--slices", "4", "--trials", "1", "--seed", "7", "--speed",
            speed,
        ]
    };
    // The embedded rig: no zenohd, its own endpoint on 127.0.0.1.
    rig_up(&dir.join("real-time"), &protocol("1"), None);
    rig_up(&dir.join("max"), &protocol("max"), None);
    let slow = payloads(&read(&dir.join("real-time/lab1.mcap")));
    let fast = payloads(&read(&dir.join("max/lab1.mcap")));
    let world_topics: Vec<&str> = SIM_TOPICS
        .into_iter()
        .filter(|t| *t != CLOCK_OFFSETS_TOPIC)
        .collect();
    assert_eq!(
        slow.keys().map(String::as_str).collect::<Vec<_>>(),
        world_topics
    );
    for (topic, bodies) in &slow {
        assert_eq!(bodies.len(), fast[topic].len(), "{topic}: counts differ");
        let first_difference = bodies.iter().zip(&fast[topic]).position(|(a, b)| a != b);
        assert_eq!(first_difference, None, "{topic}: payloads differ");
    }
}

#[test]
fn a_different_seed_gives_different_data() {
    let dir = scratch("seeds");
    let protocol = |seed: &'static str| {
        [
            "--foods", "cucumber", "--slices", "4", "--trials", "1", "--seed", seed, "--speed",
            "max",
        ]
    };
    rig_up(&dir.join("a"), &protocol("7"), None);
    rig_up(&dir.join("b"), &protocol("8"), None);
    let a = payloads(&read(&dir.join("a/lab1.mcap")));
    let b = payloads(&read(&dir.join("b/lab1.mcap")));
    assert_ne!(a["pwf/lab1/mic-board/audio"], b["pwf/lab1/mic-board/audio"]);
    assert_ne!(a["pwf/lab1/arm/state"], b["pwf/lab1/arm/state"]);
}
