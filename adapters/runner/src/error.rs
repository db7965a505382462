//! How a run fails; every variant is returned after the actuators were stopped.

use std::error::Error;

use steer_framework::IoError;

use crate::log::Rejection;

/// A failed run. The runner has called `safe_stop` on every actuator before returning it; when
/// a stop itself failed, [`RunError::SafeStop`] says which and what caused the run to end.
///
/// # Example
/// ```
/// use steer_runner::RunError;
/// let e = RunError::Controller { t: 1.0, source: "diverged".into() };
/// assert!(e.to_string().contains("t = 1 s"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// A device failed.
    #[error("{device}: device failure during {stage} at t = {t} s: {source}")]
    Io {
        /// `read`, `command` or `clock`.
        stage: &'static str,
        /// The device's name.
        device: String,
        /// Runner clock, s.
        t: f64,
        /// The device's error.
        source: IoError,
    },
    /// The estimator failed on a reading.
    #[error("estimator failure on a {sensor} reading at t = {t} s: {source}")]
    Estimator {
        /// Runner clock, s.
        t: f64,
        /// The sensor whose reading it was.
        sensor: String,
        /// The error.
        source: Box<dyn Error + Send + Sync>,
    },
    /// The controller failed (or returned a non-finite command).
    #[error("controller failure at t = {t} s: {source}")]
    Controller {
        /// Runner clock, s.
        t: f64,
        /// The error.
        source: Box<dyn Error + Send + Sync>,
    },
    /// The estimator, the controller, a device or the log panicked.
    #[error("panic in the {stage} at t = {t} s: {message}")]
    Panicked {
        /// `estimator`, `controller`, `sensor`, `actuator` or `log`.
        stage: &'static str,
        /// Runner clock, s.
        t: f64,
        /// The panic's message.
        message: String,
    },
    /// A sensor gave no acceptable reading for longer than the timeout.
    #[error(
        "{sensor}: no accepted reading for {silent_s:.3} s at t = {t} s (timeout {timeout_s} s){}",
        last_rejection.map(|r| format!("; its last reading was rejected: {r}")).unwrap_or_default()
    )]
    SensorSilent {
        /// The sensor's name.
        sensor: String,
        /// Runner clock, s.
        t: f64,
        /// How long it was silent, s.
        silent_s: f64,
        /// The timeout, s.
        timeout_s: f64,
        /// Why its last reading was rejected, if one was (a sustained rejection: an implausible
        /// tracker, readings outside the workspace).
        last_rejection: Option<Rejection>,
    },
    /// More control steps were late than the settings allow (`Safety::max_late_steps`).
    #[error("{late_steps} control steps were late by t = {t} s, more than the {allowed} allowed")]
    TooManyLateSteps {
        /// Runner clock, s.
        t: f64,
        /// Late steps so far.
        late_steps: usize,
        /// The most allowed.
        allowed: usize,
    },
    /// A control step was late and the policy is [`crate::LatePolicy::Stop`].
    #[error("control step of slot {scheduled_t} s ran {late_s:.4} s late at t = {t} s")]
    LateStep {
        /// Runner clock, s.
        t: f64,
        /// The slot, s.
        scheduled_t: f64,
        /// Lateness, s.
        late_s: f64,
    },
    /// The log could not be written.
    #[error("log failure at t = {t} s: {source}")]
    Log {
        /// Runner clock, s.
        t: f64,
        /// The error.
        source: std::io::Error,
    },
    /// Invalid settings or devices.
    #[error("invalid run settings: {0}")]
    Settings(String),
    /// At least one actuator could not confirm its stop.
    #[error("safe stop failed ({}){}", failures.join("; "), cause.as_ref().map(|c| format!(" after: {c}")).unwrap_or_default())]
    SafeStop {
        /// `device: error` for each failed stop.
        failures: Vec<String>,
        /// What ended the run, if it did not end normally.
        cause: Option<Box<RunError>>,
    },
}

impl RunError {
    /// The runner clock when the run failed, when known.
    ///
    /// # Example
    /// ```
    /// let e = steer_runner::RunError::Settings("bad".into());
    /// assert_eq!(e.time(), None);
    /// ```
    pub fn time(&self) -> Option<f64> {
        match self {
            Self::Io { t, .. }
            | Self::Estimator { t, .. }
            | Self::Controller { t, .. }
            | Self::Panicked { t, .. }
            | Self::SensorSilent { t, .. }
            | Self::LateStep { t, .. }
            | Self::TooManyLateSteps { t, .. }
            | Self::Log { t, .. } => Some(*t),
            Self::Settings(_) => None,
            Self::SafeStop { cause, .. } => cause.as_ref().and_then(|c| c.time()),
        }
    }
}

/// What an estimator returns from `ClosedLoop::measure` to refuse a reading as implausible (an
/// innovation gate): the runner counts and logs the reading as rejected
/// ([`Rejection::Implausible`]) and the run goes on; a sensor whose readings stay refused falls
/// silent and the run stops safely.
///
/// # Example
/// ```
/// use steer_runner::{BoxError, Implausible};
/// let e: BoxError = Implausible { why: "NIS 1e9 over the gate 38.3".into() }.into();
/// assert!(e.downcast_ref::<Implausible>().is_some());
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("implausible reading: {why}")]
pub struct Implausible {
    /// Why (e.g. the innovation against the gate).
    pub why: String,
}
