//! Electromagnetic navigation systems (eMNS): coil arrays described by multipole electromagnet
//! model (MPEM) calibration files (docs/decisions/0012-emns-actuation.md).
//!
//! - [`Calibration`]: the calibration file (reader with key-path errors).
//! - [`mpem`]: the forward model — field per ampere of each coil, the field and its gradient for
//!   given currents, the 8×K actuation matrix, force and torque on a dipole.
//! - [`minimum_norm`] and [`allocate`]: coil currents for a field (and gradient) at a point,
//!   without limits (SVD) or within current and power limits (clarabel).
//! - [`CurrentDriver`] and [`SimulatedDriver`]: the amplifiers (L/R coils, slew, saturation,
//!   heating and an over-temperature trip).
//! - [`CoilArray`]: a field command at the estimated tip realised through currents
//!   (`steer_framework::Actuator`).

mod allocation;
mod calibration;
mod coil_array;
mod driver;
pub mod mpem;

pub use allocation::{
    Allocation, AllocationSettings, AllocationStatus, CoilLimits, FieldFit, GradientRequest,
    allocate, minimum_norm,
};
pub use calibration::{Calibration, CalibrationError, Coil, MAX_ORDER, Source};
#[expect(deprecated, reason = "the old name stays for old code")]
pub use coil_array::Saturation;
pub use coil_array::{CoilArray, FieldShortfall};
pub use driver::{CoilModel, CurrentDriver, DriverError, SimulatedDriver};

/// A failure of the eMNS layer.
///
/// # Example
/// ```
/// let e = steer_emns::EmnsError::Currents { coils: 8, given: 3 };
/// assert!(e.to_string().contains("8 coils"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EmnsError {
    /// The calibration file was refused.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The number of currents does not match the coils.
    #[error("{given} currents given for {coils} coils")]
    Currents {
        /// Coils of the calibration.
        coils: usize,
        /// Currents given.
        given: usize,
    },
    /// An allocation request or its limits are invalid.
    #[error("allocation: {0}")]
    Allocation(String),
    /// An input is not finite.
    #[error("{what} is not finite: {value}")]
    NonFinite {
        /// What.
        what: &'static str,
        /// The value.
        value: f64,
    },
}
