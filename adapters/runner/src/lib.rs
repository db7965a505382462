//! # steer-runner
//!
//! The one closed-loop runner (docs/decisions/0013-runner.md): [`Runner`] drives sensors, an
//! estimator, a controller and actuators in simulated time or on the wall clock, checks every
//! reading, logs every step as it happens ([`RunLog`], [`JsonLinesLog`]), and stops the
//! actuators on every exit path. Beside it, the devices every closed loop can use without
//! hardware: [`SimulatedPlant`] implements `steer_framework::Actuator` and
//! `steer_framework::Sensor` for any plant (truth by adaptive DOP853 under zero-order hold,
//! optional process and sensor noise, command limits), [`SampledPlant`] for discrete plants,
//! fault injection ([`FaultySensor`], [`FaultyActuator`]) and replay of recorded runs
//! ([`ReplaySensor`], [`ReplayActuator`]).

mod clock;
mod engine;
mod error;
mod faults;
mod log;
mod ports;
mod replay;
mod sampled;
mod settings;
mod sim;

pub use clock::SharedClock;
pub use engine::{BoxError, ClosedLoop, RunEnd, RunSummary, Runner, SensorCounts};
pub use error::{Implausible, RunError};
pub use faults::{ActuatorFaults, FaultyActuator, FaultySensor, SensorFaults};
pub use log::{JsonLinesLog, LogEntry, Rejection, RunLog};
pub use ports::Shared;
pub use replay::{CommandPair, RecordedStep, Recording, ReplayActuator, ReplayError, ReplaySensor};
pub use sampled::SampledPlant;
pub use settings::{Bounds, LatePolicy, Pacing, RunSettings, Safety, SlotOrder};
#[expect(deprecated, reason = "the old name stays for old code")]
pub use sim::Saturation;
pub use sim::{CommandLimits, OutOfLimits, SaturatedCommand, SimulatedPlant};
