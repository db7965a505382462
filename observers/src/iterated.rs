//! Iterated extended Kalman smoothers:
//! - [`smooth_initial_condition`]: the thesis's IEKS (Algorithm 1's E-step): repeat the EKS with
//!   the prior mean reset to the smoothed initial state until it stops moving;
//! - [`smooth_gauss_newton`]: Gauss–Newton IEKS (Bell 1994): every iteration re-linearizes the
//!   transition and the sensors about the previous smoothed trajectory and runs a full forward and
//!   backward pass, with Levenberg–Marquardt or backtracking line-search damping, so the MAP cost
//!   never increases.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use serde::Serialize;
use steer_framework::{DiscretePlant, Gaussian, InputSchedule, MeasurementLog, Outcome, Reason};

use crate::pass::{Relinearized, run_pass};
use crate::{
    Ekf, EkfSettings, EstimationError, FilterPass, Smoothed, StateSpaceModel, TimeGrid, filter,
    smooth,
};

/// Runs one extended Kalman smoother pass (EKF forward, RTS backward) over recorded data.
///
/// # Errors
/// As [`crate::filter`] and [`smooth`].
pub fn smooth_data<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EkfSettings,
) -> Result<(FilterPass<NX>, Smoothed<NX>), EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let pass = filter(model, prior, t0, inputs, log, settings)?;
    let smoothed = smooth(&pass)?;
    Ok((pass, smoothed))
}

/// Settings of [`smooth_initial_condition`].
///
/// # Example
/// ```
/// let s = steer_observers::InitialConditionSettings::default();
/// assert_eq!((s.tolerance, s.max_passes), (1e-2, 20));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InitialConditionSettings {
    /// Stop when the prior mean moves less than this, measured in prior standard deviations
    /// (`sqrt(Δx₀ᵀ P₀⁻¹ Δx₀)`; default 1e-2: tighter values cost time without changing EM's
    /// answer, docs/decisions/0005).
    pub tolerance: f64,
    /// Largest number of EKS passes (default 20).
    pub max_passes: usize,
}

impl InitialConditionSettings {
    /// Checks the settings (called before any pass runs).
    ///
    /// # Errors
    /// [`EstimationError::Settings`] unless the tolerance is finite and > 0 and `max_passes ≥ 1`.
    ///
    /// # Example
    /// ```
    /// use steer_observers::InitialConditionSettings;
    /// assert!(InitialConditionSettings { tolerance: 1e-2, max_passes: 0 }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), EstimationError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) || self.max_passes == 0 {
            return Err(EstimationError::Settings {
                name: "initial-condition IEKS",
                why: format!(
                    "need a finite tolerance > 0 and max_passes ≥ 1, got {} and {}",
                    self.tolerance, self.max_passes
                ),
            });
        }
        Ok(())
    }
}

impl Default for InitialConditionSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-2,
            max_passes: 20,
        }
    }
}

/// Result of [`smooth_initial_condition`].
#[derive(Debug, Clone)]
pub struct InitialConditionResult<const NX: usize> {
    /// The last forward pass.
    pub pass: FilterPass<NX>,
    /// The last smoothed trajectory.
    pub smoothed: Smoothed<NX>,
    /// The prior used in the last pass (its mean is the converged initial state).
    pub prior: Gaussian<NX>,
    /// EKS passes run.
    pub passes: usize,
    /// [`Outcome::Converged`] when the tolerance was met, else [`Outcome::IterationLimit`].
    pub outcome: Outcome,
    /// The move of the prior mean at each pass, in prior standard deviations.
    pub moves: Vec<f64>,
}

