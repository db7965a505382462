//! The runner's loop: control on a fixed schedule, readings in time order, every reading checked
//! before the estimator sees it, and `safe_stop` on every exit path, a panic included.

use std::error::Error;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use serde::Serialize;
use steer_framework::{Actuator, IoError, Sensor, Stamped};

use crate::clock::SharedClock;
use crate::error::Implausible;
use crate::error::RunError;
use crate::log::{LogEntry, Rejection, RunLog};
use crate::ports::{ActuatorPort, SensorPort, TypedActuator, TypedSensor};
use crate::settings::{Bounds, LatePolicy, Pacing, RunSettings, SlotOrder};

/// The error type of an application's estimator and controller.
pub type BoxError = Box<dyn Error + Send + Sync>;

/// What the application plugs into the loop: the estimator's update and the control law.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{BoxError, ClosedLoop};
/// use steer_framework::Stamped;
/// /// Proportional control of a position toward 1.
/// struct Hold { x: f64 }
/// impl ClosedLoop<1> for Hold {
///     type Record = f64;
///     fn measure(&mut self, _sensor: usize, r: &Stamped<&[f64]>) -> Result<(), BoxError> { self.x = r.value[0]; Ok(()) }
///     fn control(&mut self, _t: f64) -> Result<(SVector<f64, 1>, f64), BoxError> {
///         Ok((SVector::from([1.0 - self.x]), self.x))
///     }
/// }
/// let mut app = Hold { x: 0.25 };
/// assert_eq!(app.control(0.0).unwrap().0[0], 0.75);
/// ```
pub trait ClosedLoop<const NU: usize> {
    /// What the application logs for each control step.
    type Record;
    /// A reading of sensor `sensor` (the order the sensors were added in) passed the runner's
    /// checks: update the estimate.
    ///
    /// # Errors
    /// Any estimator failure; the runner stops the device.
    fn measure(&mut self, sensor: usize, reading: &Stamped<&[f64]>) -> Result<(), BoxError>;
    /// The command for time `t` (the actuators' inputs, concatenated in the order they were
    /// added) and the record to log for this step.
    ///
    /// # Errors
    /// Any controller failure; the runner stops the device.
    fn control(&mut self, t: f64) -> Result<(SVector<f64, NU>, Self::Record), BoxError>;
}

/// What a sensor delivered during a run.
///
/// # Example
/// ```
/// let c = steer_runner::SensorCounts { name: "camera".into(), accepted: 10, stale: 2, ..Default::default() };
/// assert_eq!(c.rejected(), 2);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct SensorCounts {
    /// The sensor's name.
    pub name: String,
    /// Readings passed to the estimator.
    pub accepted: usize,
    /// Rejected: non-finite values or stamp.
    pub non_finite: usize,
    /// Rejected: stamp not after the sensor's previous one.
    pub not_advancing: usize,
    /// Rejected: older than the estimator's time.
    pub stale: usize,
    /// Rejected: too far ahead of the runner's clock.
    pub from_the_future: usize,
    /// Rejected: too far behind the runner's clock.
    pub too_old: usize,
    /// Rejected: outside the sensor's bounds.
    pub out_of_bounds: usize,
    /// Rejected by the estimator as implausible (an innovation gate).
    pub implausible: usize,
    /// Dropped: more readings in one control period than allowed.
    pub coalesced: usize,
    /// Reads that timed out.
    pub missed: usize,
}

impl SensorCounts {
    /// All rejected readings.
    pub fn rejected(&self) -> usize {
        self.non_finite
            + self.not_advancing
            + self.stale
            + self.from_the_future
            + self.too_old
            + self.out_of_bounds
            + self.implausible
            + self.coalesced
    }

    fn count(&mut self, reason: Rejection) {
        let c = match reason {
            Rejection::NonFinite => &mut self.non_finite,
            Rejection::NotAdvancing => &mut self.not_advancing,
            Rejection::Stale => &mut self.stale,
            Rejection::FromTheFuture => &mut self.from_the_future,
            Rejection::TooOld => &mut self.too_old,
            Rejection::OutOfBounds => &mut self.out_of_bounds,
            Rejection::Implausible => &mut self.implausible,
            Rejection::Coalesced => &mut self.coalesced,
        };
        *c += 1;
    }
}

/// Why a run that succeeded ended.
///
/// # Example
/// ```
/// assert_eq!(steer_runner::RunEnd::Duration.to_string(), "duration reached");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunEnd {
    /// The run lasted its duration.
    Duration,
    /// A sensor reported the end of its data (a replayed log).
    EndOfData {
        /// The sensor.
        sensor: String,
    },
}

