//! How a run is paced and what it tolerates (docs/decisions/0013-runner.md).

use serde::Serialize;

/// What a wall-clock run does with a control step that starts later than its slot allows.
///
/// # Example
/// ```
/// assert_eq!(steer_runner::LatePolicy::default(), steer_runner::LatePolicy::Hold);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LatePolicy {
    /// Run the late step now and restart the schedule from it (the default).
    #[default]
    Hold,
    /// Drop the late step (the actuators keep their last command) and resume at the next slot.
    Skip,
    /// End the run: `safe_stop`, then [`crate::RunError::LateStep`].
    Stop,
}

/// What comes first when a reading is due at a control slot's instant.
///
/// # Example
/// ```
/// assert_eq!(steer_runner::SlotOrder::default(), steer_runner::SlotOrder::ReadingsFirst);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SlotOrder {
    /// The reading is taken before the step's command takes effect (a plant with dynamics: the
    /// default).
    #[default]
    ReadingsFirst,
    /// The step commands first and the reading sees its effect (a quasi-static plant that
    /// settles at once, e.g. the catheter).
    ControlFirst,
}

/// How the runner's clock advances.
///
/// # Example
/// ```
/// use steer_runner::{LatePolicy, Pacing};
/// let p = Pacing::WallClock { late_policy: LatePolicy::Skip, late_tolerance_s: 0.02, poll_interval_s: 1e-3, speed_up: 1.0 };
/// assert!(matches!(p, Pacing::WallClock { .. }));
/// assert_eq!(Pacing::default(), Pacing::Simulated);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Pacing {
    /// Deterministic and as fast as possible: the clock jumps to the next sensor stamp or
    /// control slot (the default).
    #[default]
    Simulated,
    /// Real time: control steps are paced by the system's monotonic clock, seconds since the
    /// run started (times `speed_up`: 1 for a real rig, more for a rig simulator that runs
    /// faster than real time); steps later than `late_tolerance_s` follow `late_policy`, and
    /// the sensors are polled every `poll_interval_s` (wall seconds) while nothing arrives.
    WallClock {
        /// What a late step does.
        late_policy: LatePolicy,
        /// How late a step may start before it counts as late, s.
        late_tolerance_s: f64,
        /// Sleep between polls when no reading arrived, s.
        poll_interval_s: f64,
        /// Run seconds per wall second (1 on hardware).
        speed_up: f64,
    },
}

/// What the runner rejects and when it stops (docs/decisions/0013-runner.md).
///
/// Every reading is checked before the estimator sees it, and a rejected one is counted and
/// logged, never passed on: non-finite values or stamp; a stamp not after the same sensor's
/// previous one (a stuck or backward clock); a stamp older than the estimator's time (a late
/// reading from a slower sensor: dropped, not re-filtered); a stamp more than `max_lead_s` ahead
/// of the runner's clock, or more than `max_lag_s` behind it (a clock that jumped back, or a
/// reading held up so long that it is no longer the device's present). A read timeout is counted as a missed reading and the run goes on. A
/// sensor with no accepted reading for longer than `sensor_timeout_s` ends the run with
/// `safe_stop`.
///
/// # Example
/// ```
/// let s = steer_runner::Safety::default();
/// assert_eq!((s.sensor_timeout_s, s.max_lead_s, s.max_lag_s), (1.0, 1.0, 1.0));
/// assert_eq!((s.max_late_steps, s.max_readings_per_period), (None, None));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Safety {
    /// Longest silence (no accepted reading) of any sensor before the run stops, s (default 1).
    pub sensor_timeout_s: f64,
    /// Largest lead of a stamp over the runner's clock before it is rejected, s (default 1).
    pub max_lead_s: f64,
    /// Largest lag of a stamp behind the runner's clock before it is rejected, s (default 1).
    pub max_lag_s: f64,
    /// Write every accepted reading to the log, not only the control steps (default off).
    pub log_readings: bool,
    /// Late control steps a wall-clock run tolerates before it stops safely with
    /// [`crate::RunError::TooManyLateSteps`] (default: no limit).
    pub max_late_steps: Option<usize>,
    /// Readings of one sensor passed to the estimator in one control period at most; the rest
    /// of that period are dropped as [`crate::Rejection::Coalesced`], so that a flood cannot
    /// starve the loop (default: no limit).
    pub max_readings_per_period: Option<usize>,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            sensor_timeout_s: 1.0,
            max_lead_s: 1.0,
            max_lag_s: 1.0,
            log_readings: false,
            max_late_steps: None,
            max_readings_per_period: None,
        }
    }
}

