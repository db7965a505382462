//! Batch passes: every filter of this crate run over the [`TimeGrid`] of recorded data, keeping
//! what the smoothers and EM need at each grid point.

use nalgebra::{SMatrix, SVector};
use steer_framework::{DiscretePlant, Gaussian, InputSchedule, MeasurementLog};

use crate::inference::{Factor, SigmaRule};
use crate::{
    Ekf, EkfSettings, EstimationError, Filter, Prediction, SquareRootEkf, StateSpaceModel,
    TimeGrid, Ukf, UpdateRecord,
};

/// The filter's state at one grid point.
///
/// # Example
/// ```
/// # use nalgebra::{DMatrix, SMatrix, SVector};
/// # use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// # use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// # use steer_observers::*;
/// # use steer_plants::{PositionCamera, TipNeedle};
/// # let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
/// #     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
/// #     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// # let mut u = InputSchedule::new();
/// # u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// # let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
/// #     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// # for k in 0..=20 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// # let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let pass = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// let step = &pass.steps[20]; // t = 20 s, 20 mm in at 1 mm/s
/// assert_eq!(step.t, 20.0);
/// assert!((step.filtered_mean[2] - 0.02).abs() < 1e-6);
/// assert!(step.filtered_cov[(2, 2)] < step.predicted_cov[(2, 2)]); // the camera reading helped
/// assert_eq!(step.updates.len(), 1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FilterStep<const NX: usize> {
    /// Time, s.
    pub t: f64,
    /// Predicted mean `x̂(n|n−1)` (the prior at `n = 0`).
    pub predicted_mean: SVector<f64, NX>,
    /// Predicted covariance `P(n|n−1)`.
    pub predicted_cov: SMatrix<f64, NX, NX>,
    /// Filtered mean `x̂(n|n)`.
    pub filtered_mean: SVector<f64, NX>,
    /// Filtered covariance `P(n|n)`.
    pub filtered_cov: SMatrix<f64, NX, NX>,
    /// Jacobian `A(n−1)` of the step into this point, or its statistical linearization for the
    /// UKF (identity at `n = 0`).
    pub jacobian_in: SMatrix<f64, NX, NX>,
    /// `Cov(x(n−1), x(n) | data to n−1)` of the step into this point (zero at `n = 0`): the
    /// smoother gain is `cross_in P(n|n−1)⁻¹`.
    pub cross_in: SMatrix<f64, NX, NX>,
    /// The updates applied here.
    pub updates: Vec<UpdateRecord>,
}

/// A forward pass over a grid.
///
/// # Example
/// ```
/// # use nalgebra::{DMatrix, SMatrix, SVector};
/// # use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// # use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// # use steer_observers::*;
/// # use steer_plants::{PositionCamera, TipNeedle};
/// # let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
/// #     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
/// #     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// # let mut u = InputSchedule::new();
/// # u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// # let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
/// #     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// # for k in 0..=20 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// # let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let pass = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// assert_eq!((pass.steps.len(), pass.rejected), (21, 0)); // every reading, none gated out
/// assert!(pass.log_likelihood.is_finite());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FilterPass<const NX: usize> {
    /// One entry per grid point.
    pub steps: Vec<FilterStep<NX>>,
    /// Sum of the accepted updates' log-likelihoods.
    pub log_likelihood: f64,
    /// Updates rejected by the NIS gate.
    pub rejected: usize,
}

/// A filter as a batch pass drives it: grid point by grid point.
pub(crate) trait GridFilter<const NX: usize, const NU: usize> {
    fn belief(&self) -> Gaussian<NX>;
    /// Predicts from grid point `n − 1` to `n`.
    fn predict_grid(
        &mut self,
        u: &SVector<f64, NU>,
        dt: f64,
        n: usize,
    ) -> Result<Prediction<NX>, EstimationError>;
    /// Applies one measurement at grid point `n`.
    fn correct_grid(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
        n: usize,
    ) -> Result<UpdateRecord, EstimationError>;
    /// Called after the measurements of grid point `n`.
    fn finish_grid_point(&mut self, _n: usize) -> Result<(), EstimationError> {
        Ok(())
    }
}

impl<T, const NX: usize, const NU: usize> GridFilter<NX, NU> for T
where
    T: Filter<NX, NU>,
{
    fn belief(&self) -> Gaussian<NX> {
        Filter::belief(self)
    }
    fn predict_grid(
        &mut self,
        u: &SVector<f64, NU>,
        dt: f64,
        _n: usize,
    ) -> Result<Prediction<NX>, EstimationError> {
        self.predict(u, dt)
    }
    fn correct_grid(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
        _n: usize,
    ) -> Result<UpdateRecord, EstimationError> {
        self.correct(sensor, y, u)
    }
}