impl std::fmt::Display for RunEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Duration => write!(f, "duration reached"),
            Self::EndOfData { sensor } => write!(f, "{sensor}: end of data"),
        }
    }
}

/// A completed run.
///
/// # Example
/// Five seconds at 10 Hz of a simulated integrator fed back through its own sensor:
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{BoxError, ClosedLoop, LogEntry, RunEnd, RunSettings, Runner, Shared, SimulatedPlant};
/// use steer_framework::{ModelError, Plant, Scalar, Signal, Stamped};
/// use steer_plants::FullState;
/// #[derive(Clone, Copy)]
/// struct Integrator;
/// impl Plant<1, 1, 0> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("u", "m/s")] }
///     fn derivative<D: Scalar>(&self, _x: &SVector<D, 1>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(*u) }
/// }
/// struct Hold;
/// impl ClosedLoop<1> for Hold {
///     type Record = ();
///     fn measure(&mut self, _: usize, _: &Stamped<&[f64]>) -> Result<(), BoxError> { Ok(()) }
///     fn control(&mut self, _t: f64) -> Result<(SVector<f64, 1>, ()), BoxError> { Ok((SVector::zeros(), ())) }
/// }
/// let sim = SimulatedPlant::<_, _, 1, 1, 0, 1>::new(Integrator, FullState::new(Integrator.states()),
///     SVector::zeros(), SVector::zeros(), 50.0, 0)?;
/// let device = Shared::new("integrator", sim);
/// let mut runner = Runner::<1>::new(RunSettings::simulated(0.1, 5.0))?
///     .with_sensor(device.clone())
///     .with_actuator(device.clone());
/// let summary = runner.run(&mut Hold, &mut |_: &LogEntry<'_, ()>| Ok(()))?;
/// assert_eq!((summary.control_steps, summary.late_steps, summary.skipped_steps), (51, 0, 0));
/// assert!(matches!(summary.end, RunEnd::Duration) && (summary.t_end - 5.0).abs() < 1e-9);
/// assert_eq!(summary.sensors[0].name, "integrator");
/// assert!(summary.sensors[0].accepted >= 250); // 50 Hz for 5 s
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Control steps run.
    pub control_steps: usize,
    /// Steps that started late (wall clock).
    pub late_steps: usize,
    /// Late steps dropped by [`LatePolicy::Skip`].
    pub skipped_steps: usize,
    /// Per sensor, in the order they were added.
    pub sensors: Vec<SensorCounts>,
    /// Why it ended.
    pub end: RunEnd,
    /// The runner's clock at the end, s.
    pub t_end: f64,
}

struct SensorSlot<'a> {
    port: Box<dyn SensorPort + 'a>,
    counts: SensorCounts,
    last_stamp: f64,
    last_accepted: f64,
    /// Not polled again for a reading due at or before this time (after an empty poll, a
    /// timeout, or too many polls at one instant).
    blocked_at: Option<f64>,
    /// The clock instant of the last poll and how many polls it has seen.
    polls: (f64, usize),
    /// A monitor: its readings neither advance nor are held to the estimator's time, and its
    /// silence does not stop the run.
    monitor: bool,
    /// Where its readings may lie.
    bounds: Option<Bounds>,
    /// Why its last reading was rejected, cleared by an accepted one.
    last_rejection: Option<Rejection>,
    /// The control period (its index) of the last reading passed on, and how many it has had.
    period_readings: (i64, usize),
}

impl SensorSlot<'_> {
    /// Whether a reading due at `t` may be polled.
    fn eligible(&self, t: f64) -> bool {
        !self.blocked_at.is_some_and(|b| t <= b)
    }

    /// Counts a poll at `now`; past [`MAX_PER_INSTANT`] polls at one instant the sensor is
    /// blocked until the clock moves (a sensor whose schedule does not advance).
    fn count_poll(&mut self, now: f64) {
        if self.polls.0.to_bits() == now.to_bits() {
            self.polls.1 += 1;
        } else {
            self.polls = (now, 1);
        }
        if self.polls.1 >= MAX_PER_INSTANT {
            self.blocked_at = Some(now);
        }
    }
}

enum Take {
    Nothing,
    Accepted,
    Rejected,
    EndOfData,
}

enum Clock {
    Simulated(f64),
    /// The start and the run seconds per wall second.
    Wall(Instant, f64),
}

impl Clock {
    fn now(&self) -> f64 {
        match self {
            Self::Simulated(t) => *t,
            Self::Wall(start, speed_up) => start.elapsed().as_secs_f64() * speed_up,
        }
    }
    fn advance_to(&mut self, t: f64) {
        match self {
            Self::Simulated(now) => *now = now.max(t),
            Self::Wall(start, speed_up) => {
                let wait = t / *speed_up - start.elapsed().as_secs_f64();
                if wait > 0.0 {
                    std::thread::sleep(Duration::from_secs_f64(wait));
                }
            }
        }
    }
}

