//! # steer-controllers
//!
//! Control laws: the Lyapunov-redesign needle controller and observed control (MPC solved by a
//! Kalman smoother). These arrive with the control work (see `docs/architecture.md`); this
//! release holds the crate's place in the workspace.
