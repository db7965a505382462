//! The closed-loop runner: sensor readings feed an estimator, a controller commands the actuator
//! at a fixed period, every control step is logged as it happens, and any error stops the device
//! safely before it is returned.

use std::error::Error;

use nalgebra::SVector;
use serde::Serialize;
use steer_framework::{Actuator, IoError, Sensor, Stamped};

/// What the application plugs into the loop: the estimator's update and the control law.
pub trait ClosedLoop<const NU: usize, const NY: usize> {
    /// A reading arrived: update the estimate.
    ///
    /// # Errors
    /// Any estimator failure; the runner stops the device.
    fn measure(
        &mut self,
        reading: &Stamped<SVector<f64, NY>>,
    ) -> Result<(), Box<dyn Error + Send + Sync>>;
    /// The command for time `t` and the record to log for this control step.
    ///
    /// # Errors
    /// Any controller failure; the runner stops the device.
    fn control(
        &mut self,
        t: f64,
    ) -> Result<(SVector<f64, NU>, LoopRecord), Box<dyn Error + Send + Sync>>;
}

/// One logged control step: time and application-defined values (e.g. estimate, truth, error).
///
/// # Example
/// ```
/// let r = steer_adapters::LoopRecord { t: 0.2, values: vec![1.0] };
/// assert_eq!(r.values.len(), 1);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoopRecord {
    /// Time, s.
    pub t: f64,
    /// Values.
    pub values: Vec<f64>,
}

/// Loop timing.
///
/// # Example
/// ```
/// let s = steer_adapters::RunSettings { control_period: 0.2, duration: 10.0 };
/// assert_eq!(s.control_period, 0.2);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunSettings {
    /// Control period, s (thesis ≈ 0.2 s, 5 Hz).
    pub control_period: f64,
    /// Run length, s.
    pub duration: f64,
}

/// A failed run; the device has been stopped (`safe_stop`) before this is returned.
///
/// # Example
/// ```
/// use steer_adapters::RunError;
/// let e = RunError::Controller { t: 1.0, source: "diverged".into() };
/// assert!(e.to_string().contains("t = 1 s"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The device failed.
    #[error("device failure during {stage} at t = {t} s: {source}")]
    Io {
        /// `read`, `command` or `safe_stop`.
        stage: &'static str,
        /// Time, s.
        t: f64,
        /// The device's error.
        source: IoError,
    },
    /// The estimator failed.
    #[error("estimator failure at t = {t} s: {source}")]
    Estimator {
        /// Time, s.
        t: f64,
        /// The error.
        source: Box<dyn Error + Send + Sync>,
    },
    /// The controller failed.
    #[error("controller failure at t = {t} s: {source}")]
    Controller {
        /// Time, s.
        t: f64,
        /// The error.
        source: Box<dyn Error + Send + Sync>,
    },
    /// The log could not be written.
    #[error("log failure at t = {t} s: {source}")]
    Log {
        /// Time, s.
        t: f64,
        /// The error.
        source: std::io::Error,
    },
    /// Invalid settings.
    #[error("invalid run settings: {0}")]
    Settings(String),
}

/// Runs the loop: control at `t = 0`, then read the sensor repeatedly, update the estimate, and
/// command the actuator whenever a control period has elapsed, until `duration`; finally stop
/// the device. The log callback sees every control step as it happens (write it to disk there:
/// the log survives a failure); it also sees the device, e.g. to record a simulation's truth. On any error the device is stopped and the error returned.
///
/// # Errors
/// [`RunError`] naming the stage and the time.
///
/// # Example
/// See the closed-loop tests of the `steer` package and `needle track`.
pub fn run_closed_loop<D, L, const NU: usize, const NY: usize>(
    device: &mut D,
    app: &mut L,
    settings: &RunSettings,
    log: &mut dyn FnMut(&LoopRecord, &D) -> std::io::Result<()>,
) -> Result<usize, RunError>
where
    D: Actuator<NU> + Sensor<NY>,
    L: ClosedLoop<NU, NY>,
{
    if !(settings.control_period.is_finite()
        && settings.control_period > 0.0
        && settings.duration.is_finite()
        && settings.duration > 0.0)
    {
        return Err(RunError::Settings(format!(
            "{settings:?}: period and duration must be positive"
        )));
    }
    let result = drive(device, app, settings, log);
    let stop = device.safe_stop();
    match (result, stop) {
        (Ok(n), Ok(())) => Ok(n),
        (Err(e), _) => Err(e),
        (Ok(_), Err(source)) => Err(RunError::Io {
            stage: "safe_stop",
            t: settings.duration,
            source,
        }),
    }
}

fn drive<D, L, const NU: usize, const NY: usize>(
    device: &mut D,
    app: &mut L,
    settings: &RunSettings,
    log: &mut dyn FnMut(&LoopRecord, &D) -> std::io::Result<()>,
) -> Result<usize, RunError>
where
    D: Actuator<NU> + Sensor<NY>,
    L: ClosedLoop<NU, NY>,
{
    let mut steps = 0;
    let mut next_control = 0.0;
    let mut t = 0.0;
    loop {
        if t + 1e-9 >= next_control {
            let (u, record) = app
                .control(t)
                .map_err(|source| RunError::Controller { t, source })?;
            device.command(&u).map_err(|source| RunError::Io {
                stage: "command",
                t,
                source,
            })?;
            log(&record, device).map_err(|source| RunError::Log { t, source })?;
            steps += 1;
            next_control += settings.control_period;
        }
        if t >= settings.duration - 1e-9 {
            return Ok(steps);
        }
        let reading = device.read().map_err(|source| RunError::Io {
            stage: "read",
            t,
            source,
        })?;
        t = reading.t;
        app.measure(&reading)
            .map_err(|source| RunError::Estimator { t, source })?;
    }
}
