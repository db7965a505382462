//! The interpreter of the independent Python peers (pykalman, pyigtl): `STEER_PEER_PYTHON`, or
//! the venv `.ci/peers` makes (run here when it is missing). A missing peer fails the test that
//! asks, loudly; it is never skipped. Shared by the peer tests of several crates.

use std::path::PathBuf;
use std::process::Command;

/// The peers' interpreter.
#[expect(
    clippy::expect_used,
    reason = "a test helper: a failing peer must stop the test loudly"
)]
pub fn peer_python() -> PathBuf {
    if let Ok(p) = std::env::var("STEER_PEER_PYTHON") {
        return PathBuf::from(p);
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../.ci/peers");
    let out = Command::new("bash")
        .arg(script)
        .output()
        .expect("running .ci/peers");
    assert!(
        out.status.success(),
        "the Python peers could not be installed (.ci/peers): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}