/// `√(dᵀ P⁻¹ d)` over the components the prior lets move: a component of zero prior variance
/// is held (a parameter that is not estimated, or has no prior spread) and is left out, or
/// counts as an infinite move if it moved. A prior whose free block is not positive definite is
/// an error (the move of the initial state cannot be measured in its standard deviations).
fn mahalanobis<const NX: usize>(
    d: &SVector<f64, NX>,
    cov: &SMatrix<f64, NX, NX>,
    t: f64,
) -> Result<f64, EstimationError> {
    let not_pd = || EstimationError::NotPositiveDefinite {
        which: "prior covariance (the IEKS measures the move of x₀ in its standard deviations)",
        sensor: "-".into(),
        step: 0,
        t,
    };
    let free: Vec<usize> = (0..NX).filter(|&i| cov[(i, i)] > 0.0).collect();
    if (0..NX).any(|i| !free.contains(&i) && d[i] != 0.0) {
        return Ok(f64::INFINITY);
    }
    let block = nalgebra::DMatrix::from_fn(free.len(), free.len(), |i, j| cov[(free[i], free[j])]);
    let moved = nalgebra::DVector::from_fn(free.len(), |i, _| d[free[i]]);
    let chol = block.cholesky().ok_or_else(not_pd)?;
    let z = chol.l().solve_lower_triangular(&moved).ok_or_else(not_pd)?;
    Ok(z.norm())
}

/// The thesis's IEKS on the initial condition: run the EKS, set `x₀ ← x̂(0|N)` (the prior
/// covariance is kept), repeat until `x₀` moves less than the tolerance.
///
/// # Errors
/// As [`smooth_data`].
///
/// # Example
/// A straight insertion observed from a prior that is 2 mm off in depth: the passes move the
/// initial state to the data's start.
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{smooth_initial_condition, EkfSettings, InitialConditionSettings, ProcessNoise,
///     SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-10))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
///     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// for k in 0..=10 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 2e-3, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-4)?;
/// let ieks = smooth_initial_condition(&model, &prior, 0.0, &u, &log, &EkfSettings::default(),
///     &InitialConditionSettings::default())?;
/// assert!(ieks.outcome.is_converged() && ieks.passes == ieks.moves.len());
/// assert!(ieks.prior.mean[2].abs() < 1e-5); // from 2 mm to the data's 0
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn smooth_initial_condition<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    ekf: &EkfSettings,
    settings: &InitialConditionSettings,
) -> Result<InitialConditionResult<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    settings.validate()?;
    let grid = TimeGrid::build(model, inputs, log, t0, ekf.max_step, ekf.until)?;
    initial_condition_on_grid(model, prior, inputs, log, &grid, ekf, settings)
}

/// [`smooth_initial_condition`] on a grid the caller has built (EM reuses one grid for all its
/// iterations).
pub(crate) fn initial_condition_on_grid<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    grid: &TimeGrid,
    ekf: &EkfSettings,
    settings: &InitialConditionSettings,
) -> Result<InitialConditionResult<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let t0 = grid.times.first().copied().unwrap_or_default();
    let run = iterate_initial_condition(prior, t0, settings, |current| {
        let pass = run_pass(&mut Ekf::new(model, *current, t0, *ekf)?, inputs, log, grid)?;
        let smoothed = smooth(&pass)?;
        let x0 = smoothed.means.first().copied();
        Ok(((pass, smoothed), x0))
    })?;
    let (pass, smoothed) = run.last;
    Ok(InitialConditionResult {
        pass,
        smoothed,
        prior: run.prior,
        passes: run.passes,
        outcome: if run.converged {
            Outcome::Converged
        } else {
            Outcome::IterationLimit
        },
        moves: run.moves,
    })
}

/// How the IEKS loop ended: the last pass's result, the prior it ran from, the passes, whether
/// the move fell below the tolerance, and the move of every pass.
pub(crate) struct InitialConditionRun<const NX: usize, T> {
    pub last: T,
    pub prior: Gaussian<NX>,
    pub passes: usize,
    pub converged: bool,
    pub moves: Vec<f64>,
}

