//! Errors of the inference core: what failed, without the caller's context (the filters and
//! observed control add the step, time and sensor).

/// A failure of a core Gaussian operation.
///
/// # Example
/// ```
/// use steer_observers::inference::InferenceError;
/// let e = InferenceError::LostDefiniteness { which: "updated covariance", min_eigenvalue: -0.8, scale: 1.0 };
/// assert!(e.to_string().contains("-8.000e-1"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InferenceError {
    /// A matrix that must be symmetric positive definite is not (its Cholesky factorization
    /// failed).
    #[error("{which} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        which: &'static str,
    },
    /// A covariance has an eigenvalue below `−DEFINITENESS_TOLERANCE · scale`: the operation
    /// destroyed its positive semidefiniteness (round-off with an ill-conditioned `R` or `Q`).
    #[error(
        "{which} lost positive semidefiniteness: smallest eigenvalue {min_eigenvalue:.3e} against a largest entry {scale:.3e}"
    )]
    LostDefiniteness {
        /// Which covariance.
        which: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
        /// Its largest absolute entry.
        scale: f64,
    },
    /// A value became NaN or infinite.
    #[error("non-finite {what}")]
    NonFinite {
        /// What.
        what: &'static str,
    },
    /// Operands of inconsistent sizes.
    #[error("{what}: expected {expected}, got {got}")]
    SizeMismatch {
        /// Which operand.
        what: &'static str,
        /// The expected shape.
        expected: String,
        /// The shape given.
        got: String,
    },
    /// An invalid setting (sigma-point spread, tolerance).
    #[error("invalid {name}: {why}")]
    Settings {
        /// The setting.
        name: &'static str,
        /// Why.
        why: String,
    },
    /// A bounded eigen-decomposition did not converge.
    #[error("the eigen-decomposition of {which} did not converge")]
    NoConvergence {
        /// Which matrix.
        which: &'static str,
    },
}
