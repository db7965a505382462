//! The hardware edge: object-safe [`Actuator`] and [`Sensor`] traits.
//!
//! Adapters (in `steer-adapters`) implement these for simulated and real devices, and the
//! closed-loop runner holds them as `Box<dyn Actuator<NU>>` / `Box<dyn Sensor<NY>>`.
//!
//! Semantics every implementation must keep:
//! - **Units are SI** and match the plant's [`crate::Signal`] units: a needle actuator takes
//!   `[v (m/s), B (T) or ω_B (rad/s)]` exactly as the plant's input vector.
//! - **Time** is seconds on the adapter's monotonic clock, the same clock for all of a setup's
//!   sensors, so readings from several sensors can be merged in time order.
//! - [`Actuator::command`] applies a command and returns once it has been handed to the device;
//!   it must refuse (with [`IoError::Refused`]) anything non-finite or outside the device's
//!   safe range rather than clip it silently.
//! - [`Actuator::safe_stop`] must bring the device to a state that is safe to leave unattended:
//!   motion stopped (insertion speed 0) and actuators de-energised or held at a documented safe
//!   value. It must be idempotent, callable after any error (including a failed `command`), and
//!   must not depend on the controller or estimator.

use nalgebra::SVector;

use crate::{IoError, Stamped};

/// A device that takes commands of `NU` components.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{Actuator, IoError};
/// struct Recorder { last: Option<SVector<f64, 1>>, stopped: bool }
/// impl Actuator<1> for Recorder {
///     fn command(&mut self, u: &SVector<f64, 1>) -> Result<(), IoError> {
///         if !u[0].is_finite() { return Err(IoError::Refused { device: "motor".into(), why: "non-finite".into() }); }
///         self.last = Some(*u); Ok(())
///     }
///     fn safe_stop(&mut self) -> Result<(), IoError> { self.last = Some(SVector::zeros()); self.stopped = true; Ok(()) }
/// }
/// let mut dev: Box<dyn Actuator<1>> = Box::new(Recorder { last: None, stopped: false });
/// dev.command(&SVector::from([0.002]))?;
/// assert!(dev.command(&SVector::from([f64::NAN])).is_err());
/// dev.safe_stop()?;
/// # Ok::<(), IoError>(())
/// ```
pub trait Actuator<const NU: usize> {
    /// Sends one command (SI units, the plant's input order).
    ///
    /// # Errors
    /// [`IoError`] when the device refuses or fails.
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError>;

    /// Brings the device to a safe state (see the module docs for the guarantees).
    ///
    /// # Errors
    /// [`IoError`] when the device cannot confirm the stop.
    fn safe_stop(&mut self) -> Result<(), IoError>;

    /// Sends one command that takes effect at time `t` (seconds on the runner's clock). The
    /// default ignores the time and calls [`Actuator::command`]; a simulated device first
    /// advances its truth to `t`, so the zero-order hold starts exactly there.
    ///
    /// # Errors
    /// As [`Actuator::command`].
    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        let _ = t;
        self.command(u)
    }

    /// The device's name in logs and errors (default `"actuator"`).
    fn name(&self) -> &str {
        "actuator"
    }
}

/// A device that produces time-stamped readings of `NY` components.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{IoError, Sensor, Stamped};
/// struct Replay { data: Vec<Stamped<SVector<f64, 1>>> }
/// impl Sensor<1> for Replay {
///     fn read(&mut self) -> Result<Stamped<SVector<f64, 1>>, IoError> {
///         if self.data.is_empty() { return Err(IoError::EndOfData { device: "replay".into() }); }
///         Ok(self.data.remove(0))
///     }
/// }
/// let mut s: Box<dyn Sensor<1>> = Box::new(Replay { data: vec![Stamped { t: 0.0, value: SVector::from([1.0]) }] });
/// assert_eq!(s.read()?.value[0], 1.0);
/// assert!(matches!(s.read(), Err(IoError::EndOfData { .. })));
/// # Ok::<(), IoError>(())
/// ```
pub trait Sensor<const NY: usize> {
    /// Blocks until the next reading (or a timeout) and returns it with its time stamp.
    ///
    /// # Errors
    /// [`IoError`] on timeout, device fault, or the end of a replayed log.
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError>;

    /// The device's name in logs and errors (default `"sensor"`).
    fn name(&self) -> &str {
        "sensor"
    }

    /// The stamp the next reading will carry, when the sensor knows it in advance (simulated and
    /// replayed sensors); `None` for a live device (the default). A simulated-time runner
    /// advances its clock to these stamps.
    fn next_stamp(&self) -> Option<f64> {
        None
    }

    /// A reading stamped no later than `now` if one is available, without waiting for one that
    /// is not. The default reads when [`Sensor::next_stamp`] is due (or unknown, which blocks);
    /// live devices that receive in the background override it to return what has arrived.
    ///
    /// # Errors
    /// As [`Sensor::read`].
    fn poll(&mut self, now: f64) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        match self.next_stamp() {
            Some(t) if t > now => Ok(None),
            _ => self.read().map(Some),
        }
    }
}
