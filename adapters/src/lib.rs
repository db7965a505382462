//! # steer-adapters
//!
//! The edge of the world: [`SimulatedPlant`] implements `steer_framework::Actuator` and
//! `steer_framework::Sensor` for any plant (truth by adaptive DOP853 under zero-order hold,
//! optional process and sensor noise, command limits), and [`Runner`] drives sensors, an
//! estimator, a controller and actuators, calling `safe_stop` on every exit path and writing
//! its log incrementally. [`emns`] drives electromagnetic navigation systems from their
//! calibration files.

pub mod camera;
pub mod emns;
mod faults;
pub mod igtl;
mod replay;
mod runner;
mod sampled;
mod sim;
mod yaml;

pub use faults::{ActuatorFaults, FaultyActuator, FaultySensor, SensorFaults};
pub use replay::{CommandPair, RecordedStep, Recording, ReplayActuator, ReplayError, ReplaySensor};
pub use runner::{
    Bounds, BoxError, ClosedLoop, Implausible, JsonLinesLog, LatePolicy, LogEntry, Pacing,
    Rejection, RunEnd, RunError, RunLog, RunSettings, RunSummary, Runner, Safety, SensorCounts,
    Shared, SharedClock, SlotOrder,
};
pub use sampled::SampledPlant;
pub use sim::{CommandLimits, OutOfLimits, Saturation, SimulatedPlant};
