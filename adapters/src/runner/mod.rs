//! The one closed-loop runner (docs/decisions/0013-runner.md): [`Runner`] drives sensors, an
//! estimator, a controller and actuators in simulated time or on the wall clock, checks every
//! reading, logs every step as it happens ([`RunLog`], [`JsonLinesLog`]), and stops the
//! actuators on every exit path.

mod clock;
mod engine;
mod error;
mod log;
mod ports;
mod settings;

pub use clock::SharedClock;
pub use engine::{BoxError, ClosedLoop, RunEnd, RunSummary, Runner, SensorCounts};
pub use error::{Implausible, RunError};
pub use log::{JsonLinesLog, LogEntry, Rejection, RunLog};
pub use ports::Shared;
pub use settings::{Bounds, LatePolicy, Pacing, RunSettings, Safety, SlotOrder};
