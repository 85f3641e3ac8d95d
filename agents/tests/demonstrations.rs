//! The shipped slicing demonstrations are exactly what their script writes:
//! nobody edited them by hand, and anyone can make them again.

use std::process::Command;

#[test]
fn the_shipped_demonstrations_are_what_the_script_writes() {
    // At run time, as `cargo test` says: clones share one target directory,
    // and the compile-time path is the clone's that built the binary.
    let manifest_dir = std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    );
    let shipped = manifest_dir.join("data/demonstrations");
    let out = std::env::temp_dir().join(format!("pwf-demonstrations-{}", std::process::id()));
    let status = Command::new("python3")
        .arg(shipped.join("make_demonstrations.py"))
        .arg(&out)
        .status()
        .expect("python3 runs the demonstration script (.ci/run installs Python)");
    assert!(status.success(), "the script failed: {status}");
    for n in 1..=4 {
        let name = format!("stroke_{n}.csv");
        let written = std::fs::read(out.join(&name)).expect("the script writes every stroke");
        let expected = std::fs::read(shipped.join(&name)).expect("every stroke is shipped");
        assert!(
            written == expected,
            "{name} differs from the script's output"
        );
    }
    std::fs::remove_dir_all(&out).unwrap();
}
