//! Fault injection around any [`Sensor`] or [`Actuator`]: lost, late, jittered, reordered,
//! stuck, NaN and time-shifted readings, a disconnect, a failing command and a failing
//! `safe_stop`, seeded so every faulty run repeats exactly.

use std::collections::VecDeque;

use nalgebra::SVector;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use steer_framework::{Actuator, IoError, Sensor, Stamped};

/// The faults a [`FaultySensor`] injects; all off by default. Stamps are the inner sensor's.
///
/// # Example
/// ```
/// let f = steer_runner::SensorFaults { dropout: 0.1, delay_s: 0.05, ..Default::default() };
/// assert_eq!(f.jitter_s, 0.0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorFaults {
    /// Probability that a reading is lost.
    pub dropout: f64,
    /// Delivery delay, s: the reading keeps its stamp and arrives this much later.
    pub delay_s: f64,
    /// Extra delivery delay, uniform in `[0, jitter_s)`, s.
    pub jitter_s: f64,
    /// Probability that a reading is held back and delivered after the next one.
    pub reorder: f64,
    /// From this stamp on, every reading repeats the last value before it (stamps advance).
    pub stuck_value_from: Option<f64>,
    /// From this stamp on, every reading carries the last stamp before it (a stuck clock).
    pub stuck_clock_from: Option<f64>,
    /// Probability that a reading's values are NaN.
    pub nan: f64,
    /// `(from, offset)`: from this stamp on, stamps are shifted by `offset` s (back if negative).
    pub stamp_jump: Option<(f64, f64)>,
    /// From this stamp on nothing arrives: every read times out.
    pub disconnect_at: Option<f64>,
}

impl SensorFaults {
    fn validate(&self) -> Result<(), String> {
        let probability = |p: f64| (0.0..=1.0).contains(&p);
        let time = |t: f64| t.is_finite() && t >= 0.0;
        if !(probability(self.dropout) && probability(self.reorder) && probability(self.nan)) {
            return Err("dropout, reorder and NaN probabilities must lie in [0, 1]".into());
        }
        if !(time(self.delay_s) && time(self.jitter_s)) {
            return Err("delay and jitter must be finite and ≥ 0 s".into());
        }
        let finite = |t: Option<f64>| t.is_none_or(f64::is_finite);
        if !(finite(self.stuck_value_from)
            && finite(self.stuck_clock_from)
            && finite(self.disconnect_at)
            && self
                .stamp_jump
                .is_none_or(|(a, b)| a.is_finite() && b.is_finite()))
        {
            return Err("fault times and offsets must be finite".into());
        }
        Ok(())
    }
}

/// A [`Sensor`] with injected faults. It keeps the inner sensor's schedule (so a simulated truth
/// is still sampled at the right times) and delivers each reading at its arrival time.
///
/// # Example
/// Half the readings of a 10 Hz replay lost, the rest 50 ms late:
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{FaultySensor, SensorFaults};
/// use steer_framework::{IoError, Sensor, Stamped};
/// struct Clock10Hz { k: u32 }
/// impl Sensor<1> for Clock10Hz {
///     fn read(&mut self) -> Result<Stamped<SVector<f64, 1>>, IoError> {
///         self.k += 1;
///         Ok(Stamped { t: f64::from(self.k) * 0.1, value: SVector::from([1.0]) })
///     }
///     fn next_stamp(&self) -> Option<f64> { Some(f64::from(self.k + 1) * 0.1) }
/// }
/// let faults = SensorFaults { dropout: 0.5, delay_s: 0.05, ..Default::default() };
/// let mut s = FaultySensor::new(Clock10Hz { k: 0 }, faults, 7)?;
/// let mut got = 0;
/// for k in 1..=100 {
///     if let Some(r) = s.poll(f64::from(k) * 0.1)? {
///         assert!((f64::from(k) * 0.1 - r.t - 0.05).abs() < 0.1 + 1e-9);
///         got += 1;
///     }
/// }
/// assert!((30..70).contains(&got));
/// # Ok::<(), IoError>(())
/// ```
#[derive(Debug)]
pub struct FaultySensor<S, const NY: usize> {
    inner: S,
    faults: SensorFaults,
    rng: StdRng,
    /// Readings on their way, ordered by arrival time.
    queue: VecDeque<(f64, Stamped<SVector<f64, NY>>)>,
    held: Option<Stamped<SVector<f64, NY>>>,
    previous: Option<Stamped<SVector<f64, NY>>>,
    stuck_value: Option<SVector<f64, NY>>,
    stuck_stamp: Option<f64>,
    disconnected: bool,
}

