//! Error types shared by every steer crate.
//!
//! Library code never panics on bad input: it returns one of these typed errors, each carrying
//! the context a user needs to find the problem (time, state or sensor name, file and line).
//! Algorithmic outcomes (e.g. "did not converge") are data in result structs, not errors.

use std::path::PathBuf;

/// A failure while evaluating a model (plant derivative, discrete transition or measurement).
///
/// # Example
/// ```
/// use steer_framework::ModelError;
/// let e = ModelError::Singular { what: "B·h_t", value: 1e-9, tol: 1e-3, t: 2.5 };
/// assert!(e.to_string().contains("singular"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// An input or state lies outside the domain where the model is defined.
    #[error("model evaluated outside its domain: {what} (t = {t} s)")]
    Domain {
        /// What is out of range, in words.
        what: &'static str,
        /// Time of the evaluation, in seconds.
        t: f64,
    },
    /// The model is singular at this point (e.g. the bicycle needle model when Bᵀh → 0).
    #[error("singular model: |{what}| = {value:e} is below the tolerance {tol:e} (t = {t} s)")]
    Singular {
        /// The quantity that vanished.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The tolerance it fell below.
        tol: f64,
        /// Time of the evaluation, in seconds.
        t: f64,
    },
    /// A model input or output was NaN or infinite.
    #[error("non-finite value in {what} `{name}` (t = {t} s)")]
    NonFinite {
        /// Which vector: "state", "input", "parameter", "derivative", "output".
        what: &'static str,
        /// The signal's name (e.g. `hx`).
        name: &'static str,
        /// Time of the evaluation, in seconds.
        t: f64,
    },
    /// A step size that is zero, negative or not finite.
    #[error("invalid step size dt = {dt} s (must be finite and > 0)")]
    InvalidStep {
        /// The offending step.
        dt: f64,
    },
    /// A model was combined with vectors of the wrong size.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// What was being sized.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// An implicit model (one that solves an equilibrium, e.g. the quasi-static catheter) failed
    /// to solve at this point.
    #[error("{model} could not be evaluated (t = {t} s): {reason}")]
    Solver {
        /// The model.
        model: &'static str,
        /// The solver's own error, in words.
        reason: String,
        /// Time of the evaluation, in seconds.
        t: f64,
    },
    /// A model parameter is invalid (e.g. a negative stiffness).
    #[error("invalid model parameter {name} = {value}: {why}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        why: &'static str,
    },
}

/// A failure of the adaptive integrator.
///
/// # Example
/// ```
/// use steer_framework::IntegrationError;
/// let e = IntegrationError::StepSizeTooSmall { t: 1.0, h: 1e-20 };
/// assert!(e.to_string().contains("step size"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IntegrationError {
    /// The model failed during integration.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The step size controller shrank the step below the minimum.
    #[error("step size {h:e} s fell below the minimum at t = {t} s (stiff or singular problem)")]
    StepSizeTooSmall {
        /// Time reached.
        t: f64,
        /// Rejected step size.
        h: f64,
    },
    /// The step budget was exhausted before the end point.
    #[error("integration stopped after {steps} steps at t = {t} s, before the end point")]
    TooManySteps {
        /// Time reached.
        t: f64,
        /// Number of steps taken.
        steps: usize,
    },
    /// The input schedule does not cover the requested time.
    #[error("input schedule: {0}")]
    Schedule(String),
    /// Invalid settings (tolerances, time span).
    #[error("invalid integrator setting {name} = {value}: {why}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        why: &'static str,
    },
}

/// A failure reading or writing data files (CSV, JSON) or validating data.
///
/// Parse errors name the file, the 1-based line and column, so a user can open the file there.
///
/// # Example
/// ```
/// use steer_framework::DataError;
/// let e = DataError::Parse { file: "run.csv".into(), line: 3, column: 2, message: "bad number".into() };
/// assert_eq!(e.to_string(), "run.csv:3:2: bad number");
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// A value could not be parsed, or is invalid, at a position in a file.
    #[error("{}:{line}:{column}: {message}", file.display())]
    Parse {
        /// The file (or `<memory>`).
        file: PathBuf,
        /// 1-based line.
        line: u64,
        /// 1-based column (field index for CSV).
        column: u64,
        /// What is wrong.
        message: String,
    },
    /// The file could not be opened, read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// Data are inconsistent (dimensions, ordering, finiteness).
    #[error("invalid data: {0}")]
    Invalid(String),
}

/// A failure of a covariance or Gaussian construction.
///
/// # Example
/// ```
/// use steer_framework::{Gaussian, CovarianceError};
/// use nalgebra::{SMatrix, SVector};
/// let bad = Gaussian::new(SVector::<f64, 2>::zeros(), SMatrix::<f64, 2, 2>::from_diagonal_element(-1.0));
/// assert!(matches!(bad, Err(CovarianceError::NotPositiveDefinite { .. })));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CovarianceError {
    /// A NaN or infinite entry.
    #[error("non-finite entry in {which} at ({row}, {col})")]
    NonFinite {
        /// Which matrix or vector.
        which: &'static str,
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The matrix is not symmetric to the stated tolerance.
    #[error("{which} is not symmetric: |P[{row},{col}] - P[{col},{row}]| = {diff:e}")]
    NotSymmetric {
        /// Which matrix.
        which: &'static str,
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// The asymmetry.
        diff: f64,
    },
    /// The matrix has a negative eigenvalue (or fails Cholesky when definiteness is required).
    #[error("{which} is not positive (semi)definite: smallest eigenvalue {min_eigenvalue:e}")]
    NotPositiveDefinite {
        /// Which matrix.
        which: &'static str,
        /// Smallest eigenvalue found.
        min_eigenvalue: f64,
    },
}

/// A failure at the hardware edge ([`crate::Sensor`], [`crate::Actuator`]).
///
/// # Example
/// ```
/// use steer_framework::IoError;
/// let e = IoError::Timeout { device: "camera".into(), waited_s: 0.5 };
/// assert!(e.to_string().contains("camera"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The device did not answer in time.
    #[error("{device}: no answer within {waited_s} s")]
    Timeout {
        /// Device name.
        device: String,
        /// How long we waited, in seconds.
        waited_s: f64,
    },
    /// A command outside the device's safe range was refused.
    #[error("{device}: command refused: {why}")]
    Refused {
        /// Device name.
        device: String,
        /// Why it was refused.
        why: String,
    },
    /// The device reported a fault or the link broke.
    #[error("{device}: {message}")]
    Device {
        /// Device name.
        device: String,
        /// The device's message.
        message: String,
    },
    /// The link to the device broke, went out of step or could not be reached: nothing is known
    /// of the command in flight.
    #[error("{device}: link lost: {message}")]
    Link {
        /// Device name.
        device: String,
        /// What happened to the link.
        message: String,
    },
    /// The source of readings is exhausted (e.g. a replayed log reached its end).
    #[error("{device}: no more data")]
    EndOfData {
        /// Device name.
        device: String,
    },
}