/// The thesis's IEKS loop around any smoother pass: `pass` runs from the current prior and
/// returns its result with `x̂(0|N)` (none for an empty grid: no move); the prior mean moves
/// there until it moves less than the tolerance, in prior standard deviations, or
/// `max_passes` are spent. The EKS of [`smooth_initial_condition`] and EM's E-step share it.
pub(crate) fn iterate_initial_condition<const NX: usize, T>(
    prior: &Gaussian<NX>,
    t0: f64,
    settings: &InitialConditionSettings,
    mut pass: impl FnMut(&Gaussian<NX>) -> Result<(T, Option<SVector<f64, NX>>), EstimationError>,
) -> Result<InitialConditionRun<NX, T>, EstimationError> {
    let mut current = *prior;
    let mut moves = Vec::new();
    loop {
        let (last, x0) = pass(&current)?;
        let x0 = x0.unwrap_or(current.mean);
        let step = mahalanobis(&(x0 - current.mean), &prior.cov, t0)?;
        moves.push(step);
        let converged = step < settings.tolerance;
        if converged || moves.len() >= settings.max_passes {
            return Ok(InitialConditionRun {
                last,
                prior: current,
                passes: moves.len(),
                converged,
                moves,
            });
        }
        current.mean = x0;
    }
}

/// Damping of the Gauss–Newton iterated smoother.
///
/// # Example
/// ```
/// use steer_observers::Damping;
/// let d = Damping::LevenbergMarquardt { initial: 1e-3 };
/// assert!(matches!(d, Damping::LevenbergMarquardt { .. }));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Damping {
    /// Plain Gauss–Newton steps, accepted whatever the cost does.
    None,
    /// Levenberg–Marquardt: a pseudo-measurement `x = x̄` with covariance `diag(P₀)/λ` at every
    /// grid point; λ ×10 after a step that raises the cost, ÷10 after one that lowers it.
    LevenbergMarquardt {
        /// Initial λ.
        initial: f64,
    },
    /// Backtracking line search along the Gauss–Newton step (halving, up to 20 times).
    LineSearch,
}

/// Settings of [`smooth_gauss_newton`].
///
/// # Example
/// ```
/// let s = steer_observers::GaussNewtonSettings::default();
/// assert_eq!(s.max_iterations, 30);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GaussNewtonSettings {
    /// Iteration budget (default 30).
    pub max_iterations: usize,
    /// Stop when the relative cost decrease falls below this (default 1e-10).
    pub tolerance: f64,
    /// Damping (default line search).
    pub damping: Damping,
}

impl GaussNewtonSettings {
    /// Checks the settings (called before any iteration runs).
    ///
    /// # Errors
    /// [`EstimationError::Settings`] unless `max_iterations ≥ 1`, the tolerance is finite and
    /// ≥ 0, and a Levenberg–Marquardt λ is finite and > 0.
    ///
    /// # Example
    /// ```
    /// use steer_observers::{Damping, GaussNewtonSettings};
    /// let bad = GaussNewtonSettings { damping: Damping::LevenbergMarquardt { initial: 0.0 }, ..Default::default() };
    /// assert!(bad.validate().is_err() && GaussNewtonSettings::default().validate().is_ok());
    /// ```
    pub fn validate(&self) -> Result<(), EstimationError> {
        let lambda_ok = match self.damping {
            Damping::LevenbergMarquardt { initial } => initial.is_finite() && initial > 0.0,
            _ => true,
        };
        if self.max_iterations == 0
            || !(self.tolerance.is_finite() && self.tolerance >= 0.0)
            || !lambda_ok
        {
            return Err(EstimationError::Settings {
                name: "Gauss–Newton",
                why: format!(
                    "need max_iterations ≥ 1, a finite tolerance ≥ 0 and a finite λ > 0, got {self:?}"
                ),
            });
        }
        Ok(())
    }
}

impl Default for GaussNewtonSettings {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            tolerance: 1e-10,
            damping: Damping::LineSearch,
        }
    }
}

/// Result of [`smooth_gauss_newton`], with the convergence report.
#[derive(Debug, Clone)]
pub struct GaussNewtonResult<const NX: usize> {
    /// The smoothed trajectory (means from the last accepted iterate, covariances from its pass).
    pub smoothed: Smoothed<NX>,
    /// MAP cost of the first EKS pass and after every iteration.
    pub costs: Vec<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Converged (relative cost decrease below the tolerance), iteration limit, or stalled
    /// (the line search found no decrease larger than round-off).
    pub outcome: Outcome,
}