/// Inner readings taken in one poll at most (a live sensor that floods).
const MAX_INGEST: usize = 1024;

impl<S: Sensor<NY>, const NY: usize> FaultySensor<S, NY> {
    /// Wraps `inner`; `seed` drives the random faults.
    ///
    /// # Errors
    /// [`IoError::Device`] for probabilities outside [0, 1] or negative or non-finite times.
    pub fn new(inner: S, faults: SensorFaults, seed: u64) -> Result<Self, IoError> {
        faults.validate().map_err(|message| IoError::Device {
            device: inner.name().to_string(),
            message: format!("fault settings: {message}"),
        })?;
        Ok(Self {
            inner,
            faults,
            rng: StdRng::seed_from_u64(seed),
            queue: VecDeque::new(),
            held: None,
            previous: None,
            stuck_value: None,
            stuck_stamp: None,
            disconnected: false,
        })
    }

    /// The wrapped sensor.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::{FaultySensor, SensorFaults};
    /// use steer_framework::{IoError, Sensor, Stamped};
    /// struct Counter { reads: u32 }
    /// impl Sensor<1> for Counter {
    ///     fn read(&mut self) -> Result<Stamped<SVector<f64, 1>>, IoError> {
    ///         self.reads += 1;
    ///         Ok(Stamped { t: f64::from(self.reads), value: SVector::from([1.0]) })
    ///     }
    /// }
    /// let mut s = FaultySensor::new(Counter { reads: 0 }, SensorFaults::default(), 7)?;
    /// s.read()?;
    /// assert_eq!(s.inner().reads, 1);
    /// # Ok::<(), IoError>(())
    /// ```
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// Applies the faults to one inner reading and queues it for delivery.
    fn ingest(&mut self, raw: Stamped<SVector<f64, NY>>) {
        let f = self.faults;
        let s = raw.t;
        if f.disconnect_at.is_some_and(|t| s >= t) {
            self.disconnected = true;
            self.queue.clear();
            self.held = None;
            return;
        }
        let before = self.previous.replace(raw);
        if f.dropout > 0.0 && self.rng.random::<f64>() < f.dropout {
            return;
        }
        let mut r = raw;
        if f.stuck_value_from.is_some_and(|t| s >= t) {
            let frozen = *self
                .stuck_value
                .get_or_insert(before.map_or(raw.value, |b| b.value));
            r.value = frozen;
        }
        if f.stuck_clock_from.is_some_and(|t| s >= t) {
            r.t = *self
                .stuck_stamp
                .get_or_insert(before.map_or(raw.t, |b| b.t));
        }
        if let Some((from, offset)) = f.stamp_jump
            && s >= from
        {
            r.t += offset;
        }
        if f.nan > 0.0 && self.rng.random::<f64>() < f.nan {
            r.value = SVector::repeat(f64::NAN);
        }
        let jitter = if f.jitter_s > 0.0 {
            self.rng.random::<f64>() * f.jitter_s
        } else {
            0.0
        };
        let arrival = s + f.delay_s + jitter;
        if f.reorder > 0.0 && self.held.is_none() && self.rng.random::<f64>() < f.reorder {
            self.held = Some(r);
            return;
        }
        self.enqueue(arrival, r);
        if let Some(h) = self.held.take() {
            // the held reading arrives right after this one
            self.enqueue(arrival, h);
        }
    }

    fn enqueue(&mut self, arrival: f64, r: Stamped<SVector<f64, NY>>) {
        let at = self.queue.partition_point(|(a, _)| *a <= arrival);
        self.queue.insert(at, (arrival, r));
    }

    fn timeout(&self) -> IoError {
        IoError::Timeout {
            device: self.inner.name().to_string(),
            waited_s: 0.0,
        }
    }
}

