//! Shared by the end-to-end test files: where the binary and the repository are.

use std::path::PathBuf;

/// The `uapa` binary cargo built beside this test (`target/<profile>/uapa`).
pub fn bin() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    // target/<profile>/deps/<test>-<hash> → target/<profile>/uapa
    let bin = exe
        .parent()
        .and_then(|d| d.parent())
        .map(|d| d.join("uapa"))
        .expect("target dir");
    assert!(
        bin.exists(),
        "{} is missing: run `cargo build -p uapa` (make test does) before these tests",
        bin.display()
    );
    bin
}

/// The repository root.
#[allow(dead_code)] // not every test file needs it
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}