struct Progress {
    stage: &'static str,
    t: f64,
}

/// Tolerance of the schedule's comparisons, s.
const EPS: f64 = 1e-9;
/// Polls of one sensor at one clock instant (and in one wall-clock pass) at most.
const MAX_PER_INSTANT: usize = 64;

/// The one closed-loop runner: sensors (each at its own rate) feed the application's estimator,
/// the application's controller commands the actuators on a fixed schedule, every step is logged
/// as it happens, and every exit path (an error, a rejected safety check, a panic) stops the
/// actuators (docs/decisions/0013-runner.md).
///
/// # Example
/// A first-order plant `ẋ = u` held at 1 by proportional control through the simulated device.
/// ```
/// use nalgebra::SVector;
/// use steer_runner::{BoxError, ClosedLoop, LogEntry, RunSettings, Runner, Shared, SimulatedPlant};
/// use steer_framework::{ModelError, Plant, Scalar, Signal, Stamped};
/// use steer_plants::FullState;
/// #[derive(Clone, Copy)]
/// struct Integrator;
/// impl Plant<1, 1, 0> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("u", "m/s")] }
///     fn derivative<D: Scalar>(&self, _x: &SVector<D, 1>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(*u) }
/// }
/// struct Toward1 { x: f64 }
/// impl ClosedLoop<1> for Toward1 {
///     type Record = ();
///     fn measure(&mut self, _: usize, r: &Stamped<&[f64]>) -> Result<(), BoxError> { self.x = r.value[0]; Ok(()) }
///     fn control(&mut self, _t: f64) -> Result<(SVector<f64, 1>, ()), BoxError> { Ok((SVector::from([2.0 * (1.0 - self.x)]), ())) }
/// }
/// let sim = SimulatedPlant::<_, _, 1, 1, 0, 1>::new(Integrator, FullState::new(Integrator.states()),
///     SVector::zeros(), SVector::zeros(), 50.0, 0)?;
/// let device = Shared::new("integrator", sim);
/// let mut runner = Runner::<1>::new(RunSettings::simulated(0.1, 5.0))?
///     .with_sensor(device.clone())
///     .with_actuator(device.clone());
/// let summary = runner.run(&mut Toward1 { x: 0.0 }, &mut |_: &LogEntry<'_, ()>| Ok(()))?;
/// assert_eq!(summary.control_steps, 51);
/// assert!((device.with(|d| d.state()[0]).unwrap() - 1.0).abs() < 1e-3);
/// assert!(device.with(|d| d.is_stopped()).unwrap());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Runner<'a, const NU: usize> {
    settings: RunSettings,
    sensors: Vec<SensorSlot<'a>>,
    actuators: Vec<Box<dyn ActuatorPort + 'a>>,
    clock: Option<Box<dyn SharedClock + 'a>>,
}

impl<'a, const NU: usize> Runner<'a, NU> {
    /// A runner with no devices yet.
    ///
    /// # Errors
    /// [`RunError::Settings`] for a non-positive period, duration, timeout or poll interval.
    pub fn new(settings: RunSettings) -> Result<Self, RunError> {
        settings.validate().map_err(RunError::Settings)?;
        Ok(Self {
            settings,
            sensors: Vec::new(),
            actuators: Vec::new(),
            clock: None,
        })
    }

    /// Shares the run's simulated clock with the devices (a simulator in lock step over a
    /// link): before the clock moves on to a control slot, every reading up to it is released
    /// ([`SharedClock::release`]; the slot's own instant included when readings come first).
    /// Only a run in [`Pacing::Simulated`] takes one; its figures then do not depend on how fast
    /// either end runs.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::{BoxError, ClosedLoop, LogEntry, RunSettings, Runner, SharedClock};
    /// use steer_framework::{Actuator, IoError, Stamped};
    /// struct Asked(std::rc::Rc<std::cell::RefCell<Vec<f64>>>);
    /// impl SharedClock for Asked {
    ///     fn release(&mut self, until: f64, _: bool) -> Result<(), IoError> { self.0.borrow_mut().push(until); Ok(()) }
    /// }
    /// struct Idle;
    /// impl Actuator<1> for Idle {
    ///     fn command(&mut self, _: &SVector<f64, 1>) -> Result<(), IoError> { Ok(()) }
    ///     fn safe_stop(&mut self) -> Result<(), IoError> { Ok(()) }
    /// }
    /// struct Zero;
    /// impl ClosedLoop<1> for Zero {
    ///     type Record = ();
    ///     fn measure(&mut self, _: usize, _: &Stamped<&[f64]>) -> Result<(), BoxError> { Ok(()) }
    ///     fn control(&mut self, _: f64) -> Result<(SVector<f64, 1>, ()), BoxError> { Ok((SVector::zeros(), ())) }
    /// }
    /// let asked = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    /// let mut runner = Runner::<1>::new(RunSettings::simulated(0.5, 1.0))?
    ///     .with_actuator(Idle)
    ///     .with_shared_clock(Asked(asked.clone()));
    /// runner.run(&mut Zero, &mut |_: &LogEntry<'_, ()>| Ok(()))?;
    /// assert_eq!(*asked.borrow(), [0.5, 1.0]);
    /// # Ok::<(), steer_runner::RunError>(())
    /// ```
    #[must_use]
    pub fn with_shared_clock(mut self, clock: impl SharedClock + 'a) -> Self {
        self.clock = Some(Box::new(clock));
        self
    }

