//! The linear-Gaussian front end: `x⁺ = A x + B u + b + w`, `y = H x + d + v`, so that a
//! pykalman or filterpy script ports in a few lines. Filtering, smoothing, the log-likelihood,
//! EM and sampling all run through the same core as the nonlinear estimators (the model is a
//! [`StateSpaceModel`] whose Jacobians are `A` and `H`).
//!
//! Steps are unit-spaced (`t = 0, 1, 2, …`); `observations[k]` is `y_k` (`None`: missing) and
//! `inputs[k]` drives the step from `k` to `k + 1`.

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{
    DiscretePlant, Gaussian, InputSchedule, Measurement, ModelError, Outcome, Scalar, Signal,
};

use crate::{
    EkfSettings, EmSettings, EmVariables, EstimationError, FilterPass, ProcessNoise, SensorModel,
    Smoothed, StateSpaceModel, identify_augmented_pipelined, smooth,
};

/// A linear-Gaussian state-space model (pykalman's `KalmanFilter` parameters: `A` =
/// `transition_matrices`, `H` = `observation_matrices`, `b`, `d` the offsets, `Q`, `R`, and the
/// initial state's Gaussian), with an optional control input `B u`.
///
/// # Example
/// A pykalman script — `kf = KalmanFilter(A, H, Q, R, m0, P0); kf.filter(y); kf.smooth(y);
/// kf.loglikelihood(y); kf.em(y, n_iter=10, em_vars=[Q, R])` — reads:
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Matrix2, SVector, Vector1, Vector2};
/// use steer_framework::Gaussian;
/// use steer_observers::{EmVariables, LinearGaussian};
/// let a = Matrix2::new(1.0, 1.0, 0.0, 1.0);
/// let h = Matrix1x2::new(1.0, 0.0);
/// let kf: LinearGaussian<2, 1> = LinearGaussian::new(a, h, Matrix2::identity() * 0.01,
///     Matrix1::new(0.5), Gaussian::new(Vector2::zeros(), Matrix2::identity())?)?;
/// let y: Vec<Option<SVector<f64, 1>>> = (0..50).map(|k| Some(Vector1::new(k as f64 + (k % 3) as f64 - 1.0))).collect();
/// let filtered = kf.filter(&y, &[])?;
/// let smoothed = kf.smooth(&y, &[])?;
/// let ll = kf.log_likelihood(&y, &[])?;
/// let noise = EmVariables { process_noise: true, measurement_noise: true, parameters: false,
///     initial_mean: false, initial_covariance: false };
/// let fit = kf.em(&y, &[], noise, 10)?;
/// assert_eq!(filtered.steps.len(), 50);
/// assert!(smoothed.covs[0][(0, 0)] <= filtered.steps[0].filtered_cov[(0, 0)]);
/// assert!(fit.log_likelihoods[9] > fit.log_likelihoods[0] && ll.is_finite());
/// assert!((fit.model.measurement_noise[(0, 0)] - 0.5).abs() > 1e-3); // R was re-estimated
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinearGaussian<const NX: usize, const NY: usize, const NU: usize = 0> {
    /// `A`.
    pub transition: SMatrix<f64, NX, NX>,
    /// `B`.
    pub control: SMatrix<f64, NX, NU>,
    /// `b`.
    pub transition_offset: SVector<f64, NX>,
    /// `H`.
    pub observation: SMatrix<f64, NY, NX>,
    /// `d`.
    pub observation_offset: SVector<f64, NY>,
    /// `Q` (per step).
    pub process_noise: SMatrix<f64, NX, NX>,
    /// `R`.
    pub measurement_noise: SMatrix<f64, NY, NY>,
    /// The initial state `x₀ ~ N(m₀, P₀)` (before `y₀`).
    pub initial: Gaussian<NX>,
}

