//! Input profiles of the thesis's planar needle trajectories.

use nalgebra::SVector;
use steer_framework::{DataError, InputSchedule};

/// S-turn (thesis T1-like): insertion at `speed` m/s for `duration` s with the field rotating
/// about z at `ω(t) = ω₀ cos(2πt/T)` (one swing each way), held over `period`-second intervals.
///
/// # Errors
/// [`DataError`] for non-finite or non-increasing times.
///
/// # Example
/// ```
/// let u = steer_apps::thesis::s_turn(0.002, 27.0, 0.27, 0.25)?;
/// assert_eq!(u.len(), 100);
/// assert!((u.values()[0][3] - 0.25 * (std::f64::consts::PI * 0.01).cos()).abs() < 1e-12);
/// # Ok::<(), steer_framework::DataError>(())
/// ```
pub fn s_turn(
    speed: f64,
    duration: f64,
    period: f64,
    omega_peak: f64,
) -> Result<InputSchedule<4>, DataError> {
    schedule(duration, period, |mid| {
        SVector::from([
            speed,
            0.0,
            0.0,
            omega_peak * (2.0 * std::f64::consts::PI * mid / duration).cos(),
        ])
    })
}

/// Constant turning (thesis T2-like): the field rotates about z at a constant rate `omega` rad/s.
///
/// # Errors
/// [`DataError`] for non-finite or non-increasing times.
///
/// # Example
/// ```
/// let u = steer_apps::thesis::constant_turn(0.002, 27.0, 0.1, 0.014)?;
/// assert_eq!(u.values()[5][3], 0.014);
/// # Ok::<(), steer_framework::DataError>(())
/// ```
pub fn constant_turn(
    speed: f64,
    duration: f64,
    period: f64,
    omega: f64,
) -> Result<InputSchedule<4>, DataError> {
    schedule(duration, period, |_| {
        SVector::from([speed, 0.0, 0.0, omega])
    })
}

fn schedule(
    duration: f64,
    period: f64,
    f: impl Fn(f64) -> SVector<f64, 4>,
) -> Result<InputSchedule<4>, DataError> {
    if !(duration.is_finite() && period.is_finite() && duration > 0.0 && period > 0.0) {
        return Err(DataError::Invalid(format!(
            "duration {duration} s and period {period} s must be finite and positive"
        )));
    }
    let n = (duration / period).round().max(1.0) as usize;
    let mut u = InputSchedule::new();
    for k in 0..n {
        let t = k as f64 * period;
        u.push(t, f(t + 0.5 * period))?;
    }
    Ok(u)
}