    /// Adds a sensor; its readings reach [`ClosedLoop::measure`] with its index (the order of
    /// adding, from 0).
    #[must_use]
    pub fn with_sensor<S: Sensor<NY> + 'a, const NY: usize>(self, sensor: S) -> Self {
        self.add_sensor(sensor, false, None)
    }

    /// Adds a sensor whose readings must lie within `bounds` (the rig's workspace); one outside
    /// is rejected as [`Rejection::OutOfBounds`], counted and logged, never passed on.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::{Bounds, BoxError, ClosedLoop, LogEntry, RunSettings, Runner};
    /// use steer_framework::{Actuator, IoError, Sensor, Stamped};
    /// // a tracker that jumps to 1 km at its third frame
    /// struct Jumps(usize);
    /// impl Sensor<1> for Jumps {
    ///     fn read(&mut self) -> Result<Stamped<SVector<f64, 1>>, IoError> {
    ///         self.0 += 1;
    ///         let x = if self.0 == 3 { 1000.0 } else { 0.01 };
    ///         Ok(Stamped { t: self.0 as f64 * 0.1, value: SVector::from([x]) })
    ///     }
    ///     fn next_stamp(&self) -> Option<f64> { Some((self.0 + 1) as f64 * 0.1) }
    /// }
    /// struct Idle;
    /// impl Actuator<1> for Idle {
    ///     fn command(&mut self, _: &SVector<f64, 1>) -> Result<(), IoError> { Ok(()) }
    ///     fn safe_stop(&mut self) -> Result<(), IoError> { Ok(()) }
    /// }
    /// struct Max(f64);
    /// impl ClosedLoop<1> for Max {
    ///     type Record = ();
    ///     fn measure(&mut self, _: usize, r: &Stamped<&[f64]>) -> Result<(), BoxError> { self.0 = self.0.max(r.value[0]); Ok(()) }
    ///     fn control(&mut self, _: f64) -> Result<(SVector<f64, 1>, ()), BoxError> { Ok((SVector::zeros(), ())) }
    /// }
    /// let mut app = Max(0.0);
    /// let summary = Runner::<1>::new(RunSettings::simulated(0.1, 1.0))?
    ///     .with_sensor_within(Jumps(0), Bounds::new(&[-0.1], &[0.1])?)
    ///     .with_actuator(Idle)
    ///     .run(&mut app, &mut |_: &LogEntry<'_, ()>| Ok(()))?;
    /// assert_eq!((app.0, summary.sensors[0].out_of_bounds), (0.01, 1));
    /// # Ok::<(), steer_runner::RunError>(())
    /// ```
    #[must_use]
    pub fn with_sensor_within<S: Sensor<NY> + 'a, const NY: usize>(
        self,
        sensor: S,
        bounds: Bounds,
    ) -> Self {
        self.add_sensor(sensor, false, Some(bounds))
    }

    /// Adds a monitor: a sensor whose readings reach [`ClosedLoop::measure`] (with its index,
    /// counted with the sensors) for the record, not for the estimator. Its readings are
    /// checked (finite, advancing, not too far ahead) but neither advance the estimator's time
    /// nor are dropped as stale against it, and its silence does not stop the run: a
    /// simulator's true tip, a force sensor logged beside the loop, a device that may be absent.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::{BoxError, ClosedLoop, RunSettings, Runner};
    /// use steer_framework::{Actuator, IoError, Sensor, Stamped};
    /// // a monitor that falls silent after its first reading; the run goes on
    /// struct Once(bool);
    /// impl Sensor<1> for Once {
    ///     fn read(&mut self) -> Result<Stamped<SVector<f64, 1>>, IoError> {
    ///         self.0 = true;
    ///         Ok(Stamped { t: 0.0, value: SVector::from([1.0]) })
    ///     }
    ///     fn next_stamp(&self) -> Option<f64> { (!self.0).then_some(0.0) }
    /// }
    /// struct Count(usize);
    /// impl ClosedLoop<1> for Count {
    ///     type Record = ();
    ///     fn measure(&mut self, _: usize, _: &Stamped<&[f64]>) -> Result<(), BoxError> { self.0 += 1; Ok(()) }
    ///     fn control(&mut self, _: f64) -> Result<(SVector<f64, 1>, ()), BoxError> { Ok((SVector::zeros(), ())) }
    /// }
    /// struct Idle;
    /// impl Actuator<1> for Idle {
    ///     fn command(&mut self, _: &SVector<f64, 1>) -> Result<(), IoError> { Ok(()) }
    ///     fn safe_stop(&mut self) -> Result<(), IoError> { Ok(()) }
    /// }
    /// let mut settings = RunSettings::simulated(0.1, 5.0);
    /// settings.safety.sensor_timeout_s = 1.0;
    /// let mut app = Count(0);
    /// let mut log = |_: &steer_runner::LogEntry<'_, ()>| Ok(());
    /// let summary = Runner::<1>::new(settings)?.with_monitor(Once(false)).with_actuator(Idle).run(&mut app, &mut log)?;
    /// assert_eq!((app.0, summary.control_steps), (1, 51));
    /// # Ok::<(), steer_runner::RunError>(())
    /// ```
    #[must_use]
    pub fn with_monitor<S: Sensor<NY> + 'a, const NY: usize>(self, sensor: S) -> Self {
        self.add_sensor(sensor, true, None)
    }

    fn add_sensor<S: Sensor<NY> + 'a, const NY: usize>(
        mut self,
        sensor: S,
        monitor: bool,
        bounds: Option<Bounds>,
    ) -> Self {
        self.sensors.push(SensorSlot {
            counts: SensorCounts {
                name: sensor.name().to_string(),
                ..SensorCounts::default()
            },
            port: Box::new(TypedSensor::<S, NY>::new(sensor)),
            last_stamp: f64::NEG_INFINITY,
            last_accepted: 0.0,
            blocked_at: None,
            polls: (f64::NAN, 0),
            monitor,
            bounds,
            last_rejection: None,
            period_readings: (i64::MIN, 0),
        });
        self
    }

    /// Adds an actuator; it receives the next `K` components of the controller's command.
    #[must_use]
    pub fn with_actuator<A: Actuator<K> + 'a, const K: usize>(mut self, actuator: A) -> Self {
        self.actuators
            .push(Box::new(TypedActuator::<A, K> { actuator }));
        self
    }

    /// Runs the loop from `t = 0` to the duration: a control step at every slot `k·period`,
    /// the sensors' readings in time order in between. Every path out of here, a panic in the
    /// application or a device included, has called `safe_stop` on every actuator first.
    ///
    /// # Errors
    /// [`RunError`] naming the stage, the device or sensor, and the time.
    pub fn run<L: ClosedLoop<NU>>(
        &mut self,
        app: &mut L,
        log: &mut dyn RunLog<L::Record>,
    ) -> Result<RunSummary, RunError> {
        if self.clock.is_some() && self.settings.pacing != Pacing::Simulated {
            return Err(RunError::Settings(
                "a shared clock runs in simulated time: the devices release readings when asked, not on the wall clock".into(),
            ));
        }
        let dims: usize = self.actuators.iter().map(|a| a.dim()).sum();
        if self.actuators.is_empty() || dims != NU {
            return Err(RunError::Settings(format!(
                "the actuators take {dims} command components in all, the controller gives {NU}"
            )));
        }
        for s in &mut self.sensors {
            s.counts = SensorCounts {
                name: s.counts.name.clone(),
                ..SensorCounts::default()
            };
            s.last_stamp = f64::NEG_INFINITY;
            s.last_accepted = 0.0;
            s.blocked_at = None;
            s.polls = (f64::NAN, 0);
            s.last_rejection = None;
            s.period_readings = (i64::MIN, 0);
        }
        let mut progress = Progress {
            stage: "start",
            t: 0.0,
        };
        let result = catch_unwind(AssertUnwindSafe(|| self.drive(app, log, &mut progress)))
            .unwrap_or_else(|panic| {
                Err(RunError::Panicked {
                    stage: progress.stage,
                    t: progress.t,
                    message: panic_message(panic.as_ref()),
                })
            });
        let failures = self.stop_all();
        let outcome = match &result {
            Ok(s) => s.end.to_string(),
            Err(e) => e.to_string(),
        };
        let end = catch_unwind(AssertUnwindSafe(|| {
            log.write(&LogEntry::End {
                t: progress.t,
                outcome: &outcome,
            })
        }));
        match (result, failures.is_empty()) {
            (Ok(summary), true) => match end {
                Ok(Ok(())) => Ok(summary),
                Ok(Err(source)) => Err(RunError::Log {
                    t: progress.t,
                    source,
                }),
                Err(panic) => Err(RunError::Panicked {
                    stage: "log",
                    t: progress.t,
                    message: panic_message(panic.as_ref()),
                }),
            },
            (Ok(_), false) => Err(RunError::SafeStop {
                failures,
                cause: None,
            }),
            (Err(e), true) => Err(e),
            (Err(e), false) => Err(RunError::SafeStop {
                failures,
                cause: Some(Box::new(e)),
            }),
        }
    }

    /// `safe_stop` on every actuator, each attempted whatever the others did.
    fn stop_all(&mut self) -> Vec<String> {
        let mut failures = Vec::new();
        for a in &mut self.actuators {
            match catch_unwind(AssertUnwindSafe(|| a.safe_stop())) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => failures.push(format!("{}: {e}", a.name())),
                Err(panic) => failures.push(format!(
                    "{}: safe_stop panicked: {}",
                    a.name(),
                    panic_message(panic.as_ref())
                )),
            }
        }
        failures
    }

    fn drive<L: ClosedLoop<NU>>(
        &mut self,
        app: &mut L,
        log: &mut dyn RunLog<L::Record>,
        progress: &mut Progress,
    ) -> Result<RunSummary, RunError> {
        let RunSettings {
            control_period: period,
            duration,
            pacing,
            safety,
            slot_order,
        } = self.settings;
        let mut clock = match pacing {
            Pacing::Simulated => Clock::Simulated(0.0),
            Pacing::WallClock { speed_up, .. } => Clock::Wall(Instant::now(), speed_up),
        };
        let mut summary = RunSummary {
            control_steps: 0,
            late_steps: 0,
            skipped_steps: 0,
            sensors: Vec::new(),
            end: RunEnd::Duration,
            t_end: 0.0,
        };
        let mut next_control = 0.0;
        let mut estimator_t = f64::NEG_INFINITY;
        // how far the shared clock has released readings, and whether the last instant's too
        let mut released = f64::NEG_INFINITY;
        let mut last_released = false;
        loop {
            let now = clock.now();
            progress.t = now;
            if now + EPS >= next_control {
                let slot = next_control;
                next_control = slot + period;
                let mut run_step = true;
                if let Pacing::WallClock {
                    late_policy,
                    late_tolerance_s,
                    ..
                } = pacing
                    && now - slot > late_tolerance_s
                {
                    summary.late_steps += 1;
                    if let Some(allowed) = safety.max_late_steps
                        && summary.late_steps > allowed
                    {
                        return Err(RunError::TooManyLateSteps {
                            t: now,
                            late_steps: summary.late_steps,
                            allowed,
                        });
                    }
                    progress.stage = "log";
                    log.write(&LogEntry::Late {
                        t: now,
                        scheduled_t: slot,
                        policy: late_policy,
                    })
                    .map_err(|source| RunError::Log { t: now, source })?;
                    match late_policy {
                        LatePolicy::Stop => {
                            return Err(RunError::LateStep {
                                t: now,
                                scheduled_t: slot,
                                late_s: now - slot,
                            });
                        }
                        LatePolicy::Hold => next_control = now + period,
                        LatePolicy::Skip => {
                            run_step = false;
                            summary.skipped_steps += 1;
                            next_control = slot + period * ((now - slot) / period).floor() + period;
                        }
                    }
                }
                if run_step {
                    self.control_step(app, log, progress, now, slot)?;
                    summary.control_steps += 1;
                }
            }
            // the run ends once nothing more is due at or before the duration's instant; a
            // shared clock that released up to the last slot's instant but not at it (control
            // first) releases that instant's readings too, as a run in process takes them
            if now >= duration - EPS
                && slot_order == SlotOrder::ControlFirst
                && !last_released
                && let Some(clock) = self.clock.as_mut()
            {
                progress.stage = "clock";
                clock.release(now, true).map_err(|source| RunError::Io {
                    stage: "clock",
                    device: "shared clock".into(),
                    t: now,
                    source,
                })?;
                last_released = true;
            }
            if now >= duration - EPS && !self.due_now(now) {
                return Ok(self.finish(summary, RunEnd::Duration, now));
            }
            for s in self.sensors.iter().filter(|s| !s.monitor) {
                let silent = now - s.last_accepted;
                if silent > safety.sensor_timeout_s {
                    return Err(RunError::SensorSilent {
                        sensor: s.counts.name.clone(),
                        t: now,
                        silent_s: silent,
                        timeout_s: safety.sensor_timeout_s,
                        last_rejection: s.last_rejection,
                    });
                }
            }
            // the run ends at the first event at or after the duration; the slot due then runs
            let horizon = next_control;
            match pacing {
                Pacing::Simulated => {
                    if horizon > released
                        && let Some(clock) = self.clock.as_mut()
                    {
                        progress.stage = "clock";
                        let inclusive = slot_order == SlotOrder::ReadingsFirst;
                        clock
                            .release(horizon, inclusive)
                            .map_err(|source| RunError::Io {
                                stage: "clock",
                                device: "shared clock".into(),
                                t: now,
                                source,
                            })?;
                        released = horizon;
                    }
                    if let Some((i, t)) = self.next_due(now, horizon) {
                        clock.advance_to(t);
                        let at = clock.now();
                        progress.t = at;
                        if slot_order == SlotOrder::ControlFirst && at + EPS >= next_control {
                            // the slot's step runs first, at the reading's instant
                            continue;
                        }
                        if let Take::EndOfData =
                            self.take(i, at, app, log, progress, &mut estimator_t)?
                        {
                            return Ok(self.end_of_data(summary, i, at));
                        }
                        continue;
                    }
                    // sensors without a schedule deliver what they hold at this instant, once
                    let mut end = None;
                    for i in 0..self.sensors.len() {
                        if self.sensors[i].port.next_stamp().is_none()
                            && self.sensors[i].eligible(now)
                        {
                            let took = self.take(i, now, app, log, progress, &mut estimator_t)?;
                            self.sensors[i].blocked_at = Some(now);
                            if let Take::EndOfData = took {
                                end = Some(i);
                                break;
                            }
                        }
                    }
                    if let Some(i) = end {
                        return Ok(self.end_of_data(summary, i, now));
                    }
                    clock.advance_to(horizon);
                }
                Pacing::WallClock {
                    poll_interval_s,
                    speed_up,
                    ..
                } => {
                    let mut arrived = false;
                    for i in 0..self.sensors.len() {
                        self.sensors[i].blocked_at = None;
                        for _ in 0..MAX_PER_INSTANT {
                            match self.take(i, now, app, log, progress, &mut estimator_t)? {
                                Take::Nothing => break,
                                Take::EndOfData => return Ok(self.end_of_data(summary, i, now)),
                                Take::Accepted | Take::Rejected => arrived = true,
                            }
                        }
                    }
                    if !arrived {
                        clock.advance_to((now + poll_interval_s * speed_up).min(horizon));
                    }
                }
            }
        }
    }

    fn control_step<L: ClosedLoop<NU>>(
        &mut self,
        app: &mut L,
        log: &mut dyn RunLog<L::Record>,
        progress: &mut Progress,
        now: f64,
        slot: f64,
    ) -> Result<(), RunError> {
        progress.stage = "controller";
        let (u, record) = app
            .control(now)
            .map_err(|source| RunError::Controller { t: now, source })?;
        if u.iter().any(|v| !v.is_finite()) {
            return Err(RunError::Controller {
                t: now,
                source: format!("non-finite command {:?}", u.as_slice()).into(),
            });
        }
        progress.stage = "actuator";
        let mut offset = 0;
        for a in &mut self.actuators {
            let k = a.dim();
            a.command_at(now, &u.as_slice()[offset..offset + k])
                .map_err(|source| RunError::Io {
                    stage: "command",
                    device: a.name().to_string(),
                    t: now,
                    source,
                })?;
            offset += k;
        }
        progress.stage = "log";
        log.write(&LogEntry::Step {
            t: now,
            scheduled_t: slot,
            command: u.as_slice(),
            record: &record,
        })
        .map_err(|source| RunError::Log { t: now, source })
    }

    /// Polls sensor `i` once at `now` and passes an acceptable reading to the estimator.
    fn take<L: ClosedLoop<NU>>(
        &mut self,
        i: usize,
        now: f64,
        app: &mut L,
        log: &mut dyn RunLog<L::Record>,
        progress: &mut Progress,
        estimator_t: &mut f64,
    ) -> Result<Take, RunError> {
        let safety = self.settings.safety;
        let slot = &mut self.sensors[i];
        progress.stage = "sensor";
        slot.count_poll(now);
        let stamp = match slot.port.poll(now) {
            Ok(Some(t)) => t,
            Ok(None) => {
                slot.blocked_at = Some(now);
                return Ok(Take::Nothing);
            }
            Err(IoError::Timeout { .. }) => {
                slot.counts.missed += 1;
                slot.blocked_at = Some(now);
                progress.stage = "log";
                log.write(&LogEntry::Missed {
                    t: now,
                    sensor: &slot.counts.name,
                })
                .map_err(|source| RunError::Log { t: now, source })?;
                return Ok(Take::Nothing);
            }
            Err(IoError::EndOfData { .. }) => return Ok(Take::EndOfData),
            Err(source) => {
                return Err(RunError::Io {
                    stage: "read",
                    device: slot.counts.name.clone(),
                    t: now,
                    source,
                });
            }
        };
        let values = slot.port.values();
        // the control period this reading falls in (for the cap on readings per period)
        let period = (now / self.settings.control_period).floor() as i64;
        let over_cap = self
            .settings
            .safety
            .max_readings_per_period
            .is_some_and(|cap| slot.period_readings.0 == period && slot.period_readings.1 >= cap);
        let rejection = if !stamp.is_finite() || values.iter().any(|v| !v.is_finite()) {
            Some(Rejection::NonFinite)
        } else if stamp <= slot.last_stamp {
            Some(Rejection::NotAdvancing)
        } else if !slot.monitor && stamp < *estimator_t {
            Some(Rejection::Stale)
        } else if stamp > now + safety.max_lead_s {
            Some(Rejection::FromTheFuture)
        } else if stamp < now - safety.max_lag_s {
            Some(Rejection::TooOld)
        } else if slot.bounds.as_ref().is_some_and(|b| !b.contains(values)) {
            Some(Rejection::OutOfBounds)
        } else if over_cap {
            Some(Rejection::Coalesced)
        } else {
            None
        };
        if let Some(reason) = rejection {
            return Self::reject(slot, log, progress, now, stamp, reason);
        }
        progress.stage = "estimator";
        let measured = app.measure(
            i,
            &Stamped {
                t: stamp,
                value: values,
            },
        );
        if slot.period_readings.0 == period {
            slot.period_readings.1 += 1;
        } else {
            slot.period_readings = (period, 1);
        }
        match measured {
            Ok(()) => {}
            Err(source) if source.downcast_ref::<Implausible>().is_some() => {
                return Self::reject(slot, log, progress, now, stamp, Rejection::Implausible);
            }
            Err(source) => {
                return Err(RunError::Estimator {
                    t: now,
                    sensor: slot.counts.name.clone(),
                    source,
                });
            }
        }
        if safety.log_readings {
            progress.stage = "log";
            log.write(&LogEntry::Reading {
                t: stamp,
                sensor: &slot.counts.name,
                values,
            })
            .map_err(|source| RunError::Log { t: now, source })?;
        }
        slot.counts.accepted += 1;
        slot.last_stamp = stamp;
        slot.last_accepted = now;
        slot.last_rejection = None;
        if !slot.monitor {
            *estimator_t = estimator_t.max(stamp);
        }
        Ok(Take::Accepted)
    }

    /// Counts and logs a rejected reading.
    fn reject<R>(
        slot: &mut SensorSlot<'_>,
        log: &mut dyn RunLog<R>,
        progress: &mut Progress,
        now: f64,
        stamp: f64,
        reason: Rejection,
    ) -> Result<Take, RunError> {
        slot.counts.count(reason);
        slot.last_rejection = Some(reason);
        progress.stage = "log";
        log.write(&LogEntry::Rejected {
            t: now,
            sensor: &slot.counts.name,
            stamp,
            reason,
        })
        .map_err(|source| RunError::Log { t: now, source })?;
        Ok(Take::Rejected)
    }

    /// The scheduled sensor whose next reading is due first, no later than `horizon`, and
    /// when (not before `now`).
    fn next_due(&self, now: f64, horizon: f64) -> Option<(usize, f64)> {
        self.sensors
            .iter()
            .enumerate()
            .filter_map(|(i, s)| {
                let t = s.port.next_stamp()?.max(now);
                (s.eligible(t) && t <= horizon + EPS).then_some((i, t))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Whether a scheduled sensor has a reading due at this instant (simulated time).
    fn due_now(&self, now: f64) -> bool {
        matches!(self.settings.pacing, Pacing::Simulated) && self.next_due(now, now).is_some()
    }

    fn end_of_data(&self, summary: RunSummary, i: usize, now: f64) -> RunSummary {
        let sensor = self.sensors[i].counts.name.clone();
        self.finish(summary, RunEnd::EndOfData { sensor }, now)
    }

    fn finish(&self, mut summary: RunSummary, end: RunEnd, now: f64) -> RunSummary {
        summary.sensors = self.sensors.iter().map(|s| s.counts.clone()).collect();
        summary.end = end;
        summary.t_end = now;
        summary
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}