/// The result of [`LinearGaussian::em`].
///
/// # Example
/// EM of `Q` and `R` on a random walk observed in noise: the log-likelihood never falls.
/// ```
/// use nalgebra::{Matrix1, SVector, Vector1};
/// use steer_framework::{Gaussian, Outcome};
/// use steer_observers::{EmVariables, LinearGaussian};
/// let kf: LinearGaussian<1, 1> = LinearGaussian::new(Matrix1::new(1.0), Matrix1::new(1.0),
///     Matrix1::new(1.0), Matrix1::new(1.0), Gaussian::new(Vector1::new(0.0), Matrix1::new(1.0))?)?;
/// let y: Vec<Option<SVector<f64, 1>>> = (0..40).map(|k| Some(Vector1::new(((k * 7) % 5) as f64 * 0.1))).collect();
/// let noise = EmVariables { process_noise: true, measurement_noise: true, ..EmVariables::none() };
/// let fit = kf.em(&y, &[], noise, 20)?;
/// assert_eq!(fit.log_likelihoods.len(), 20);
/// assert!(fit.log_likelihoods.windows(2).all(|w| w[1] >= w[0] - 1e-9));
/// assert!(matches!(fit.outcome, Outcome::Converged | Outcome::IterationLimit));
/// assert_eq!(fit.model.transition, kf.transition); // A was not estimated
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Serialize)]
pub struct LinearFit<const NX: usize, const NY: usize, const NU: usize> {
    /// The model with the estimated quantities replaced.
    pub model: LinearGaussian<NX, NY, NU>,
    /// The log-likelihood of the data under each iteration's E-step model.
    pub log_likelihoods: Vec<f64>,
    /// How the run ended.
    pub outcome: Outcome,
}

/// `x⁺ = A x + B u + b`.
#[derive(Debug, Clone, Copy)]
struct LinearStep<const NX: usize, const NU: usize> {
    a: SMatrix<f64, NX, NX>,
    b: SMatrix<f64, NX, NU>,
    offset: SVector<f64, NX>,
}

/// `y = H x + d`.
#[derive(Debug, Clone, Copy)]
struct LinearObservation<const NX: usize, const NY: usize> {
    h: SMatrix<f64, NY, NX>,
    offset: SVector<f64, NY>,
}

macro_rules! numbered {
    ($p:literal) => {
        [
            concat!($p, "0"),
            concat!($p, "1"),
            concat!($p, "2"),
            concat!($p, "3"),
            concat!($p, "4"),
            concat!($p, "5"),
            concat!($p, "6"),
            concat!($p, "7"),
            concat!($p, "8"),
            concat!($p, "9"),
            concat!($p, "10"),
            concat!($p, "11"),
            concat!($p, "12"),
            concat!($p, "13"),
            concat!($p, "14"),
            concat!($p, "15"),
        ]
    };
}
const STATE_NAMES: [&str; 16] = numbered!("x");
const INPUT_NAMES: [&str; 16] = numbered!("u");
const OUTPUT_NAMES: [&str; 16] = numbered!("y");

/// Dimensionless signals `x0, x1, …` (past the 16th: `x…`).
fn names<const N: usize>(table: &[&'static str; 16], rest: &'static str) -> [Signal; N] {
    std::array::from_fn(|i| Signal::new(table.get(i).copied().unwrap_or(rest), "1"))
}

impl<const NX: usize, const NU: usize> DiscretePlant<NX, NU> for LinearStep<NX, NU> {
    fn states(&self) -> [Signal; NX] {
        names(&STATE_NAMES, "x…")
    }
    fn inputs(&self) -> [Signal; NU] {
        names(&INPUT_NAMES, "u…")
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        _p: &SVector<D, 0>,
        _t: f64,
        _dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            let mut v = D::from(self.offset[i]);
            for j in 0..NX {
                v += x[j] * self.a[(i, j)];
            }
            for j in 0..NU {
                v += u[j] * self.b[(i, j)];
            }
            v
        }))
    }
}

impl<const NX: usize, const NU: usize, const NY: usize> Measurement<NX, NU, 0, NY>
    for LinearObservation<NX, NY>
{
    fn outputs(&self) -> [Signal; NY] {
        names(&OUTPUT_NAMES, "y…")
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, NY>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            let mut v = D::from(self.offset[i]);
            for j in 0..NX {
                v += x[j] * self.h[(i, j)];
            }
            v
        }))
    }
}

