//! Integration scenarios of the `steer` package (one test binary; one module per scenario).
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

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
mod tracking;
