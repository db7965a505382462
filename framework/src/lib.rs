//! # steer-framework
//!
//! The vocabulary every steer crate shares:
//! - [`Scalar`]: write a model once; it runs on `f64` and on dual numbers.
//! - [`Plant`] (continuous `ẋ = f(x, u, p, t)`), [`DiscretePlant`] (`x⁺ = F(x, u, p, t, dt)`),
//!   [`Measurement`] (`y = h(x, u, p, t)`), with named, unit-carrying [`Signal`]s.
//! - Integrators written here: [`Euler`], [`Rk4`], [`Dopri5`], [`Dop853`] at a fixed step, generic
//!   over the scalar, and adaptive DOPRI5/DOP853 ([`integrate_adaptive`], [`simulate()`]) on `f64`.
//! - Linearization by AD through the integrator ([`linearize()`], [`linearize_measurement`]), a
//!   finite-difference fallback, and [`check_jacobians`] for plant authors.
//! - Data: [`Gaussian`], [`Trajectory`], [`InputSchedule`] (zero-order hold),
//!   [`MeasurementLog`] (several sensors at their own rates), with CSV and JSON I/O.
//! - Typed errors ([`ModelError`], [`IntegrationError`], [`DataError`], [`CovarianceError`],
//!   [`IoError`]); the hardware edge ([`Actuator`], [`Sensor`]).
//!
//! # Example
//! ```
//! use nalgebra::SVector;
//! use steer_framework::{linearize, Discretized, ModelError, Plant, Rk4, Scalar, Signal};
//!
//! /// A unicycle: x = [px, py, yaw], u = [speed, turn rate].
//! struct Unicycle;
//! impl Plant<3, 2> for Unicycle {
//!     fn states(&self) -> [Signal; 3] { [Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("yaw", "rad")] }
//!     fn inputs(&self) -> [Signal; 2] { [Signal::new("v", "m/s"), Signal::new("w", "rad/s")] }
//!     fn derivative<D: Scalar>(&self, x: &SVector<D, 3>, u: &SVector<D, 2>, _p: &SVector<D, 0>, _t: f64)
//!         -> Result<SVector<D, 3>, ModelError> {
//!         Ok(SVector::from([u[0] * x[2].cos(), u[0] * x[2].sin(), u[1]]))
//!     }
//! }
//! let lin = linearize(&Discretized::new(Unicycle, Rk4), &SVector::from([0.0, 0.0, 0.0]),
//!     &SVector::from([1.0, 0.0]), &SVector::zeros(), 0.0, 0.1)?;
//! assert!((lin.next[0] - 0.1).abs() < 1e-15);  // straight ahead
//! assert!((lin.a[(1, 2)] - 0.1).abs() < 1e-15); // d(py)/d(yaw) = v dt
//! # Ok::<(), ModelError>(())
//! ```

pub(crate) mod csvio;
pub mod error;
pub mod files;
pub mod finite;
pub mod gaussian;
pub mod hardware;
pub mod integrate;
pub mod json;
pub mod linearize;
pub mod measurement;
pub mod measurement_log;
pub mod outcome;
pub mod plant;
pub mod scalar;
pub mod schedule;
pub mod signal;
pub mod simulate;
pub mod trajectory;

pub use error::{CovarianceError, DataError, IntegrationError, IoError, ModelError};
pub use finite::{NonFinite, check_finite};
pub use gaussian::{CovarianceRepair, Gaussian};
pub use hardware::{Actuator, Sensor};
pub use integrate::{
    AdaptiveMethod, AdaptiveSettings, AdaptiveStats, Dop853, Dopri5, Euler, Integrator, Rk4,
    Substeps, integrate_adaptive,
};
pub use linearize::{
    JacobianCheck, Linearization, MeasurementLinearization, check_jacobians,
    check_measurement_jacobians, linearize, linearize_fd, linearize_measurement,
    linearize_measurement_fd, linearize_measurement_state, linearize_state,
};
pub use measurement::Measurement;
/// The old name of [`measurement_log`] (beside [`measurement`], the sensor model trait).
pub use measurement_log as measurements;
pub use measurement_log::{MeasurementLog, MeasurementRecord, SensorChannel};
pub use outcome::{Outcome, Reason};
pub use plant::{DiscretePlant, Discretized, Plant, RandomWalk};
pub use scalar::Scalar;
pub use schedule::InputSchedule;
pub use signal::Signal;
pub use simulate::simulate;
pub use trajectory::{Stamped, Trajectory};

/// Re-exported so that plant authors need no direct dependency to name the vector types.
pub use nalgebra;
/// Re-exported dual-number crate.
pub use num_dual;
