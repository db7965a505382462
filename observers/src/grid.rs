//! The time grid of a filter pass: the start, every measurement time and every input switch,
//! optionally subdivided so that no model step exceeds a maximum.

use nalgebra::SVector;
use steer_framework::{DiscretePlant, InputSchedule, MeasurementLog};

use crate::{EstimationError, StateSpaceModel};

/// Times closer than this (seconds) are one grid point.
pub const TIME_MERGE_TOLERANCE: f64 = 1e-9;

/// The number of equal pieces an interval of `dt` seconds is split into so that none exceeds
/// `max_step`. An interval within a relative 1e-9 of a whole multiple of `max_step` is that
/// multiple: round-off in `dt` never adds a piece (0.3 s at a 0.1 s maximum is 3 steps of 0.1 s).
///
/// # Example
/// ```
/// use steer_observers::substeps;
/// assert_eq!(substeps(3.0 * 0.1, 0.1), 3); // 0.30000000000000004 / 0.1
/// assert_eq!(substeps(0.25, 0.1), 3);
/// assert_eq!(substeps(0.05, 0.1), 1);
/// ```
pub fn substeps(dt: f64, max_step: f64) -> usize {
    let ratio = dt / max_step;
    let whole = ratio.round();
    if whole >= 1.0 && (ratio - whole).abs() <= 1e-9 * whole {
        whole as usize
    } else {
        ratio.ceil().max(1.0) as usize
    }
}

/// Grid points and, for each, the measurements applied there (sensor index in the model,
/// record index in the log), in log order.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{ProcessNoise, SensorModel, StateSpaceModel, TimeGrid};
/// use steer_plants::{MagneticNeedle, PositionCameraXY};
/// let model = StateSpaceModel::new(Discretized::new(MagneticNeedle::default(), Rk4), SVector::from([10.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-7))?
///     .with_sensor(SensorModel::<_, 2>::new("camera", PositionCameraXY), DMatrix::identity(2, 2) * 3e-9)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([0.002, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")])])?;
/// log.push(0.5, 0, vec![0.0, -0.001])?;
/// let grid = TimeGrid::build(&model, &u, &log, 0.0, Some(0.2), None)?;
/// assert_eq!(grid.times.len(), 4); // 0, 0.2, 0.4, 0.5
/// assert_eq!(grid.updates[3], vec![(0, 0)]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct TimeGrid {
    /// Grid times, strictly increasing, seconds.
    pub times: Vec<f64>,
    /// Measurements at each grid time: `(sensor index in the model, record index in the log)`.
    pub updates: Vec<Vec<(usize, usize)>>,
    /// The index of the input schedule's value in force at each grid time (found once, so a
    /// pass does not search the schedule at every point).
    pub input_index: Vec<usize>,
}

impl TimeGrid {
    /// The input in force at grid point `n`, from the schedule the grid was built with.
    ///
    /// # Errors
    /// [`EstimationError::Settings`] when `n` or the schedule does not match the grid.
    ///
    /// # Example
    /// The input switches at 0.3 s; grid points at 0.2 s and 0.4 s see the values on either side:
    /// ```
    /// use nalgebra::{DMatrix, SMatrix, SVector};
    /// use steer_framework::{Discretized, InputSchedule, Rk4, Signal};
    /// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
    /// use steer_observers::{ProcessNoise, SensorModel, StateSpaceModel, TimeGrid};
    /// use steer_plants::{MagneticNeedle, PositionCameraXY};
    /// let model = StateSpaceModel::new(Discretized::new(MagneticNeedle::default(), Rk4), SVector::from([10.0]),
    ///     ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-7))?
    ///     .with_sensor(SensorModel::<_, 2>::new("camera", PositionCameraXY), DMatrix::identity(2, 2) * 3e-9)?;
    /// let mut u = InputSchedule::new();
    /// u.push(0.0, SVector::from([0.002, 0.0, 0.0, 0.0]))?;
    /// u.push(0.3, SVector::from([0.001, 0.0, 0.0, 0.0]))?;
    /// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")])])?;
    /// log.push(0.5, 0, vec![0.0, -0.001])?;
    /// let grid = TimeGrid::build(&model, &u, &log, 0.0, Some(0.2), None)?;
    /// assert_eq!(grid.input(&u, 1)?[0], 0.002); // t = 0.2 s
    /// assert_eq!(grid.input(&u, 2)?[0], 0.001); // t = 0.4 s
    /// assert!(grid.input(&u, 9).is_err()); // no such grid point
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn input<const NU: usize>(
        &self,
        schedule: &InputSchedule<NU>,
        n: usize,
    ) -> Result<SVector<f64, NU>, EstimationError> {
        self.input_index
            .get(n)
            .and_then(|&k| schedule.values().get(k))
            .copied()
            .ok_or_else(|| EstimationError::Settings {
                name: "input schedule",
                why: format!(
                    "grid point {n} has no input in a schedule of {}",
                    schedule.values().len()
                ),
            })
    }
}

