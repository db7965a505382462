//! How an iterative method ended: one shape for EM, the iterated smoothers, observed control's
//! horizon solve and the catheter's shooting solve (docs/decisions/0010).

use serde::{Deserialize, Serialize};

/// The outcome of an iterative method. Serialized with a `status` tag (`converged`,
/// `iteration_limit`, `stalled`, `diverged`), a typed `reason` and a human-readable `message`.
///
/// # Example
/// ```
/// use steer_framework::{Outcome, Reason};
/// let o = Outcome::diverged(Reason::SingularModel, "Bᵀh = 0", Some(42), Some(11.3));
/// assert!(!o.is_converged() && o.reason() == Some(Reason::SingularModel));
/// let json = serde_json::to_string(&o).unwrap();
/// assert!(json.contains(r#""status":"diverged","reason":"singular_model""#));
/// assert_eq!(serde_json::to_string(&Outcome::Converged).unwrap(), r#"{"status":"converged"}"#);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Outcome {
    /// The stopping test was met.
    Converged,
    /// The iteration budget ran out first; the last iterate is returned.
    IterationLimit,
    /// No further progress was possible (e.g. the line search found no decrease); the last
    /// accepted iterate is returned.
    Stalled {
        /// Why.
        reason: Reason,
        /// Details for a person.
        message: String,
    },
    /// An iteration failed or produced a degenerate estimate; the last good iterate is returned.
    Diverged {
        /// Why.
        reason: Reason,
        /// Details for a person.
        message: String,
        /// Grid index or iteration of the failure, when known.
        step: Option<usize>,
        /// Time of the failure, s, when known.
        t: Option<f64>,
    },
}

/// Why an iterative method stalled or diverged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Reason {
    /// The line search found no decrease of the cost along the step.
    LineSearchFailed,
    /// The cost rose with no damping left to try.
    NoDescent,
    /// The model reported a singularity (e.g. the bicycle needle model at Bᵀh = 0).
    SingularModel,
    /// Another model failure (invalid state, failed inner solve).
    ModelFailure,
    /// A matrix that must be positive definite was not.
    NotPositiveDefinite,
    /// A covariance lost its positive semidefiniteness.
    LostDefiniteness,
    /// A value became NaN or infinite.
    NonFinite,
    /// A noise covariance collapsed towards zero (a degenerate maximum of the likelihood).
    CollapsedNoise,
    /// The iteration's residual stopped decreasing before the tolerance.
    NoProgress,
}

impl Outcome {
    /// The short name, as in the JSON's `status`: `converged`, `iteration_limit`, `stalled` or
    /// `diverged`.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Outcome, Reason};
    /// assert_eq!(Outcome::IterationLimit.name(), "iteration_limit");
    /// let o = Outcome::stalled(Reason::NoProgress, "the likelihood fell");
    /// assert_eq!(o.name(), "stalled");
    /// assert_eq!(o.to_string(), "stalled (no_progress): the likelihood fell");
    /// assert_eq!(Outcome::Converged.to_string(), "converged");
    /// ```
    pub fn name(&self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::IterationLimit => "iteration_limit",
            Self::Stalled { .. } => "stalled",
            Self::Diverged { .. } => "diverged",
        }
    }

    /// A divergence.
    pub fn diverged(
        reason: Reason,
        message: impl Into<String>,
        step: Option<usize>,
        t: Option<f64>,
    ) -> Self {
        Self::Diverged {
            reason,
            message: message.into(),
            step,
            t,
        }
    }

    /// A stall.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Outcome, Reason};
    /// assert_eq!(Outcome::stalled(Reason::LineSearchFailed, "20 halvings").reason(), Some(Reason::LineSearchFailed));
    /// ```
    pub fn stalled(reason: Reason, message: impl Into<String>) -> Self {
        Self::Stalled {
            reason,
            message: message.into(),
        }
    }

    /// Whether the stopping test was met.
    pub fn is_converged(&self) -> bool {
        matches!(self, Self::Converged)
    }

    /// The reason of a stall or divergence.
    pub fn reason(&self) -> Option<Reason> {
        match self {
            Self::Stalled { reason, .. } | Self::Diverged { reason, .. } => Some(*reason),
            _ => None,
        }
    }
}

impl Reason {
    /// The short name, as in the JSON's `reason` (`singular_model`, `collapsed_noise`, …).
    ///
    /// # Example
    /// ```
    /// assert_eq!(steer_framework::Reason::CollapsedNoise.name(), "collapsed_noise");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Self::LineSearchFailed => "line_search_failed",
            Self::NoDescent => "no_descent",
            Self::SingularModel => "singular_model",
            Self::ModelFailure => "model_failure",
            Self::NotPositiveDefinite => "not_positive_definite",
            Self::LostDefiniteness => "lost_definiteness",
            Self::NonFinite => "non_finite",
            Self::CollapsedNoise => "collapsed_noise",
            Self::NoProgress => "no_progress",
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The short name, then for a stall or divergence the reason, the message and, when known, the
/// step and time: `diverged (singular_model) at step 42, t = 11.3 s: Bᵀh = 0`.
impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Converged | Self::IterationLimit => f.write_str(self.name()),
            Self::Stalled { reason, message } => write!(f, "stalled ({reason}): {message}"),
            Self::Diverged {
                reason,
                message,
                step,
                t,
            } => {
                write!(f, "diverged ({reason})")?;
                match (step, t) {
                    (Some(k), Some(t)) => write!(f, " at step {k}, t = {t} s")?,
                    (Some(k), None) => write!(f, " at step {k}")?,
                    (None, Some(t)) => write!(f, " at t = {t} s")?,
                    (None, None) => {}
                }
                write!(f, ": {message}")
            }
        }
    }
}