/// The sensor's name in the underlying [`StateSpaceModel`].
const SENSOR: &str = "y";

type Model<const NX: usize, const NU: usize> = StateSpaceModel<LinearStep<NX, NU>, NX, NU, 0>;

impl<const NX: usize, const NY: usize, const NU: usize> LinearGaussian<NX, NY, NU> {
    /// A model without control input or offsets.
    ///
    /// # Errors
    /// [`EstimationError::Covariance`] for a `Q` or `R` that is not symmetric positive
    /// semidefinite, [`EstimationError::Settings`] for non-finite matrices.
    pub fn new(
        transition: SMatrix<f64, NX, NX>,
        observation: SMatrix<f64, NY, NX>,
        process_noise: SMatrix<f64, NX, NX>,
        measurement_noise: SMatrix<f64, NY, NY>,
        initial: Gaussian<NX>,
    ) -> Result<Self, EstimationError> {
        let model = Self {
            transition,
            control: SMatrix::zeros(),
            transition_offset: SVector::zeros(),
            observation,
            observation_offset: SVector::zeros(),
            process_noise,
            measurement_noise,
            initial,
        };
        model.state_space()?;
        Ok(model)
    }

    /// Adds the control matrix `B`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix1, Matrix2, Matrix2x1, Matrix1x2, Vector2};
    /// use steer_framework::Gaussian;
    /// use steer_observers::LinearGaussian;
    /// let kf: LinearGaussian<2, 1, 1> = LinearGaussian::new(Matrix2::identity(), Matrix1x2::new(1.0, 0.0),
    ///     Matrix2::identity() * 0.1, Matrix1::new(1.0), Gaussian::new(Vector2::zeros(), Matrix2::identity())?)?
    ///     .with_control(Matrix2x1::new(0.5, 1.0));
    /// assert_eq!(kf.control[(1, 0)], 1.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn with_control(mut self, control: SMatrix<f64, NX, NU>) -> Self {
        self.control = control;
        self
    }

    /// Adds the offsets `b` and `d`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
    /// use steer_framework::Gaussian;
    /// use steer_observers::LinearGaussian;
    /// // y = H x + 5: a sensor with a known bias
    /// let kf: LinearGaussian<2, 1> = LinearGaussian::new(Matrix2::identity(), Matrix1x2::new(1.0, 0.0),
    ///     Matrix2::identity() * 0.1, Matrix1::new(1.0), Gaussian::new(Vector2::zeros(), Matrix2::identity())?)?
    ///     .with_offsets(Vector2::zeros(), Vector1::new(5.0));
    /// let pass = kf.filter(&[Some(Vector1::new(5.0))], &[])?;
    /// assert!(pass.steps[0].filtered_mean.norm() < 1e-12); // the bias explains the whole reading
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn with_offsets(
        mut self,
        transition_offset: SVector<f64, NX>,
        observation_offset: SVector<f64, NY>,
    ) -> Self {
        self.transition_offset = transition_offset;
        self.observation_offset = observation_offset;
        self
    }

    fn state_space(&self) -> Result<Model<NX, NU>, EstimationError> {
        let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
        if !(finite(self.transition.as_slice())
            && finite(self.control.as_slice())
            && finite(self.transition_offset.as_slice())
            && finite(self.observation.as_slice())
            && finite(self.observation_offset.as_slice()))
        {
            return Err(EstimationError::Settings {
                name: "linear model",
                why: "A, B, b, H and d must be finite".into(),
            });
        }
        StateSpaceModel::new(
            LinearStep {
                a: self.transition,
                b: self.control,
                offset: self.transition_offset,
            },
            SVector::zeros(),
            ProcessNoise::PerStep(self.process_noise),
        )?
        .with_sensor(
            SensorModel::<_, NY>::new(
                SENSOR,
                LinearObservation {
                    h: self.observation,
                    offset: self.observation_offset,
                },
            ),
            DMatrix::from_column_slice(NY, NY, self.measurement_noise.as_slice()),
        )
    }

    /// The time of the last step, observed or not: every estimator runs to it, so missing
    /// observations at the end are predicted through as pykalman does.
    fn last_step(observations: &[Option<SVector<f64, NY>>]) -> f64 {
        observations.len().saturating_sub(1) as f64
    }

    /// The data as the estimators take it: a unit-spaced schedule and a measurement log.
    fn data(
        observations: &[Option<SVector<f64, NY>>],
        inputs: &[SVector<f64, NU>],
    ) -> Result<(InputSchedule<NU>, MeasurementLog), EstimationError> {
        if observations.is_empty() {
            return Err(EstimationError::Settings {
                name: "observations",
                why: "need at least one time step".into(),
            });
        }
        if NU > 0 && inputs.len() + 1 < observations.len() {
            return Err(EstimationError::Settings {
                name: "inputs",
                why: format!(
                    "{} observations need at least {} inputs (one per step), got {}",
                    observations.len(),
                    observations.len() - 1,
                    inputs.len()
                ),
            });
        }
        let mut schedule = InputSchedule::new();
        // one entry per step, also without inputs: every step (a missing observation's too) is a
        // grid point, since A is the map of one step whatever the time between points
        for k in 0..observations.len() {
            let u = inputs.get(k).copied().unwrap_or_else(SVector::zeros);
            schedule.push(k as f64, u)?;
        }
        let outputs: [Signal; NY] = names(&OUTPUT_NAMES, "y…");
        let mut log = MeasurementLog::new(vec![SensorChannel::new(SENSOR, &outputs)])?;
        for (k, y) in observations.iter().enumerate() {
            if let Some(y) = y {
                log.push(k as f64, 0, y.iter().copied().collect())?;
            }
        }
        Ok((schedule, log))
    }

    /// The Kalman filter over `observations` (one grid point per step, missing ones predicted
    /// through).
    ///
    /// # Errors
    /// Invalid data (non-finite values, too few inputs) or a failed update.
    pub fn filter(
        &self,
        observations: &[Option<SVector<f64, NY>>],
        inputs: &[SVector<f64, NU>],
    ) -> Result<FilterPass<NX>, EstimationError> {
        let model = self.state_space()?;
        let (schedule, log) = Self::data(observations, inputs)?;
        let settings = EkfSettings::default().with_until(Self::last_step(observations))?;
        crate::filter(&model, &self.initial, 0.0, &schedule, &log, &settings)
    }

    /// The RTS smoother (with the lag-one cross-covariances).
    ///
    /// # Errors
    /// As [`LinearGaussian::filter`].
    pub fn smooth(
        &self,
        observations: &[Option<SVector<f64, NY>>],
        inputs: &[SVector<f64, NU>],
    ) -> Result<Smoothed<NX>, EstimationError> {
        smooth(&self.filter(observations, inputs)?)
    }

    /// The log-likelihood of the observations, `Σ log N(y_k; H x̂(k|k−1) + d, S_k)` (pykalman's
    /// `loglikelihood`).
    ///
    /// # Errors
    /// As [`LinearGaussian::filter`].
    pub fn log_likelihood(
        &self,
        observations: &[Option<SVector<f64, NY>>],
        inputs: &[SVector<f64, NU>],
    ) -> Result<f64, EstimationError> {
        Ok(self.filter(observations, inputs)?.log_likelihood)
    }

    /// `iterations` EM iterations estimating the quantities switched on in `vars` (the others
    /// keep their values), with pykalman's conventions: one smoothing pass per E-step, `Q`
    /// averaged over the `T − 1` transitions, `R` over the observed steps, `m₀ = x̂(0|N)`,
    /// `P₀ = P(0|N) + (x̂(0|N) − m₀)(·)ᵀ`. The run stops early only on a failure or a collapse.
    ///
    /// # Errors
    /// Invalid data or settings; failures during the iterations end the fit with a diverged
    /// [`Outcome`] instead.
    pub fn em(
        &self,
        observations: &[Option<SVector<f64, NY>>],
        inputs: &[SVector<f64, NU>],
        vars: EmVariables,
        iterations: usize,
    ) -> Result<LinearFit<NX, NY, NU>, EstimationError> {
        let model = self.state_space()?;
        let (schedule, log) = Self::data(observations, inputs)?;
        let mut settings = EmSettings::pykalman(iterations, vars);
        settings.ekf = settings.ekf.with_until(Self::last_step(observations))?;
        // the fit returns no trajectory: EM need not keep one; a long series re-runs its filter
        // segments on a second thread (the same numbers)
        settings.keep_trajectory = false;
        let fit = identify_augmented_pipelined::<_, NX, NU, 0, NX>(
            &model,
            &self.initial,
            &SMatrix::zeros(),
            0.0,
            &schedule,
            &log,
            &settings,
        )?;
        let mut fitted = *self;
        fitted.process_noise = fit.q;
        if let Some((_, r)) = fit.r.first() {
            fitted.measurement_noise = SMatrix::from_column_slice(r.as_slice());
        }
        fitted.initial = Gaussian {
            mean: if vars.initial_mean {
                fit.initial_state
            } else {
                self.initial.mean
            },
            cov: fit.initial_cov,
        };
        Ok(LinearFit {
            model: fitted,
            log_likelihoods: fit.history.iter().map(|h| h.log_likelihood).collect(),
            outcome: fit.outcome,
        })
    }

    /// Draws a trajectory of `steps` states and observations, `normal` supplying independent
    /// standard normal numbers (e.g. `rng.sample(StandardNormal)`).
    ///
    /// # Errors
    /// [`EstimationError::Covariance`] when `P₀`, `Q` or `R` has no square root.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector2};
    /// use steer_framework::Gaussian;
    /// use steer_observers::LinearGaussian;
    /// let kf: LinearGaussian<2, 1> = LinearGaussian::new(Matrix2::identity(), Matrix1x2::new(1.0, 0.0),
    ///     Matrix2::zeros(), Matrix1::zeros(), Gaussian::new(Vector2::new(3.0, 0.0), Matrix2::zeros())?)?;
    /// let (x, y) = kf.sample(4, &[], || 0.0)?;
    /// assert_eq!((x.len(), y[3][0]), (4, 3.0)); // noise-free: the state stays put
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[expect(
        clippy::type_complexity,
        reason = "states and observations, as pykalman's sample returns them"
    )]
    pub fn sample(
        &self,
        steps: usize,
        inputs: &[SVector<f64, NU>],
        mut normal: impl FnMut() -> f64,
    ) -> Result<(Vec<SVector<f64, NX>>, Vec<SVector<f64, NY>>), EstimationError> {
        let l0 = sqrt_of(&self.initial.cov, "initial covariance")?;
        let lq = sqrt_of(&self.process_noise, "process noise Q")?;
        let lr = sqrt_of(&self.measurement_noise, "measurement noise R")?;
        let (mut xs, mut ys) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
        let mut x = self.initial.mean + draw(&l0, &mut normal);
        for k in 0..steps {
            let v = draw(&lr, &mut normal);
            ys.push(self.observation * x + self.observation_offset + v);
            xs.push(x);
            let u = inputs.get(k).copied().unwrap_or_else(SVector::zeros);
            let w = draw(&lq, &mut normal);
            x = self.transition * x + self.control * u + self.transition_offset + w;
        }
        Ok((xs, ys))
    }
}

/// A square root of one of the model's covariances.
fn sqrt_of<const N: usize>(
    m: &SMatrix<f64, N, N>,
    what: &'static str,
) -> Result<SMatrix<f64, N, N>, EstimationError> {
    crate::inference::psd_square_root(m, what).map_err(crate::filter::core_error(None, 0, 0.0))
}

/// `L z` with `z` standard normal, drawn in order.
fn draw<const N: usize>(
    l: &SMatrix<f64, N, N>,
    normal: &mut impl FnMut() -> f64,
) -> SVector<f64, N> {
    l * SVector::<f64, N>::from_fn(|_, _| normal())
}