/// The Gauss–Newton strategy: the EKF linearized about a nominal trajectory, with an optional
/// Levenberg–Marquardt pseudo-measurement `x = x̄` of covariance `diag(scale)/λ` at every point.
pub(crate) struct Relinearized<'m, 'a, F, const NX: usize, const NU: usize, const NP: usize> {
    pub ekf: Ekf<'m, F, NX, NU, NP>,
    pub nominal: &'a [SVector<f64, NX>],
    pub damping: Option<(f64, &'a SVector<f64, NX>)>,
}

impl<F, const NX: usize, const NU: usize, const NP: usize> GridFilter<NX, NU>
    for Relinearized<'_, '_, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    fn belief(&self) -> Gaussian<NX> {
        Filter::belief(&self.ekf)
    }
    fn predict_grid(
        &mut self,
        u: &SVector<f64, NU>,
        dt: f64,
        n: usize,
    ) -> Result<Prediction<NX>, EstimationError> {
        let at = nominal_at(self.nominal, n - 1)?;
        self.ekf.predict_step(u, dt, Some(at))
    }
    fn correct_grid(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
        n: usize,
    ) -> Result<UpdateRecord, EstimationError> {
        let at = nominal_at(self.nominal, n)?;
        self.ekf.correct_at(sensor, y, u, Some(at))
    }
    fn finish_grid_point(&mut self, n: usize) -> Result<(), EstimationError> {
        let Some((lambda, scale)) = self.damping else {
            return Ok(());
        };
        let xbar = nominal_at(self.nominal, n)?;
        let mean = Filter::belief(&self.ekf).mean;
        let factor = Factor {
            residual: xbar - mean,
            jacobian: SMatrix::<f64, NX, NX>::identity(),
            noise: SMatrix::from_diagonal(scale) / lambda,
        };
        self.ekf
            .correct_factor(&factor, "Levenberg–Marquardt damping")
    }
}

fn nominal_at<const NX: usize>(
    nominal: &[SVector<f64, NX>],
    n: usize,
) -> Result<&SVector<f64, NX>, EstimationError> {
    nominal.get(n).ok_or_else(|| EstimationError::Settings {
        name: "nominal trajectory",
        why: format!("has {} points, grid point {n} was asked for", nominal.len()),
    })
}

/// What one grid point of a pass gives: the belief predicted into it, the prediction's
/// linearization (none at the first point) and the belief after its updates.
pub(crate) struct GridPoint<const NX: usize> {
    pub predicted: Gaussian<NX>,
    pub prediction: Option<Prediction<NX>>,
    pub filtered: Gaussian<NX>,
}

/// The running totals of a pass: the accepted updates' log-likelihood and the rejected count.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PassTotals {
    pub log_likelihood: f64,
    pub rejected: usize,
}

/// Advances `filter` through grid point `n`: predict into it (after the first point), apply its
/// measurements in log order, adding to `totals` and handing each update's record to
/// `on_update`.
///
/// # Errors
/// The filter's errors, with the step and time.
pub(crate) fn advance<G, const NX: usize, const NU: usize>(
    filter: &mut G,
    (inputs, log, grid): (&InputSchedule<NU>, &MeasurementLog, &TimeGrid),
    n: usize,
    totals: &mut PassTotals,
    mut on_update: impl FnMut(UpdateRecord),
) -> Result<GridPoint<NX>, EstimationError>
where
    G: GridFilter<NX, NU>,
{
    let t = grid.times[n];
    let u = grid.input(inputs, n)?;
    let prediction = if n > 0 {
        let t_prev = grid.times[n - 1];
        Some(filter.predict_grid(&grid.input(inputs, n - 1)?, t - t_prev, n)?)
    } else {
        None
    };
    let predicted = filter.belief();
    for &(j, k) in &grid.updates[n] {
        let rec = filter.correct_grid(j, &log.records()[k].value, &u, n)?;
        if rec.accepted {
            totals.log_likelihood += rec.log_likelihood;
        } else {
            totals.rejected += 1;
        }
        on_update(rec);
    }
    filter.finish_grid_point(n)?;
    Ok(GridPoint {
        predicted,
        prediction,
        filtered: filter.belief(),
    })
}

/// Runs `filter` over `grid`: predict into every grid point, apply its measurements in log
/// order, record the moments.
///
/// # Errors
/// The filter's errors, with the step and time.
pub(crate) fn run_pass<G, const NX: usize, const NU: usize>(
    filter: &mut G,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    grid: &TimeGrid,
) -> Result<FilterPass<NX>, EstimationError>
where
    G: GridFilter<NX, NU>,
{
    let mut steps: Vec<FilterStep<NX>> = Vec::with_capacity(grid.times.len());
    let mut totals = PassTotals::default();
    for (n, &t) in grid.times.iter().enumerate() {
        let mut updates = Vec::with_capacity(grid.updates[n].len());
        let point = advance(filter, (inputs, log, grid), n, &mut totals, |u| {
            updates.push(u);
        })?;
        steps.push(FilterStep {
            t,
            predicted_mean: point.predicted.mean,
            predicted_cov: point.predicted.cov,
            filtered_mean: point.filtered.mean,
            filtered_cov: point.filtered.cov,
            jacobian_in: point
                .prediction
                .as_ref()
                .map_or_else(SMatrix::identity, |p| p.jacobian),
            cross_in: point.prediction.map_or_else(SMatrix::zeros, |p| p.cross),
            updates,
        });
    }
    Ok(FilterPass {
        steps,
        log_likelihood: totals.log_likelihood,
        rejected: totals.rejected,
    })
}

