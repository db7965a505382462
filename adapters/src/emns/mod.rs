//! Electromagnetic navigation systems (eMNS): coil arrays described by multipole electromagnet
//! model (MPEM) calibration files (`../shared/spec/emns.md`).
//!
//! - [`Calibration`]: the calibration file (reader with key-path errors).
//! - [`mpem`]: the forward model — field per ampere of each coil, the field and its gradient for
//!   given currents, the 8×K actuation matrix, force and torque on a dipole.

mod calibration;
pub mod mpem;

pub use calibration::{Calibration, CalibrationError, Coil, Source};

/// A failure of the eMNS layer.
///
/// # Example
/// ```
/// let e = steer_adapters::emns::EmnsError::Currents { coils: 8, given: 3 };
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
    /// An input is not finite.
    #[error("{what} is not finite: {value}")]
    NonFinite {
        /// What.
        what: &'static str,
        /// The value.
        value: f64,
    },
}