/// Where a sensor's readings may lie, per component (the rig's workspace: a reading outside it
/// is rejected as [`crate::Rejection::OutOfBounds`]).
///
/// # Example
/// ```
/// let b = steer_runner::Bounds::new(&[-0.1, -0.1, 0.0], &[0.1, 0.1, 0.2])?;
/// assert!(b.contains(&[0.0, 0.05, 0.1]) && !b.contains(&[1000.0, 0.0, 0.0]));
/// // a component without bounds: ±∞
/// let pose = steer_runner::Bounds::new(&[-0.1, -0.1, 0.0, f64::NEG_INFINITY], &[0.1, 0.1, 0.2, f64::INFINITY])?;
/// assert!(pose.contains(&[0.0, 0.0, 0.1, 5.0]));
/// assert!(steer_runner::Bounds::new(&[1.0], &[0.0]).is_err());
/// # Ok::<(), steer_runner::RunError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Bounds {
    /// Bounds `lo[i] ≤ value[i] ≤ hi[i]` on the first `lo.len()` components (the rest are not
    /// bounded).
    ///
    /// # Errors
    /// [`crate::RunError::Settings`] for lengths that differ, a NaN, or `lo > hi`.
    pub fn new(lo: &[f64], hi: &[f64]) -> Result<Self, crate::RunError> {
        if lo.len() != hi.len()
            || lo
                .iter()
                .zip(hi)
                .any(|(l, h)| l.is_nan() || h.is_nan() || l > h)
        {
            return Err(crate::RunError::Settings(format!(
                "bounds {lo:?} … {hi:?}: one lower and one upper bound per component, lower ≤ upper"
            )));
        }
        Ok(Self {
            lo: lo.to_vec(),
            hi: hi.to_vec(),
        })
    }

    /// Whether every bounded component of `values` lies within its bounds.
    pub fn contains(&self, values: &[f64]) -> bool {
        self.lo
            .iter()
            .zip(&self.hi)
            .zip(values)
            .all(|((l, h), v)| (*l..=*h).contains(v))
    }
}

/// Loop timing, pacing and safety.
///
/// # Example
/// ```
/// let s = steer_runner::RunSettings::simulated(0.2, 10.0);
/// assert_eq!((s.control_period, s.duration), (0.2, 10.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunSettings {
    /// Control period, s (thesis ≈ 0.2 s, 5 Hz).
    pub control_period: f64,
    /// Run length, s.
    pub duration: f64,
    /// Simulated time or wall clock.
    pub pacing: Pacing,
    /// Rejections and stops.
    pub safety: Safety,
    /// Readings or the control step first when they fall on the same instant (simulated time).
    pub slot_order: SlotOrder,
}

impl RunSettings {
    /// Simulated time with the default safety settings.
    pub fn simulated(control_period: f64, duration: f64) -> Self {
        Self {
            control_period,
            duration,
            pacing: Pacing::Simulated,
            safety: Safety::default(),
            slot_order: SlotOrder::ReadingsFirst,
        }
    }

    /// Real time on the wall clock with the default safety settings: late steps (over half a
    /// period) are held, the sensors polled every millisecond.
    ///
    /// # Example
    /// ```
    /// let s = steer_runner::RunSettings::wall_clock(0.2, 10.0);
    /// assert!(matches!(s.pacing, steer_runner::Pacing::WallClock { speed_up: 1.0, .. }));
    /// ```
    pub fn wall_clock(control_period: f64, duration: f64) -> Self {
        Self {
            pacing: Pacing::WallClock {
                late_policy: LatePolicy::Hold,
                late_tolerance_s: control_period / 2.0,
                poll_interval_s: 1e-3,
                speed_up: 1.0,
            },
            ..Self::simulated(control_period, duration)
        }
    }

    pub(crate) fn validate(&self) -> Result<(), String> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(self.control_period) && positive(self.duration)) {
            return Err(format!(
                "control period {} s and duration {} s must be finite and positive",
                self.control_period, self.duration
            ));
        }
        if !(positive(self.safety.sensor_timeout_s)
            && positive(self.safety.max_lead_s)
            && positive(self.safety.max_lag_s))
        {
            return Err(format!(
                "sensor timeout {} s and maximum stamp lead {} s and lag {} s must be finite and positive",
                self.safety.sensor_timeout_s, self.safety.max_lead_s, self.safety.max_lag_s
            ));
        }
        if self.safety.max_readings_per_period == Some(0) {
            return Err("at most 0 readings per control period would take none".into());
        }
        if let Pacing::WallClock {
            late_tolerance_s,
            poll_interval_s,
            speed_up,
            ..
        } = self.pacing
            && !(late_tolerance_s.is_finite()
                && late_tolerance_s >= 0.0
                && positive(poll_interval_s)
                && positive(speed_up))
        {
            return Err(format!(
                "late tolerance {late_tolerance_s} s must be finite and ≥ 0, poll interval \
                 {poll_interval_s} s and speed-up {speed_up} finite and positive"
            ));
        }
        Ok(())
    }
}
