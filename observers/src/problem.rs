//! An estimation problem, separate from the numbers estimated: the model's structure, the data
//! and the start, checked once; EM returns the numbers (`EmResult`: Q, R_j, parameters, x₀,
//! the trajectory) as a value of their own.

use nalgebra::SMatrix;
use steer_framework::{DiscretePlant, Gaussian, InputSchedule, MeasurementLog};

use crate::filter::{check_prior, core_error};
use crate::inference::{SigmaRule, check_definiteness};
use crate::{
    EkfSettings, EmResult, EmSettings, EstimationError, FilterPass, GaussNewtonResult,
    GaussNewtonSettings, InitialConditionResult, InitialConditionSettings, StateSpaceModel,
    TimeGrid,
};

/// A model, its recorded data and the start of the estimation, validated when built: every
/// sensor in the data exists in the model with the right size, no measurement precedes `t0`,
/// the inputs cover the start, and the priors are finite and positive semidefinite.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{identify, EmSettings, EstimationProblem, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
///     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// for k in 0..=20 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let problem = EstimationProblem::new(&model, prior, 0.0, &u, &log)?
///     .with_parameter_prior(SMatrix::<f64, 1, 1>::new(100.0))?;
/// let fit = identify(&problem, &EmSettings { max_iterations: 3, ..EmSettings::default() })?;
/// assert_eq!(fit.history.len(), 3);
/// let pass = problem.filter(&steer_observers::EkfSettings::default())?;
/// assert_eq!(pass.steps.len(), 21);
/// let ieks = problem.smooth_initial_condition(&Default::default(), &Default::default())?;
/// assert!(ieks.outcome.is_converged());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct EstimationProblem<'a, F, const NX: usize, const NU: usize, const NP: usize> {
    model: &'a StateSpaceModel<F, NX, NU, NP>,
    inputs: &'a InputSchedule<NU>,
    log: &'a MeasurementLog,
    t0: f64,
    prior: Gaussian<NX>,
    parameter_cov: SMatrix<f64, NP, NP>,
}

impl<'a, F, const NX: usize, const NU: usize, const NP: usize> EstimationProblem<'a, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// The problem, checked. The arguments come in the order of [`crate::filter`]: the model,
    /// the start (prior and time), then the data (inputs and log). The parameters start with no
    /// prior spread (they stay at
    /// `model.params` unless [`EstimationProblem::with_parameter_prior`] gives them one).
    ///
    /// # Errors
    /// As [`TimeGrid::build`]; a non-finite or indefinite prior.
    pub fn new(
        model: &'a StateSpaceModel<F, NX, NU, NP>,
        prior: Gaussian<NX>,
        t0: f64,
        inputs: &'a InputSchedule<NU>,
        log: &'a MeasurementLog,
    ) -> Result<Self, EstimationError> {
        TimeGrid::build(model, inputs, log, t0, None, None)?;
        check_prior(&prior, t0)?;
        Ok(Self {
            model,
            inputs,
            log,
            t0,
            prior,
            parameter_cov: SMatrix::zeros(),
        })
    }

    /// The prior covariance of the parameter guess `model.params` (what lets EM move them).
    ///
    /// # Errors
    /// A covariance that is not finite and positive semidefinite.
    pub fn with_parameter_prior(
        mut self,
        cov: SMatrix<f64, NP, NP>,
    ) -> Result<Self, EstimationError> {
        check_definiteness(&cov, "parameter prior covariance")
            .map_err(core_error(None, 0, self.t0))?;
        self.parameter_cov = cov;
        Ok(self)
    }

    /// The model.
    pub fn model(&self) -> &StateSpaceModel<F, NX, NU, NP> {
        self.model
    }

    /// The EKF over the problem's data ([`crate::filter`]).
    ///
    /// # Errors
    /// As [`crate::filter`].
    pub fn filter(&self, settings: &EkfSettings) -> Result<FilterPass<NX>, EstimationError> {
        crate::filter(
            self.model,
            &self.prior,
            self.t0,
            self.inputs,
            self.log,
            settings,
        )
    }

    /// The UKF over the problem's data ([`crate::filter_unscented`]).
    ///
    /// # Errors
    /// As [`crate::filter`].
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
    /// let problem = EstimationProblem::new(&model, prior, 0.0, &u, &log)?;
    /// let ukf = problem.filter_unscented(&EkfSettings::default(), SigmaRule::Cubature)?;
    /// assert_eq!(ukf.steps.len(), 21);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn filter_unscented(
        &self,
        settings: &EkfSettings,
        rule: SigmaRule,
    ) -> Result<FilterPass<NX>, EstimationError> {
        crate::filter_unscented(
            self.model,
            &self.prior,
            self.t0,
            self.inputs,
            self.log,
            settings,
            rule,
        )
    }

    /// The thesis's IEKS on the initial condition over the problem's data
    /// ([`crate::smooth_initial_condition`]).
    ///
    /// # Errors
    /// As [`crate::smooth_initial_condition`].
    pub fn smooth_initial_condition(
        &self,
        ekf: &EkfSettings,
        settings: &InitialConditionSettings,
    ) -> Result<InitialConditionResult<NX>, EstimationError> {
        crate::smooth_initial_condition(
            self.model,
            &self.prior,
            self.t0,
            self.inputs,
            self.log,
            ekf,
            settings,
        )
    }

    /// The Gauss–Newton iterated smoother over the problem's data
    /// ([`crate::smooth_gauss_newton`]).
    ///
    /// # Errors
    /// As [`crate::smooth_gauss_newton`].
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
    /// let problem = EstimationProblem::new(&model, prior, 0.0, &u, &log)?;
    /// let gn = problem.smooth_gauss_newton(&EkfSettings::default(), &GaussNewtonSettings::default())?;
    /// assert!(gn.outcome.is_converged());
    /// assert!(gn.costs.windows(2).all(|w| w[1] <= w[0] + 1e-12)); // each pass lowers the cost
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn smooth_gauss_newton(
        &self,
        ekf: &EkfSettings,
        settings: &GaussNewtonSettings,
    ) -> Result<GaussNewtonResult<NX>, EstimationError> {
        crate::smooth_gauss_newton(
            self.model,
            &self.prior,
            self.t0,
            self.inputs,
            self.log,
            ekf,
            settings,
        )
    }
}

