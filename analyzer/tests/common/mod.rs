//! What the reference-agreement tests share: the interop venv's Python
//! (failing loudly without it), its scripts, and deterministic test data.
#![allow(dead_code)] // each test binary uses its own part of this module

use std::path::PathBuf;
use std::process::Command;

/// The venv's Python, checked to import `module`.
pub fn python_with(module: &str) -> PathBuf {
    let venv = std::env::var_os("PWF_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(std::env::var("HOME").unwrap()).join(".cache/pwf-venv"));
    let python = venv.join("bin/python");
    let ok = Command::new(&python)
        .args(["-c", &format!("import {module}")])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "{} lacks {module}: run .ci/run, which creates the venv",
        python.display()
    );
    python
}

/// A script of `python/tests/`.
pub fn script(name: &str) -> PathBuf {
    // At run time, as `cargo test` says: clones share one target directory.
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("../python/tests")
        .join(name)
}

/// Deterministic uniform numbers in [-0.5, 0.5) from a 64-bit LCG.
pub fn uniform(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

/// A scratch directory for one test run.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pwf-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
