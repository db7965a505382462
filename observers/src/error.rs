//! Errors of the estimators.

use steer_framework::{CovarianceError, DataError, ModelError};

use crate::inference::InferenceError;

/// A failure of an estimator, with the time index and the sensor or matrix involved.
///
/// # Example
/// ```
/// use steer_observers::EstimationError;
/// let e = EstimationError::NotPositiveDefinite { which: "innovation covariance", sensor: "camera".into(), step: 4, t: 1.2 };
/// assert!(e.to_string().contains("camera") && e.to_string().contains("step 4"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EstimationError {
    /// The model failed at a grid point.
    #[error("model failure at step {step} (t = {t} s): {source}")]
    Model {
        /// Grid index.
        step: usize,
        /// Time, s.
        t: f64,
        /// The model's error.
        source: ModelError,
    },
    /// A matrix that must be positive definite is not.
    #[error("{which} is not positive definite (sensor `{sensor}`, step {step}, t = {t} s)")]
    NotPositiveDefinite {
        /// Which matrix.
        which: &'static str,
        /// Sensor name, or `-` for none.
        sensor: String,
        /// Grid index.
        step: usize,
        /// Time, s.
        t: f64,
    },
    /// A Gaussian operation of the inference core failed (a covariance that lost its
    /// definiteness, an innovation covariance that is not positive definite, …).
    #[error("{source} (sensor `{}`, step {step}, t = {t} s)", sensor.as_deref().unwrap_or("-"))]
    Inference {
        /// What failed.
        source: InferenceError,
        /// The sensor, for a correction.
        sensor: Option<String>,
        /// Grid index (or prediction count of an online filter).
        step: usize,
        /// Time, s.
        t: f64,
    },
    /// A value became NaN or infinite.
    #[error("non-finite {what} at step {step} (t = {t} s)")]
    NonFinite {
        /// What became non-finite.
        what: &'static str,
        /// Grid index.
        step: usize,
        /// Time, s.
        t: f64,
    },
    /// An invalid covariance or prior.
    #[error("invalid {what}: {source}")]
    Covariance {
        /// What was given.
        what: &'static str,
        /// The check that failed.
        source: CovarianceError,
    },
    /// Data inconsistent with the model (unknown sensor, wrong size, time before the start).
    #[error(transparent)]
    Data(#[from] DataError),
    /// Invalid settings.
    #[error("invalid setting {name}: {why}")]
    Settings {
        /// Setting name.
        name: &'static str,
        /// Why.
        why: String,
    },
}

impl From<CovarianceError> for EstimationError {
    fn from(source: CovarianceError) -> Self {
        Self::Covariance {
            what: "covariance",
            source,
        }
    }
}
