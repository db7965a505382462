//! Errors of observed control.

use steer_framework::ModelError;
use steer_observers::inference::InferenceError;

/// A failed observed-control update.
///
/// # Example
/// ```
/// use steer_observed_control::ObservedControlError;
/// let e = ObservedControlError::Settings { name: "horizon", why: "must be ≥ 1".into() };
/// assert!(e.to_string().contains("horizon"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ObservedControlError {
    /// The plant or the objective failed at a horizon step.
    #[error("model failure at horizon step {step}: {source}")]
    Model {
        /// Horizon step (0 = now).
        step: usize,
        /// The model's error.
        source: ModelError,
    },
    /// A matrix that must be inverted is singular or not positive definite.
    #[error("singular {what} at horizon step {step}")]
    Singular {
        /// Horizon step.
        step: usize,
        /// Which matrix.
        what: &'static str,
    },
    /// A Gaussian operation of the inference core failed at a horizon step.
    #[error("{source} at horizon step {step}")]
    Inference {
        /// Horizon step.
        step: usize,
        /// What failed.
        source: InferenceError,
    },
    /// A non-finite value appeared (a diverging prediction or a bad objective).
    #[error("non-finite {what} at horizon step {step}")]
    NonFinite {
        /// Horizon step.
        step: usize,
        /// What became non-finite.
        what: &'static str,
    },
    /// Invalid settings or sizes.
    #[error("invalid observed-control setting {name}: {why}")]
    Settings {
        /// The setting.
        name: &'static str,
        /// Why it is rejected.
        why: String,
    },
}
