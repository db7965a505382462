//! # steer-test-support
//!
//! Fixtures shared by the test suites of several crates, as a dev-dependency:
//! - [`peer_python`], the interpreter of the independent Python peers (pykalman, pyigtl):
//!   `STEER_PEER_PYTHON`, or the venv `.ci/peers` makes (run here when it is missing). A missing
//!   peer fails the test that asks, loudly; it is never skipped.
//! - [`in_private_network`], which runs a test inside a network namespace of its own with only
//!   the loopback interface, multicast routed to it: where DDS discovers its peers, no packet
//!   can leave the machine.

use std::path::PathBuf;
use std::process::Command;

mod private_network;
pub use private_network::{
    PRIVATE_NETWORK_ENV, UNICAST_HOSTS, in_private_network, in_unicast_network,
    rerun_in_private_network,
};

/// The peers' interpreter.
///
/// # Example
/// ```no_run
/// let python = steer_test_support::peer_python();
/// let out = std::process::Command::new(python).args(["-c", "import pykalman"]).status();
/// assert!(out.is_ok_and(|s| s.success()));
/// ```
#[expect(
    clippy::expect_used,
    reason = "a test helper: a failing peer must stop the test loudly"
)]
pub fn peer_python() -> PathBuf {
    if let Ok(p) = std::env::var("STEER_PEER_PYTHON") {
        return PathBuf::from(p);
    }
    // the workspace root is the first folder above the crate that holds `.ci/peers`
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .map(|dir| dir.join(".ci/peers"))
        .find(|script| script.is_file())
        .expect("no .ci/peers above the crate's folder");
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
