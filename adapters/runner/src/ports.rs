//! Dimension-erased ports: the runner holds sensors and actuators of any size side by side, and
//! [`Shared`] lets one device (a simulated plant, a rig on one link) be both.

use std::cell::RefCell;
use std::rc::Rc;

use nalgebra::SVector;
use steer_framework::{Actuator, IoError, Sensor, Stamped};

/// A sensor as the runner sees it: its readings as slices.
pub(crate) trait SensorPort {
    fn next_stamp(&self) -> Option<f64>;
    /// The next reading's stamp (its values are then in [`SensorPort::values`]).
    fn poll(&mut self, now: f64) -> Result<Option<f64>, IoError>;
    fn values(&self) -> &[f64];
}

pub(crate) struct TypedSensor<S, const NY: usize> {
    pub(crate) sensor: S,
    last: SVector<f64, NY>,
}

impl<S, const NY: usize> TypedSensor<S, NY> {
    pub(crate) fn new(sensor: S) -> Self {
        Self {
            sensor,
            last: SVector::zeros(),
        }
    }
}

impl<S: Sensor<NY>, const NY: usize> SensorPort for TypedSensor<S, NY> {
    fn next_stamp(&self) -> Option<f64> {
        self.sensor.next_stamp().filter(|t| t.is_finite())
    }
    fn poll(&mut self, now: f64) -> Result<Option<f64>, IoError> {
        Ok(self.sensor.poll(now)?.map(|r| {
            self.last = r.value;
            r.t
        }))
    }
    fn values(&self) -> &[f64] {
        self.last.as_slice()
    }
}

/// An actuator as the runner sees it: its slice of the controller's command.
pub(crate) trait ActuatorPort {
    fn name(&self) -> &str;
    fn dim(&self) -> usize;
    fn command_at(&mut self, t: f64, u: &[f64]) -> Result<(), IoError>;
    fn safe_stop(&mut self) -> Result<(), IoError>;
}

pub(crate) struct TypedActuator<A, const K: usize> {
    pub(crate) actuator: A,
}

impl<A: Actuator<K>, const K: usize> ActuatorPort for TypedActuator<A, K> {
    fn name(&self) -> &str {
        self.actuator.name()
    }
    fn dim(&self) -> usize {
        K
    }
    fn command_at(&mut self, t: f64, u: &[f64]) -> Result<(), IoError> {
        if u.len() != K {
            return Err(IoError::Refused {
                device: self.actuator.name().into(),
                why: format!("{} command components for a {K}-input device", u.len()),
            });
        }
        self.actuator.command_at(t, &SVector::from_column_slice(u))
    }
    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.actuator.safe_stop()
    }
}

/// One device shared by several ports, e.g. a [`crate::SimulatedPlant`] that is both the
/// runner's sensor and its actuator; clone it to keep a handle (to read a simulation's truth).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{Shared, SimulatedPlant};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera,
///     SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SVector::from([455.0]), 30.0, 0)?;
/// let shared = Shared::new("needle", sim);
/// let handle = shared.clone();
/// assert_eq!(handle.with(|s| s.time()), Some(0.0));
/// # Ok::<(), steer_framework::IoError>(())
/// ```
#[derive(Debug)]
pub struct Shared<D> {
    name: Rc<str>,
    device: Rc<RefCell<D>>,
}

impl<D> Clone for Shared<D> {
    fn clone(&self) -> Self {
        Self {
            name: Rc::clone(&self.name),
            device: Rc::clone(&self.device),
        }
    }
}

impl<D> Shared<D> {
    /// Shares `device` under `name` (the name in logs and errors).
    pub fn new(name: &str, device: D) -> Self {
        Self {
            name: name.into(),
            device: Rc::new(RefCell::new(device)),
        }
    }

    /// Reads the device; `None` while a port is using it (never while the runner is between
    /// calls).
    pub fn with<R>(&self, f: impl FnOnce(&D) -> R) -> Option<R> {
        self.device.try_borrow().ok().map(|d| f(&d))
    }

    /// The device back once no other handle is left (after the run).
    ///
    /// # Errors
    /// The handle itself while clones of it are alive.
    ///
    /// # Example
    /// ```
    /// let shared = steer_runner::Shared::new("counter", 3_u32);
    /// let other = shared.clone();
    /// let shared = shared.into_inner().unwrap_err();
    /// drop(other);
    /// assert_eq!(shared.into_inner().ok(), Some(3));
    /// ```
    pub fn into_inner(self) -> Result<D, Self> {
        let name = self.name;
        Rc::try_unwrap(self.device)
            .map(RefCell::into_inner)
            .map_err(|device| Self { name, device })
    }

    fn with_mut<R>(&self, f: impl FnOnce(&mut D) -> Result<R, IoError>) -> Result<R, IoError> {
        let mut d = self.device.try_borrow_mut().map_err(|_| IoError::Device {
            device: self.name.to_string(),
            message: "already in use by another port (re-entrant call)".into(),
        })?;
        f(&mut d)
    }
}

impl<D: Sensor<NY>, const NY: usize> Sensor<NY> for Shared<D> {
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        self.with_mut(|d| d.read())
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn next_stamp(&self) -> Option<f64> {
        self.with(|d| d.next_stamp()).flatten()
    }
    fn poll(&mut self, now: f64) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        self.with_mut(|d| d.poll(now))
    }
}

impl<D: Actuator<NU>, const NU: usize> Actuator<NU> for Shared<D> {
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        self.with_mut(|d| d.command(u))
    }
    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        self.with_mut(|d| d.command_at(t, u))
    }
    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.with_mut(|d| d.safe_stop())
    }
    fn name(&self) -> &str {
        &self.name
    }
}