impl<S: Sensor<NY>, const NY: usize> Sensor<NY> for FaultySensor<S, NY> {
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        for _ in 0..MAX_INGEST {
            if let Some((_, r)) = self.queue.pop_front() {
                return Ok(r);
            }
            if self.disconnected {
                return Err(self.timeout());
            }
            let raw = self.inner.read()?;
            self.ingest(raw);
        }
        Err(self.timeout())
    }

    fn name(&self) -> &str {
        self.inner.name()
    }

    fn next_stamp(&self) -> Option<f64> {
        let inner = (!self.disconnected)
            .then(|| self.inner.next_stamp())
            .flatten();
        let arrival = self.queue.front().map(|(a, _)| *a);
        match (inner, arrival) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn poll(&mut self, now: f64) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        if !self.disconnected {
            for _ in 0..MAX_INGEST {
                match self.inner.poll(now)? {
                    Some(raw) => self.ingest(raw),
                    None => break,
                }
                if self.disconnected {
                    break;
                }
            }
        }
        match self.queue.front() {
            Some((arrival, _)) if *arrival <= now => Ok(self.queue.pop_front().map(|(_, r)| r)),
            None if self.disconnected => Err(self.timeout()),
            _ => Ok(None),
        }
    }
}

/// The faults a [`FaultyActuator`] injects; all off by default.
///
/// # Example
/// ```
/// let f = steer_runner::ActuatorFaults { fail_at_command: Some(5), ..Default::default() };
/// assert!(!f.failing_safe_stop);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActuatorFaults {
    /// The N-th command (from 1) fails with a device error, and every one after it.
    pub fail_at_command: Option<usize>,
    /// `safe_stop` reports a failure (after stopping the inner device).
    pub failing_safe_stop: bool,
}

/// An [`Actuator`] with injected faults.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{ActuatorFaults, FaultyActuator};
/// use steer_framework::{Actuator, IoError};
/// struct Motor;
/// impl Actuator<1> for Motor {
///     fn command(&mut self, _u: &SVector<f64, 1>) -> Result<(), IoError> { Ok(()) }
///     fn safe_stop(&mut self) -> Result<(), IoError> { Ok(()) }
/// }
/// let mut m = FaultyActuator::new(Motor, ActuatorFaults { fail_at_command: Some(2), failing_safe_stop: true });
/// assert!(m.command(&SVector::from([1.0])).is_ok());
/// assert!(m.command(&SVector::from([1.0])).is_err());
/// assert!(m.safe_stop().is_err());
/// ```
#[derive(Debug)]
pub struct FaultyActuator<A> {
    inner: A,
    faults: ActuatorFaults,
    commands: usize,
}

impl<A> FaultyActuator<A> {
    /// Wraps `inner`.
    pub fn new(inner: A, faults: ActuatorFaults) -> Self {
        Self {
            inner,
            faults,
            commands: 0,
        }
    }

    /// The wrapped actuator.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::{ActuatorFaults, FaultyActuator};
    /// use steer_framework::{Actuator, IoError};
    /// struct Motor { commands: usize }
    /// impl Actuator<1> for Motor {
    ///     fn command(&mut self, _u: &SVector<f64, 1>) -> Result<(), IoError> { self.commands += 1; Ok(()) }
    ///     fn safe_stop(&mut self) -> Result<(), IoError> { Ok(()) }
    /// }
    /// let mut m = FaultyActuator::new(Motor { commands: 0 }, ActuatorFaults { fail_at_command: Some(2), ..Default::default() });
    /// m.command(&SVector::from([1.0]))?;
    /// assert!(m.command(&SVector::from([1.0])).is_err());
    /// assert_eq!(m.inner().commands, 1); // the failed command never reached the motor
    /// # Ok::<(), IoError>(())
    /// ```
    pub fn inner(&self) -> &A {
        &self.inner
    }
}

impl<A> FaultyActuator<A> {
    fn check(&mut self, name: &str) -> Result<(), IoError> {
        self.commands += 1;
        match self.faults.fail_at_command {
            Some(n) if self.commands >= n => Err(IoError::Device {
                device: name.to_string(),
                message: format!("injected failure at command {}", self.commands),
            }),
            _ => Ok(()),
        }
    }
}

impl<A: Actuator<NU>, const NU: usize> Actuator<NU> for FaultyActuator<A> {
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        let name = self.inner.name().to_string();
        self.check(&name)?;
        self.inner.command(u)
    }

    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        let name = self.inner.name().to_string();
        self.check(&name)?;
        self.inner.command_at(t, u)
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.inner.safe_stop()?;
        if self.faults.failing_safe_stop {
            return Err(IoError::Device {
                device: self.inner.name().to_string(),
                message: "injected safe_stop failure".into(),
            });
        }
        Ok(())
    }

    fn name(&self) -> &str {
        self.inner.name()
    }
}