impl TimeGrid {
    /// Builds the grid from `t0` to the last measurement (or `t_end` if later).
    ///
    /// # Errors
    /// [`EstimationError::Data`]/[`EstimationError::Settings`] for a measurement before `t0`, a
    /// sensor the model does not have, a size mismatch, or an invalid `max_step`.
    pub fn build<F, const NX: usize, const NU: usize, const NP: usize>(
        model: &StateSpaceModel<F, NX, NU, NP>,
        inputs: &InputSchedule<NU>,
        log: &MeasurementLog,
        t0: f64,
        max_step: Option<f64>,
        t_end: Option<f64>,
    ) -> Result<Self, EstimationError>
    where
        F: DiscretePlant<NX, NU, NP>,
    {
        if let Some(h) = max_step
            && !(h.is_finite() && h > 0.0)
        {
            return Err(EstimationError::Settings {
                name: "max_step",
                why: format!("must be finite and > 0, got {h}"),
            });
        }
        let first_input = inputs.index_at(t0)?;
        // map the log's sensors onto the model's
        let mut channel_to_sensor = Vec::with_capacity(log.channels().len());
        for c in log.channels() {
            let j = model.sensor_index(&c.name)?;
            let ny = model.sensors[j].model.dimension();
            if ny != c.dimension() {
                return Err(EstimationError::Settings {
                    name: "measurements",
                    why: format!(
                        "sensor `{}` has {ny} outputs in the model, {} in the data",
                        c.name,
                        c.dimension()
                    ),
                });
            }
            channel_to_sensor.push(j);
        }
        let last_meas = log.records().last().map_or(t0, |r| r.t);
        let end = t_end.map_or(last_meas, |t| t.max(last_meas));
        let mut candidates: Vec<f64> = vec![t0];
        candidates.extend(log.records().iter().map(|r| r.t));
        candidates.extend(
            inputs
                .times()
                .iter()
                .copied()
                .filter(|&t| t > t0 && t < end),
        );
        candidates.push(end);
        candidates.sort_by(f64::total_cmp);
        let mut times: Vec<f64> = Vec::with_capacity(candidates.len());
        for t in candidates {
            match times.last() {
                Some(&last) if t - last <= TIME_MERGE_TOLERANCE => {}
                Some(&last) => {
                    if let Some(h) = max_step {
                        let pieces = substeps(t - last, h);
                        for k in 1..pieces {
                            times.push(last + (t - last) * k as f64 / pieces as f64);
                        }
                    }
                    times.push(t);
                }
                None => times.push(t),
            }
        }
        // each record's grid point, twice (counting, then filling): a Vec pushed from empty
        // reserves room for 4 updates, and most points have one
        let grid_times = &times;
        let point_of_each = || {
            let mut g = 0;
            log.records().iter().enumerate().map(move |(k, r)| {
                if r.t < t0 - TIME_MERGE_TOLERANCE {
                    return Err(EstimationError::Settings {
                        name: "measurements",
                        why: format!(
                            "{} measurement at t = {} s precedes the start t0 = {t0} s",
                            log.channels()[r.sensor].name,
                            r.t
                        ),
                    });
                }
                while g + 1 < grid_times.len() && grid_times[g] < r.t - TIME_MERGE_TOLERANCE {
                    g += 1;
                }
                Ok((g, k, r.sensor))
            })
        };
        let mut counts = vec![0usize; times.len()];
        for point in point_of_each() {
            counts[point?.0] += 1;
        }
        let mut updates: Vec<Vec<(usize, usize)>> =
            counts.into_iter().map(Vec::with_capacity).collect();
        for point in point_of_each() {
            let (g, k, channel) = point?;
            updates[g].push((channel_to_sensor[channel], k));
        }
        let mut input_index = Vec::with_capacity(times.len());
        let mut k = first_input;
        for &t in &times {
            while k + 1 < inputs.times().len() && inputs.times()[k + 1] <= t {
                k += 1;
            }
            input_index.push(k);
        }
        Ok(Self {
            times,
            updates,
            input_index,
        })
    }
}
