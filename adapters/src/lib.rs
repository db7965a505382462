//! # steer-adapters
//!
//! The edge of the world: implementations of `steer_framework::Actuator` and
//! `steer_framework::Sensor` for simulated and real devices, and the closed-loop runner. These
//! arrive with the closed-loop work (see `docs/architecture.md`); this release holds the crate's
//! place in the workspace.