/// Runs the EKF over recorded data: builds the grid (start, every measurement and input switch,
/// subdivided to `settings.max_step`) and filters forward from `prior` at `t0`. The same numbers
/// as the online [`Ekf`] fed the same readings: this is a loop over it.
///
/// # Errors
/// As [`TimeGrid::build`], plus model failures and non-positive-definite innovation covariances
/// with the step, time and sensor.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{filter, EkfSettings, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{MagneticNeedle, PositionCameraXY};
/// let model = StateSpaceModel::new(Discretized::new(MagneticNeedle::default(), Rk4), SVector::from([10.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-8))?
///     .with_sensor(SensorModel::<_, 2>::new("camera", PositionCameraXY), DMatrix::identity(2, 2) * 2.5e-9)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([0.002, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")])])?;
/// for k in 1..=6 { log.push(k as f64 / 6.0, 0, vec![0.0, -0.002 * k as f64 / 6.0])?; }
/// let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
/// let prior = Gaussian::new(x0, SMatrix::identity() * 1e-6)?;
/// let pass = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// let last = pass.steps.last().unwrap();
/// assert!((last.filtered_mean[1] + 0.002).abs() < 1e-6); // 1 s at 2 mm/s
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn filter<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EkfSettings,
) -> Result<FilterPass<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let grid = TimeGrid::build(model, inputs, log, t0, settings.max_step, settings.until)?;
    run_pass(
        &mut Ekf::new(model, *prior, t0, *settings)?,
        inputs,
        log,
        &grid,
    )
}

/// Runs the UKF ([`Ukf`], sigma points placed by `rule`) over recorded data; [`crate::smooth`]
/// of its pass is the unscented RTS smoother.
///
/// # Errors
/// As [`filter`].
///
/// # Example
/// ```
/// # use nalgebra::{DMatrix, SMatrix, SVector};
/// # use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// # use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// # use steer_observers::*;
/// # use steer_plants::{PositionCamera, TipNeedle};
/// # let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
/// #     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
/// #     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// # let mut u = InputSchedule::new();
/// # u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// # let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
/// #     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// # for k in 0..=20 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// # let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// // the straight insertion: the UKF stays close to the EKF (observers/tests/unscented.rs checks
/// // linear models, where both equal the Kalman filter)
/// let ekf = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// let ukf = filter_unscented(&model, &prior, 0.0, &u, &log, &EkfSettings::default(), SigmaRule::Cubature)?;
/// let (a, b) = (&ekf.steps[20].filtered_mean, &ukf.steps[20].filtered_mean);
/// assert!((a - b).amax() < 1e-5); // 1.0e-6 here: the cubature points see the curvature the EKF drops
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn filter_unscented<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EkfSettings,
    rule: SigmaRule,
) -> Result<FilterPass<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let grid = TimeGrid::build(model, inputs, log, t0, settings.max_step, settings.until)?;
    let mut ukf = Ukf::new(model, *prior, t0, *settings)?.with_rule(rule);
    run_pass(&mut ukf, inputs, log, &grid)
}

/// Runs the square-root EKF ([`SquareRootEkf`]) over recorded data.
///
/// # Errors
/// As [`filter`]; a prior or noise covariance that is not positive semidefinite.
///
/// # Example
/// ```
/// # use nalgebra::{DMatrix, SMatrix, SVector};
/// # use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// # use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// # use steer_observers::*;
/// # use steer_plants::{PositionCamera, TipNeedle};
/// # let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
/// #     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
/// #     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// # let mut u = InputSchedule::new();
/// # u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// # let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
/// #     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// # for k in 0..=20 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// # let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let ekf = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// let root = filter_square_root(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// let (a, b) = (&ekf.steps[20], &root.steps[20]);
/// assert!((a.filtered_mean - b.filtered_mean).amax() < 1e-12); // the same filter, another algebra
/// assert!((a.filtered_cov - b.filtered_cov).amax() < 1e-18);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn filter_square_root<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EkfSettings,
) -> Result<FilterPass<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let grid = TimeGrid::build(model, inputs, log, t0, settings.max_step, settings.until)?;
    let mut srf = SquareRootEkf::new(model, *prior, t0, *settings)?;
    run_pass(&mut srf, inputs, log, &grid)
}