/// The negative log posterior (up to a constant) of a state trajectory on a grid:
/// `½‖x₀ − m₀‖²_{P₀⁻¹} + ½Σ‖x_{n+1} − F(x_n)‖²_{Q_n⁺} + ½Σ‖y − h(x)‖²_{R⁻¹}` (`Q⁺`: pseudo-inverse,
/// so noise-free states such as identified parameters contribute nothing).
pub(crate) struct MapCost<const NX: usize> {
    q_pinv: SMatrix<f64, NX, NX>,
    per_second: bool,
    r_inv: Vec<DMatrix<f64>>,
}

impl<const NX: usize> MapCost<NX> {
    pub(crate) fn new<F, const NU: usize, const NP: usize>(
        model: &StateSpaceModel<F, NX, NU, NP>,
    ) -> Result<Self, EstimationError> {
        let q = model.process_noise.matrix();
        let qd = DMatrix::from_column_slice(NX, NX, q.as_slice());
        let tol = 1e-12 * qd.amax().max(f64::MIN_POSITIVE);
        let pinv = qd
            .pseudo_inverse(tol)
            .map_err(|why| EstimationError::Settings {
                name: "Q",
                why: why.to_string(),
            })?;
        let mut r_inv = Vec::with_capacity(model.sensors.len());
        for s in &model.sensors {
            let inv = s.noise.clone().try_inverse().ok_or_else(|| {
                EstimationError::NotPositiveDefinite {
                    which: "measurement noise R",
                    sensor: s.model.name().to_string(),
                    step: 0,
                    t: 0.0,
                }
            })?;
            r_inv.push(inv);
        }
        Ok(Self {
            q_pinv: SMatrix::from_column_slice(pinv.as_slice()),
            per_second: matches!(model.process_noise, crate::ProcessNoise::PerSecond(_)),
            r_inv,
        })
    }

    pub(crate) fn evaluate<F, const NU: usize, const NP: usize>(
        &self,
        model: &StateSpaceModel<F, NX, NU, NP>,
        prior: &Gaussian<NX>,
        inputs: &InputSchedule<NU>,
        log: &MeasurementLog,
        grid: &TimeGrid,
        states: &[SVector<f64, NX>],
        prior_inv: &SMatrix<f64, NX, NX>,
    ) -> Result<f64, EstimationError>
    where
        F: DiscretePlant<NX, NU, NP>,
    {
        let d0 = states[0] - prior.mean;
        let mut cost = 0.5 * (d0.transpose() * prior_inv * d0)[(0, 0)];
        for n in 0..states.len() {
            let t = grid.times[n];
            let u = grid.input(inputs, n)?;
            if n + 1 < states.len() {
                let dt = grid.times[n + 1] - t;
                let next = model
                    .transition
                    .transition(&states[n], &u, &model.params, t, dt)
                    .map_err(|source| EstimationError::Model { step: n, t, source })?;
                let r = states[n + 1] - next;
                let scale = if self.per_second { 1.0 / dt } else { 1.0 };
                cost += 0.5 * scale * (r.transpose() * self.q_pinv * r)[(0, 0)];
            }
            for &(j, k) in &grid.updates[n] {
                let y = model.sensors[j]
                    .model
                    .observe(&states[n], &u, &model.params, t)
                    .map_err(|source| EstimationError::Model { step: n, t, source })?;
                let nu = DVector::from_column_slice(&log.records()[k].value) - y;
                cost += 0.5 * (nu.transpose() * &self.r_inv[j] * &nu)[(0, 0)];
            }
        }
        if cost.is_finite() {
            Ok(cost)
        } else {
            Err(EstimationError::NonFinite {
                what: "MAP cost",
                step: 0,
                t: grid.times[0],
            })
        }
    }
}

