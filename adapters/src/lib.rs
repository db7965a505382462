//! # steer-adapters
//!
//! The edge of the world: [`SimulatedPlant`] implements `steer_framework::Actuator` and
//! `steer_framework::Sensor` for any plant (truth by adaptive DOP853 under zero-order hold,
//! optional process and sensor noise, command limits), and [`run_closed_loop`] drives a sensor,
//! an estimator and a controller against an actuator, calling `safe_stop` on every error and
//! writing its log incrementally. [`emns`] drives electromagnetic navigation systems from their
//! calibration files.

pub mod emns;
mod runner;
mod sim;

pub use runner::{ClosedLoop, LoopRecord, RunError, RunSettings, run_closed_loop};
pub use sim::{CommandLimits, SimulatedPlant};
