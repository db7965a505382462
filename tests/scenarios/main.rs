//! Integration scenarios of steer's command-line tools (one test binary of `steer-cli`; one module
//! per scenario).
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

/// The workspace root, where `data/`, `docs/` and `tests/` are (this test belongs to `apps/cli`).
const WORKSPACE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

mod catheter_observer;
mod cli_matrix;
mod cluster;
mod emns;
mod fuzz;
mod identification;
mod needle_cli;
mod observed;
mod paths;
mod recorded;
mod replay;
mod rig;
mod rig_clients;
mod rig_ros2;
mod tracking;
