//! Errors of the controllers.

/// A failure of a control law: invalid settings or an input it cannot act on.
///
/// # Example
/// ```
/// use steer_needle_steering::ControlError;
/// let e = ControlError::Settings { name: "alpha", why: "must be > 1".into() };
/// assert!(e.to_string().contains("alpha"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A setting is invalid.
    #[error("invalid controller setting {name}: {why}")]
    Settings {
        /// Setting name.
        name: &'static str,
        /// Why.
        why: String,
    },
    /// The law produced a non-finite command (a degenerate geometry the law's cases do not
    /// cover); the caller decides what to apply (the closed-loop runner stops safely).
    #[error("the control law produced a non-finite command (case {case}): v = {v}, B = {field:?}")]
    NonFinite {
        /// The case of the law that produced it (1 … 4).
        case: usize,
        /// The insertion speed.
        v: f64,
        /// The field.
        field: [f64; 3],
    },
    /// A reference path asks for more than the needle can do (docs/decisions/0011): which limit,
    /// where on the path and by how much.
    #[error("the path is infeasible: {0}")]
    InfeasiblePath(Box<crate::feasibility::LimitUse>),
    /// An input (state estimate, reference, parameter) is not finite or out of range.
    #[error("invalid controller input {what}: {why}")]
    Input {
        /// What.
        what: &'static str,
        /// Why.
        why: String,
    },
}