/// Gauss–Newton iterated extended Kalman smoother with damping (see the module docs).
///
/// # Errors
/// As [`smooth_data`]; an invalid prior covariance.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{smooth_data, smooth_gauss_newton, EkfSettings, GaussNewtonSettings, ProcessNoise,
///     SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([1e-3, 0.0, 0.01, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
///     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// for k in 0..=20 { let s = k as f64 * 1e-3; log.push(k as f64, 0, vec![0.0, 0.5 * 4.55 * s * s, s])?; }
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.3, 0.0, 0.95]), SMatrix::identity() * 0.1)?;
/// let gn = smooth_gauss_newton(&model, &prior, 0.0, &u, &log, &EkfSettings::default(), &GaussNewtonSettings::default())?;
/// assert!(gn.costs.last().unwrap() <= &gn.costs[0]); // never worse than one EKS pass
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn smooth_gauss_newton<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    ekf: &EkfSettings,
    settings: &GaussNewtonSettings,
) -> Result<GaussNewtonResult<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    settings.validate()?;
    let grid = TimeGrid::build(model, inputs, log, t0, ekf.max_step, ekf.until)?;
    let prior_inv =
        prior
            .cov
            .try_inverse()
            .ok_or_else(|| EstimationError::NotPositiveDefinite {
                which: "prior covariance",
                sensor: "-".into(),
                step: 0,
                t: t0,
            })?;
    let cost_fn = MapCost::new(model)?;
    let cost_of = |states: &[SVector<f64, NX>]| {
        cost_fn.evaluate(model, prior, inputs, log, &grid, states, &prior_inv)
    };
    let first = run_pass(&mut Ekf::new(model, *prior, t0, *ekf)?, inputs, log, &grid)?;
    let mut best = smooth(&first)?;
    let mut cost = cost_of(&best.means)?;
    let mut costs = vec![cost];
    let scale = prior.cov.diagonal();
    let mut lambda = match settings.damping {
        Damping::LevenbergMarquardt { initial } => initial,
        _ => 0.0,
    };
    let mut outcome = Outcome::IterationLimit;
    let mut iterations = 0;
    while iterations < settings.max_iterations {
        iterations += 1;
        let damping = match settings.damping {
            Damping::LevenbergMarquardt { .. } => Some((lambda, &scale)),
            _ => None,
        };
        let mut relinearized = Relinearized {
            ekf: Ekf::new(model, *prior, t0, *ekf)?,
            nominal: &best.means,
            damping,
        };
        let pass = run_pass(&mut relinearized, inputs, log, &grid)?;
        let candidate = smooth(&pass)?;
        let mut new_cost = cost_of(&candidate.means)?;
        let mut accepted = candidate;
        if let Damping::LineSearch = settings.damping {
            let mut alpha = 1.0;
            let mut tries = 0;
            while new_cost > cost && tries < 20 {
                alpha *= 0.5;
                tries += 1;
                let blended: Vec<SVector<f64, NX>> = best
                    .means
                    .iter()
                    .zip(&accepted.means)
                    .map(|(a, b)| a + (b - a) * alpha)
                    .collect();
                new_cost = cost_of(&blended)?;
                if new_cost <= cost {
                    accepted.means = blended;
                }
            }
        }
        let decrease = cost - new_cost;
        match settings.damping {
            Damping::LevenbergMarquardt { .. } if decrease < 0.0 => {
                lambda *= 10.0;
                costs.push(cost);
                continue;
            }
            Damping::LevenbergMarquardt { .. } => lambda /= 10.0,
            _ => {}
        }
        if decrease < 0.0 && !matches!(settings.damping, Damping::None) {
            costs.push(cost);
            let relative = -decrease / cost.abs().max(f64::MIN_POSITIVE);
            outcome = if relative < settings.tolerance {
                // the best step changes the cost by round-off only: nothing left to gain
                Outcome::Converged
            } else {
                Outcome::stalled(
                    Reason::LineSearchFailed,
                    format!(
                        "no decrease along the Gauss–Newton step after 20 halvings (cost {cost:.6e}, best trial {new_cost:.6e}) at iteration {iterations}"
                    ),
                )
            };
            break;
        }
        best = accepted;
        costs.push(new_cost);
        let relative = decrease.abs() / cost.abs().max(f64::MIN_POSITIVE);
        cost = new_cost;
        if relative < settings.tolerance {
            outcome = Outcome::Converged;
            break;
        }
    }
    Ok(GaussNewtonResult {
        smoothed: best,
        costs,
        iterations,
        outcome,
    })
}