/// The state sizes whose augmented size `NX + NP` [`identify`] finds by itself: every
/// `NX ≤ 16` with `NP ≤ 4`, one implementation each (stable Rust cannot compute `NX + NP` as a
/// const argument in generic code, docs/decisions/0010). Larger models call
/// [`crate::identify_augmented`] and name the sum.
///
/// # Example
/// [`crate::identify`] is this trait's method for the problem's sizes; the TipNeedle's 6 states
/// and 1 parameter augment to 7:
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{identify, AugmentedSize, EmSettings, EstimationProblem, ProcessNoise, SensorModel,
///     Sizes, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
///     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// for k in 0..=10 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let problem = EstimationProblem::new(&model, prior, 0.0, &u, &log)?;
/// let settings = EmSettings { max_iterations: 2, ..EmSettings::default() };
/// let direct = <Sizes<6, 1> as AugmentedSize<6, 1>>::identify(&problem, &settings)?;
/// assert_eq!(direct.q, identify(&problem, &settings)?.q);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub trait AugmentedSize<const NX: usize, const NP: usize> {
    /// EM on `problem` with the augmented state `[x; p]`.
    ///
    /// # Errors
    /// As [`crate::identify_augmented`].
    fn identify<F, const NU: usize>(
        problem: &EstimationProblem<'_, F, NX, NU, NP>,
        settings: &EmSettings,
    ) -> Result<EmResult<NX, NP>, EstimationError>
    where
        F: DiscretePlant<NX, NU, NP>;
}

/// The marker type [`AugmentedSize`] is implemented for.
///
/// # Example
/// Every `NX ≤ 16`, `NP ≤ 4` is covered:
/// ```
/// use steer_observers::{AugmentedSize, Sizes};
/// fn covered<S: AugmentedSize<16, 4>>() {}
/// covered::<Sizes<16, 4>>();
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Sizes<const NX: usize, const NP: usize>;

macro_rules! augmented_sizes {
    ($($nx:literal),*; $nps:tt) => { $( augmented_sizes!(@row $nx; $nps); )* };
    (@row $nx:literal; [$($np:literal),*]) => {
        $(
            impl AugmentedSize<$nx, $np> for Sizes<$nx, $np> {
                fn identify<F, const NU: usize>(
                    problem: &EstimationProblem<'_, F, $nx, NU, $np>,
                    settings: &EmSettings,
                ) -> Result<EmResult<$nx, $np>, EstimationError>
                where
                    F: DiscretePlant<$nx, NU, $np>,
                {
                    crate::identify_augmented::<F, $nx, NU, $np, { $nx + $np }>(
                        problem.model,
                        &problem.prior,
                        &problem.parameter_cov,
                        problem.t0,
                        problem.inputs,
                        problem.log,
                        settings,
                    )
                }
            }
        )*
    };
}

augmented_sizes!(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16; [0, 1, 2, 3, 4]);

/// Identifies `Q`, every sensor's `R`, the model parameters and the initial state by EM
/// (thesis Algorithm 1; what is estimated: [`crate::EmVariables`]). The problem is the model
/// and its data; the result is the numbers. The augmented size is found by [`AugmentedSize`].
///
/// # Errors
/// Invalid settings. Failures during the iterations are not errors: they end the run with a
/// diverged [`steer_framework::Outcome`] and the last good estimates (never NaN).
pub fn identify<F, const NX: usize, const NU: usize, const NP: usize>(
    problem: &EstimationProblem<'_, F, NX, NU, NP>,
    settings: &EmSettings,
) -> Result<EmResult<NX, NP>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
    Sizes<NX, NP>: AugmentedSize<NX, NP>,
{
    <Sizes<NX, NP> as AugmentedSize<NX, NP>>::identify(problem, settings)
}
