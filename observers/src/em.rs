//! Expectation–maximization identification of process noise, measurement noise and model
//! parameters (thesis Algorithm 1; Shumway–Stoffer M-step for time-varying linearizations).
//!
//! Each iteration: E-step = the thesis's IEKS on the initial condition
//! ([`crate::smooth_initial_condition`]) with the current `Q`, `R_j`; M-step =
//! ```text
//! Q   = 1/N Σ_n (1/Δt_n) [ (x̂(n+1|N) − F(x̂(n|N)))(·)ᵀ + P(n+1|N) − C_n A_nᵀ − A_n C_nᵀ + A_n P(n|N) A_nᵀ ]
//! R_j = 1/M_j Σ_m [ (y_j,m − h_j(x̂(m|N)))(·)ᵀ + H P(m|N) Hᵀ ]
//! ```
//! with `C_n = P(n+1, n | N)`, `A_n`, `H` re-linearized at the smoothed states, `1/Δt_n` when `Q`
//! is per second. Model parameters are identified by augmenting the state with them (zero process
//! noise): the plant's author writes nothing for it.

use std::sync::Arc;

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;
use steer_framework::gaussian::{make_dynamic_symmetric_psd, make_symmetric_psd};
use steer_framework::{DiscretePlant, Gaussian, InputSchedule, MeasurementLog, Outcome, Reason};

use crate::augment::{Augmented, AugmentedSensor};
use crate::em_estep::{EStep, Pipelined, Rerun, Sequential, e_step, segment_length};
use crate::em_progress::EmProgress;
use crate::{
    EkfSettings, EstimationError, InitialConditionSettings, ProcessNoise, StateSpaceModel, TimeGrid,
};

/// The structure imposed on an estimated covariance after each M-step.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use steer_observers::Structure;
/// let m = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.5, 3.0]);
/// assert_eq!(Structure::Scalar.apply(&m, &m)[(1, 1)], 2.0);
/// assert_eq!(Structure::Diagonal.apply(&m, &m)[(0, 1)], 0.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Structure {
    /// Any symmetric PSD matrix.
    Full,
    /// Diagonal.
    Diagonal,
    /// A scalar times the identity (trace / n).
    Scalar,
    /// One scalar per diagonal block of this size (e.g. 3 for the needle's p, h, B blocks).
    BlockScalar(usize),
    /// Not estimated: kept at its initial value.
    Fixed,
}

impl Structure {
    /// Projects an unstructured estimate onto the structure (`previous` is returned for `Fixed`).
    pub fn apply(&self, estimate: &DMatrix<f64>, previous: &DMatrix<f64>) -> DMatrix<f64> {
        let n = estimate.nrows();
        match self {
            Self::Full => (estimate + estimate.transpose()) * 0.5,
            Self::Diagonal => DMatrix::from_diagonal(&estimate.diagonal()),
            Self::Scalar => DMatrix::identity(n, n) * (estimate.trace() / n.max(1) as f64),
            Self::BlockScalar(b) => {
                let b = (*b).max(1);
                let mut out = DMatrix::zeros(n, n);
                let mut start = 0;
                while start < n {
                    let len = b.min(n - start);
                    let mean =
                        (start..start + len).map(|i| estimate[(i, i)]).sum::<f64>() / len as f64;
                    for i in start..start + len {
                        out[(i, i)] = mean;
                    }
                    start += len;
                }
                out
            }
            Self::Fixed => previous.clone(),
        }
    }
}

/// Which quantities EM estimates, each on or off (pykalman's `em_vars`). A quantity that is off
/// keeps its starting value.
///
/// The default is the thesis's set: `Q`, every `R_j`, the parameters and the initial mean, with
/// the initial covariance held. It differs from pykalman's default, which also estimates the
/// initial covariance (and has no parameters): that set is [`EmVariables::pykalman`].
///
/// # Example
/// ```
/// use steer_observers::EmVariables;
/// let noise_only = EmVariables { initial_mean: false, parameters: false, ..EmVariables::default() };
/// assert!(noise_only.process_noise && noise_only.measurement_noise && !noise_only.initial_covariance);
/// assert!(EmVariables::pykalman().initial_covariance && !EmVariables::default().initial_covariance);
/// assert_eq!(EmVariables { parameters: false, ..EmVariables::all() }, EmVariables::pykalman());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct EmVariables {
    /// `Q` (default on; its structure is `EmSettings::q_structure`).
    pub process_noise: bool,
    /// Every `R_j` (default on; per-sensor structures, `Structure::Fixed` holds one sensor's).
    pub measurement_noise: bool,
    /// The model parameters, by state augmentation (default on).
    pub parameters: bool,
    /// The initial state mean: `x̂(0|N)` (default on).
    pub initial_mean: bool,
    /// The initial state covariance: `P(0|N) + (x̂(0|N) − m₀)(·)ᵀ` with `m₀` the (new) initial
    /// mean, pykalman's M-step (default off: the thesis keeps `P₀`).
    pub initial_covariance: bool,
}

impl EmVariables {
    /// Every quantity: `Q`, every `R_j`, the parameters, the initial mean and covariance.
    pub fn all() -> Self {
        Self {
            process_noise: true,
            measurement_noise: true,
            parameters: true,
            initial_mean: true,
            initial_covariance: true,
        }
    }

    /// Nothing: EM then only evaluates the likelihood of the starting values.
    ///
    /// # Example
    /// ```
    /// use steer_observers::EmVariables;
    /// let only_q = EmVariables { process_noise: true, ..EmVariables::none() };
    /// assert!(only_q.process_noise && !only_q.measurement_noise && !only_q.parameters);
    /// ```
    pub fn none() -> Self {
        Self {
            process_noise: false,
            measurement_noise: false,
            parameters: false,
            initial_mean: false,
            initial_covariance: false,
        }
    }

    /// pykalman's default `em_vars`: `Q`, `R`, the initial mean and the initial covariance (no
    /// parameters; pykalman's models have none).
    pub fn pykalman() -> Self {
        Self {
            parameters: false,
            ..Self::all()
        }
    }
}

impl Default for EmVariables {
    fn default() -> Self {
        Self {
            process_noise: true,
            measurement_noise: true,
            parameters: true,
            initial_mean: true,
            initial_covariance: false,
        }
    }
}

/// Settings of [`crate::identify`].
///
/// # Example
/// ```
/// use steer_observers::{EmSettings, Structure};
/// let s = EmSettings::default().with_r_floor("camera", 2.5e-9).with_r_structure("camera", Structure::Diagonal);
/// assert_eq!(s.max_iterations, 100);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EmSettings {
    /// Iteration limit (default 100, as in the thesis's experiments).
    pub max_iterations: usize,
    /// Converged when the largest relative change of the parameters, `Q` and every `R_j` (Frobenius)
    /// between iterations is below this (default 1e-3, the thesis's value; docs/decisions/0005).
    pub tolerance: f64,
    /// Structure of `Q` over the plant's states (default full; parameters always get 0).
    pub q_structure: Structure,
    /// Structure of every `R_j` unless overridden (default full).
    pub r_structure: Structure,
    /// Per-sensor structures.
    pub r_structure_overrides: Vec<(String, Structure)>,
    /// Per-sensor floors on the diagonal of `R_j` (e.g. the thesis's `R_p ≥ 2.5e-9 m²`).
    pub r_floors: Vec<(String, f64)>,
    /// Converged also when the parameters changed less than `tolerance` and the log-likelihood
    /// by less than this, relative (default 1e-7): a fit whose parameters and likelihood have
    /// settled stops even while a noise estimate still creeps.
    pub log_likelihood_tolerance: f64,
    /// A noise covariance whose trace falls below this fraction of its starting value has
    /// collapsed (a degenerate maximum of the likelihood): the run ends with
    /// [`Reason::CollapsedNoise`] naming it and the iteration, keeping the estimates before the
    /// collapse (default 1e-6; 0 disables the check; floors are the explicit way to bound a
    /// variance, `r_floors`).
    pub collapse_ratio: f64,
    /// Which quantities are estimated (default: `Q`, every `R_j`, the parameters and the
    /// initial mean).
    pub estimate: EmVariables,
    /// The E-step's IEKS settings (`max_passes = 1`: a single smoothing pass, plain EM).
    pub initial_condition: InitialConditionSettings,
    /// EKF settings.
    pub ekf: EkfSettings,
    /// Keep the last E-step's smoothed trajectory in [`EmResult::smoothed_states`] (default
    /// on). Off, a long series is fitted in less memory: beyond a fixed budget for a short pass's
    /// moments, EM then holds per grid point only the grid and the data
    /// (docs/design/em-memory.md).
    pub keep_trajectory: bool,
    /// Called after every iteration (default: nothing), e.g. for a progress bar.
    #[serde(skip)]
    pub progress: EmProgress,
}

impl Default for EmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance: 1e-3,
            q_structure: Structure::Full,
            r_structure: Structure::Full,
            r_structure_overrides: Vec::new(),
            r_floors: Vec::new(),
            log_likelihood_tolerance: 1e-7,
            collapse_ratio: 1e-6,
            estimate: EmVariables::default(),
            initial_condition: InitialConditionSettings::default(),
            ekf: EkfSettings::default(),
            keep_trajectory: true,
            progress: EmProgress::default(),
        }
    }
}

impl EmSettings {
    /// pykalman's EM: exactly `iterations` iterations (no convergence test), one smoothing
    /// pass per E-step, full Q and R, estimating the quantities of `vars` (never parameters).
    ///
    /// # Example
    /// ```
    /// use steer_observers::{EmSettings, EmVariables};
    /// let s = EmSettings::pykalman(10, EmVariables::default());
    /// assert_eq!((s.max_iterations, s.initial_condition.max_passes, s.estimate.parameters), (10, 1, false));
    /// ```
    #[must_use]
    pub fn pykalman(iterations: usize, vars: EmVariables) -> Self {
        Self {
            max_iterations: iterations,
            tolerance: f64::MIN_POSITIVE,
            log_likelihood_tolerance: 0.0,
            q_structure: Structure::Full,
            r_structure: Structure::Full,
            estimate: EmVariables {
                parameters: false,
                ..vars
            },
            initial_condition: InitialConditionSettings {
                max_passes: 1,
                ..InitialConditionSettings::default()
            },
            ..Self::default()
        }
    }

    /// Checks every setting (called by EM before anything runs; sensor names are checked
    /// against the model there too).
    ///
    /// # Errors
    /// [`EstimationError::Settings`] naming the setting.
    ///
    /// # Example
    /// ```
    /// use steer_observers::EmSettings;
    /// assert!(EmSettings { tolerance: 0.0, ..EmSettings::default() }.validate().is_err());
    /// assert!(EmSettings::default().validate().is_ok());
    /// ```
    pub fn validate(&self) -> Result<(), EstimationError> {
        let settings = self;
        settings.initial_condition.validate()?;
        settings.ekf.validate()?;
        let fraction = |v: f64| v.is_finite() && (0.0..1.0).contains(&v);
        if !(fraction(settings.collapse_ratio)
            && settings.log_likelihood_tolerance.is_finite()
            && settings.log_likelihood_tolerance >= 0.0)
        {
            return Err(EstimationError::Settings {
                name: "EM",
                why: format!(
                    "need 0 ≤ collapse_ratio < 1 and a finite log_likelihood_tolerance ≥ 0, got {} and {}",
                    settings.collapse_ratio, settings.log_likelihood_tolerance
                ),
            });
        }
        if settings.max_iterations == 0
            || !(settings.tolerance.is_finite() && settings.tolerance > 0.0)
        {
            return Err(EstimationError::Settings {
                name: "EM",
                why: format!(
                    "need max_iterations ≥ 1 and a positive tolerance, got {} and {:e}",
                    settings.max_iterations, settings.tolerance
                ),
            });
        }
        Ok(())
    }

    /// Adds a floor on the diagonal of sensor `name`'s `R`.
    ///
    /// # Example
    /// ```
    /// // the thesis's camera: R never below (0.05 mm)²
    /// let settings = steer_observers::EmSettings::default().with_r_floor("camera", 2.5e-9);
    /// assert_eq!(settings.r_floors, vec![("camera".to_string(), 2.5e-9)]);
    /// ```
    #[must_use]
    pub fn with_r_floor(mut self, name: &str, floor: f64) -> Self {
        self.r_floors.push((name.to_string(), floor));
        self
    }

    /// Sets the structure of sensor `name`'s `R`.
    ///
    /// # Example
    /// ```
    /// use steer_observers::{EmSettings, Structure};
    /// let settings = EmSettings::default().with_r_structure("field", Structure::Diagonal);
    /// assert_eq!(settings.r_structure_overrides[0].0, "field");
    /// ```
    #[must_use]
    pub fn with_r_structure(mut self, name: &str, structure: Structure) -> Self {
        self.r_structure_overrides
            .push((name.to_string(), structure));
        self
    }
}

/// One EM iteration's record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EmIteration {
    /// Log-likelihood of the data under the model used in this iteration's E-step.
    pub log_likelihood: f64,
    /// Parameters after the M-step.
    pub params: Vec<f64>,
    /// `Q` after the M-step (plant states, per second or per step as given).
    pub q: DMatrix<f64>,
    /// Every `R_j` after the M-step, in the model's sensor order.
    pub r: Vec<DMatrix<f64>>,
    /// EKS passes in the E-step.
    pub ieks_passes: usize,
}

/// Result of [`crate::identify`].
#[derive(Debug, Clone, Serialize)]
pub struct EmResult<const NX: usize, const NP: usize> {
    /// Identified parameters.
    pub params: SVector<f64, NP>,
    /// Identified process noise over the plant's states (per second or per step, as given).
    pub q: SMatrix<f64, NX, NX>,
    /// Identified measurement noise per sensor (name, matrix).
    pub r: Vec<(String, DMatrix<f64>)>,
    /// The initial state: the last E-step's `x̂(0|N)` when [`EmVariables::initial_mean`] is on,
    /// else the prior mean it was held at.
    pub initial_state: SVector<f64, NX>,
    /// The initial covariance after the last M-step (the prior's unless
    /// [`EmVariables::initial_covariance`] is on).
    pub initial_cov: SMatrix<f64, NX, NX>,
    /// Every iteration.
    pub history: Vec<EmIteration>,
    /// How the run ended (serialized as `status`, the key the reports have always used).
    #[serde(rename = "status")]
    pub outcome: Outcome,
    /// Times of the smoothed trajectory, s.
    pub smoothed_times: Vec<f64>,
    /// Smoothed plant states of the E-step that gave these estimates (the last one, or the best
    /// one after a stall); empty when [`EmSettings::keep_trajectory`] is off.
    pub smoothed_states: Vec<SVector<f64, NX>>,
    /// How often an `R` floor was applied.
    pub floors_applied: usize,
    /// How often an M-step estimate had to be repaired to be PSD.
    pub psd_repairs: usize,
    /// Each time the run met its convergence test at a point that is not a maximum of the
    /// likelihood (a noise estimate stuck near a poor start: scaling it by 10 or 1/10 raised
    /// the likelihood) and went on from the better point, what was scaled and by how much the
    /// likelihood rose.
    pub saddle_escapes: Vec<String>,
}

/// The outcome of a failed iteration.
pub(crate) fn divergence(e: &EstimationError) -> Outcome {
    use crate::inference::InferenceError as I;
    let (step, t, reason) = match e {
        EstimationError::Model { step, t, source } => (
            Some(*step),
            Some(*t),
            if matches!(source, steer_framework::ModelError::Singular { .. }) {
                Reason::SingularModel
            } else {
                Reason::ModelFailure
            },
        ),
        EstimationError::NotPositiveDefinite { step, t, .. } => {
            (Some(*step), Some(*t), Reason::NotPositiveDefinite)
        }
        EstimationError::NonFinite { step, t, .. } => (Some(*step), Some(*t), Reason::NonFinite),
        EstimationError::Inference {
            step, t, source, ..
        } => (
            Some(*step),
            Some(*t),
            match source {
                I::NotPositiveDefinite { .. } => Reason::NotPositiveDefinite,
                I::LostDefiniteness { .. } => Reason::LostDefiniteness,
                I::NonFinite { .. } => Reason::NonFinite,
                I::NoConvergence { .. } => Reason::NoProgress,
                _ => Reason::ModelFailure,
            },
        ),
        EstimationError::Covariance { .. } => (None, None, Reason::NotPositiveDefinite),
        _ => (None, None, Reason::ModelFailure),
    };
    Outcome::diverged(reason, e.to_string(), step, t)
}

/// The collapse of a noise estimate (trace below `ratio` of its start): which and when.
fn collapse<const NX: usize, const NU: usize, const NP: usize>(
    ratio: f64,
    (q, q_start): (&SMatrix<f64, NX, NX>, &SMatrix<f64, NX, NX>),
    r: &[DMatrix<f64>],
    sensors: &[crate::SensorSpec<NX, NU, NP>],
    iteration: usize,
) -> Option<Outcome> {
    if ratio == 0.0 {
        return None;
    }
    let collapsed = |now: f64, start: f64| start > 0.0 && now < ratio * start;
    let message = |what: String, now: f64, start: f64| {
        format!(
            "{what} collapsed at iteration {iteration}: trace {now:.3e}, below {ratio:e} of its start {start:.3e} \
             (a degenerate maximum of the likelihood; bound it with a floor or hold it fixed)"
        )
    };
    if collapsed(q.trace(), q_start.trace()) {
        return Some(Outcome::diverged(
            Reason::CollapsedNoise,
            message("process noise Q".into(), q.trace(), q_start.trace()),
            Some(iteration),
            None,
        ));
    }
    for (rj, spec) in r.iter().zip(sensors) {
        if collapsed(rj.trace(), spec.noise.trace()) {
            return Some(Outcome::diverged(
                Reason::CollapsedNoise,
                message(
                    format!("measurement noise R of sensor `{}`", spec.model.name()),
                    rj.trace(),
                    spec.noise.trace(),
                ),
                Some(iteration),
                None,
            ));
        }
    }
    None
}

/// The E-step with the noise `(noise, r)` put into `model`: the smoother on the grid, with the
/// initial-condition passes of `settings`, and (when `sums`) the M-step's sums over its last
/// pass.
fn e_step_at<F, R, const NA: usize, const NU: usize>(
    model: &mut StateSpaceModel<F, NA, NU, 0>,
    noise: ProcessNoise<NA>,
    r: &[DMatrix<f64>],
    prior: &Gaussian<NA>,
    (inputs, log, grid): (&InputSchedule<NU>, &MeasurementLog, &TimeGrid),
    (settings, segment, sums): (&EmSettings, usize, bool),
) -> Result<EStep<NA>, EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
    R: Rerun<F, NA, NU>,
{
    let per_second = matches!(noise, ProcessNoise::PerSecond(_));
    model.process_noise = noise;
    for (spec, rj) in model.sensors.iter_mut().zip(r) {
        spec.noise.clone_from(rj);
    }
    e_step::<F, R, NA, NU>(
        model,
        prior,
        (inputs, log, grid),
        (&settings.ekf, &settings.initial_condition),
        (r, per_second),
        (segment, settings.keep_trajectory && sums, sums),
    )
}

/// The plant states of augmented states `[x; p]`.
fn plant_states<const NX: usize, const NA: usize>(
    means: &[SVector<f64, NA>],
) -> Vec<SVector<f64, NX>> {
    means
        .iter()
        .map(|m| m.fixed_rows::<NX>(0).into_owned())
        .collect()
}

/// Iterations in a row with a falling log-likelihood after which EM stops.
const FALLING_LIMIT: usize = 5;

/// How often one run may leave a point that met the convergence test but is not a maximum.
const ESCAPE_LIMIT: usize = 3;

/// The factors a noise estimate is scaled by to test that a converged point is a maximum.
const ESCAPE_SCALES: [f64; 2] = [10.0, 0.1];

/// How much (relative) a scaled noise estimate must raise the log-likelihood to count as a
/// better point: far above the round-off of a pass, far below a real difference.
const ESCAPE_MARGIN: f64 = 1e-6;

fn relative_change(new: &DMatrix<f64>, old: &DMatrix<f64>) -> f64 {
    (new - old).norm() / old.norm().max(new.norm()).max(f64::MIN_POSITIVE)
}

/// [`crate::identify`] with the augmented size `NA = NX + NP` spelled out (checked at compile
/// time): the entry for models larger than the sizes [`crate::AugmentedSize`] covers.
///
/// `prior` is the belief about the initial plant state, `parameter_cov` the prior covariance of
/// the parameter guess `model.params`.
///
/// # Errors
/// Invalid settings or data (unknown sensor, measurement before `t0`). Failures during the
/// iterations are not errors: they end the run with [`Outcome::Diverged`] and the last good
/// estimates (never NaN).
///
/// # Example
/// The TipNeedle's 6 states and 1 parameter, with `NA = 7` spelled out, give what
/// [`crate::identify`] gives:
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{identify, identify_augmented, EmSettings, EstimationProblem, ProcessNoise,
///     SensorModel, StateSpaceModel};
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
/// let cov = SMatrix::<f64, 1, 1>::new(100.0);
/// let settings = EmSettings { max_iterations: 2, ..EmSettings::default() };
/// let fit = identify_augmented::<_, 6, 4, 1, 7>(&model, &prior, &cov, 0.0, &u, &log, &settings)?;
/// let problem = EstimationProblem::new(&model, prior, 0.0, &u, &log)?.with_parameter_prior(cov)?;
/// let same = identify(&problem, &settings)?;
/// assert_eq!((fit.params, fit.q), (same.params, same.q));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn identify_augmented<F, const NX: usize, const NU: usize, const NP: usize, const NA: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    parameter_cov: &SMatrix<f64, NP, NP>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EmSettings,
) -> Result<EmResult<NX, NP>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    identify_in_segments::<F, Sequential, NX, NU, NP, NA>(
        model,
        (prior, parameter_cov, t0),
        (inputs, log),
        settings,
        None,
    )
}

/// [`identify_augmented`] on two threads, for plants that are `Sync`: when the E-step streams
/// a long series (docs/design/em-memory.md), a second thread runs the filter again over the
/// next segment while the backward sweep works through the current one. The numbers are those
/// of [`identify_augmented`] to the bit; only the time differs. Series whose passes fit the
/// memory budget run on one thread, as there is nothing to run again.
///
/// # Errors
/// As [`identify_augmented`].
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{identify_augmented, identify_augmented_pipelined, EmSettings, ProcessNoise,
///     SensorModel, StateSpaceModel};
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
/// let cov = SMatrix::<f64, 1, 1>::new(100.0);
/// let settings = EmSettings { max_iterations: 2, ..EmSettings::default() };
/// let two = identify_augmented_pipelined::<_, 6, 4, 1, 7>(&model, &prior, &cov, 0.0, &u, &log, &settings)?;
/// let one = identify_augmented::<_, 6, 4, 1, 7>(&model, &prior, &cov, 0.0, &u, &log, &settings)?;
/// assert_eq!((two.params, two.q), (one.params, one.q));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn identify_augmented_pipelined<
    F,
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NA: usize,
>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    parameter_cov: &SMatrix<f64, NP, NP>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EmSettings,
) -> Result<EmResult<NX, NP>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP> + Sync,
{
    identify_in_segments::<F, Pipelined, NX, NU, NP, NA>(
        model,
        (prior, parameter_cov, t0),
        (inputs, log),
        settings,
        None,
    )
}

/// [`identify_augmented`] with the E-step's segment length chosen (`None`: by the memory budget
/// of `crate::em_estep`) and its re-runs by `R`; the tests run short segments against one.
pub(crate) fn identify_in_segments<
    F,
    R,
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NA: usize,
>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    (prior, parameter_cov, t0): (&Gaussian<NX>, &SMatrix<f64, NP, NP>, f64),
    (inputs, log): (&InputSchedule<NU>, &MeasurementLog),
    settings: &EmSettings,
    segment: Option<usize>,
) -> Result<EmResult<NX, NP>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
    R: for<'a> Rerun<Augmented<'a, F, NX, NU, NP, NA>, NA, NU>,
{
    settings.validate()?;
    let sensor_names: Vec<String> = model
        .sensors
        .iter()
        .map(|s| s.model.name().to_string())
        .collect();
    let named = settings
        .r_floors
        .iter()
        .map(|(n, _)| n)
        .chain(settings.r_structure_overrides.iter().map(|(n, _)| n));
    for name in named {
        if !sensor_names.contains(name) {
            return Err(EstimationError::Settings {
                name: "EM sensor settings",
                why: format!(
                    "no sensor `{name}` (the model has: {})",
                    sensor_names.join(", ")
                ),
            });
        }
    }
    let transition = Augmented::<F, NX, NU, NP, NA>::new(&model.transition);
    let wrap = |q: &SMatrix<f64, NX, NX>| -> SMatrix<f64, NA, NA> {
        SMatrix::from_fn(|i, j| if i < NX && j < NX { q[(i, j)] } else { 0.0 })
    };
    let per_second = matches!(model.process_noise, ProcessNoise::PerSecond(_));
    let mut q = *model.process_noise.matrix();
    let mut r: Vec<DMatrix<f64>> = model.sensors.iter().map(|s| s.noise.clone()).collect();
    let mut prior_a = Gaussian {
        mean: SVector::<f64, NA>::from_fn(|i, _| {
            if i < NX {
                prior.mean[i]
            } else {
                model.params[i - NX]
            }
        }),
        cov: SMatrix::<f64, NA, NA>::from_fn(|i, j| {
            if i < NX && j < NX {
                prior.cov[(i, j)]
            } else if i >= NX && j >= NX && settings.estimate.parameters {
                parameter_cov[(i - NX, j - NX)]
            } else {
                0.0
            }
        }),
    };
    let structure_of = |name: &str| {
        if !settings.estimate.measurement_noise {
            return Structure::Fixed;
        }
        settings
            .r_structure_overrides
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map_or(settings.r_structure, |(_, s)| *s)
    };
    let mut best: Option<(f64, usize, EmResult<NX, NP>)> = None;
    let mut falling = 0;
    let mut result = EmResult {
        params: model.params,
        q,
        r: sensor_names
            .iter()
            .cloned()
            .zip(r.iter().cloned())
            .collect(),
        initial_state: prior.mean,
        initial_cov: prior.cov,
        history: Vec::new(),
        outcome: Outcome::IterationLimit,
        smoothed_times: Vec::new(),
        smoothed_states: Vec::new(),
        floors_applied: 0,
        psd_repairs: 0,
        saddle_escapes: Vec::new(),
    };
    let noise_of = |q: &SMatrix<f64, NX, NX>| {
        if per_second {
            ProcessNoise::PerSecond(wrap(q))
        } else {
            ProcessNoise::PerStep(wrap(q))
        }
    };
    // the augmented model and the grid are built once; each iteration only replaces Q and R_j
    let mut aug = StateSpaceModel::new(transition, SVector::<f64, 0>::zeros(), noise_of(&q))?;
    for (s, rj) in model.sensors.iter().zip(&r) {
        aug = aug.with_sensor(
            AugmentedSensor::<NX, NU, NP, NA> {
                inner: Arc::clone(&s.model),
            },
            rj.clone(),
        )?;
    }
    let grid = TimeGrid::build(
        &aug,
        inputs,
        log,
        t0,
        settings.ekf.max_step,
        settings.ekf.until,
    )?;
    let segment = segment
        .filter(|&k| k > 0)
        .unwrap_or_else(|| segment_length::<NA>(grid.times.len()));
    for _iteration in 0..settings.max_iterations {
        // E-step
        let e = match e_step_at::<_, R, NA, NU>(
            &mut aug,
            noise_of(&q),
            &r,
            &prior_a,
            (inputs, log, &grid),
            (settings, segment, true),
        ) {
            Ok(e) => e,
            Err(err) => {
                result.outcome = divergence(&err);
                return Ok(result);
            }
        };
        let ll = e.log_likelihood;
        if !ll.is_finite() {
            result.outcome = Outcome::diverged(
                Reason::NonFinite,
                "log-likelihood is not finite",
                None,
                None,
            );
            return Ok(result);
        }
        // EM cannot lower the likelihood of its own iterates; an approximate (linearized)
        // E-step can. Keep the estimates at the likelihood's best and stop once it has fallen
        // for FALLING_LIMIT iterations in a row.
        match best.as_ref() {
            Some((best_ll, _, _)) if ll < *best_ll => falling += 1,
            _ => {
                // the estimates that gave this likelihood, with this E-step's trajectory; the
                // history (the run's, whatever is kept) and the previous trajectory stay out
                // of the copy
                let history = std::mem::take(&mut result.history);
                let times = std::mem::take(&mut result.smoothed_times);
                let states = std::mem::take(&mut result.smoothed_states);
                let mut at_best = result.clone();
                (
                    result.history,
                    result.smoothed_times,
                    result.smoothed_states,
                ) = (history, times, states);
                if settings.keep_trajectory {
                    at_best.smoothed_times.clone_from(&grid.times);
                    at_best.smoothed_states = plant_states(&e.means);
                }
                best = Some((ll, result.history.len(), at_best));
                falling = 0;
            }
        }
        if falling >= FALLING_LIMIT
            && let Some((best_ll, at, at_best)) = best.take()
        {
            let history = std::mem::take(&mut result.history);
            result = at_best;
            result.history = history;
            result.outcome = Outcome::stalled(
                Reason::NoProgress,
                format!(
                    "the log-likelihood fell for {FALLING_LIMIT} iterations in a row (to {ll:.6e} from {best_ll:.6e}; a linearized E-step has no ascent guarantee): the estimates that gave the best likelihood, iteration {at}, are kept"
                ),
            );
            return Ok(result);
        }
        // M-step: the sums the E-step gathered over its last pass; a failure to re-linearize
        // is reported as a divergence (a data error as an error), Q's before R's
        let stats = e.statistics;
        let fail = |err: EstimationError, mut result: EmResult<NX, NP>| match err {
            EstimationError::Model { .. } => {
                result.outcome = divergence(&err);
                Ok(result)
            }
            other => Err(other),
        };
        if let Some(err) = stats.q_failure {
            return fail(err, result);
        }
        let (q_sum, intervals) = (stats.q_sum, stats.intervals);
        let q_est = DMatrix::from_fn(NX, NX, |i, j| q_sum[(i, j)] / intervals.max(1) as f64);
        let q_old = DMatrix::from_column_slice(NX, NX, q.as_slice());
        let mut q_new = SMatrix::<f64, NX, NX>::from_column_slice(
            if settings.estimate.process_noise {
                settings.q_structure
            } else {
                Structure::Fixed
            }
            .apply(&q_est, &q_old)
            .as_slice(),
        );
        match make_symmetric_psd(&mut q_new, 0.0) {
            Ok(rep) if rep.changed() => result.psd_repairs += 1,
            Ok(_) => {}
            Err(e) => {
                result.outcome = divergence(&EstimationError::Covariance {
                    what: "M-step estimate of Q",
                    source: e,
                });
                return Ok(result);
            }
        }
        // M-step: every R_j
        if let Some(err) = stats.r_failure {
            return fail(err, result);
        }
        let (r_sum, counts) = (stats.r_sum, stats.counts);
        let mut r_new = Vec::with_capacity(r.len());
        for (j, name) in sensor_names.iter().enumerate() {
            if counts[j] == 0 {
                r_new.push(r[j].clone());
                continue;
            }
            let est = &r_sum[j] / counts[j] as f64;
            let mut m = structure_of(name).apply(&est, &r[j]);
            for (_, floor) in settings.r_floors.iter().filter(|(n, _)| n == name) {
                for i in 0..m.nrows() {
                    if m[(i, i)] < *floor {
                        m[(i, i)] = *floor;
                        result.floors_applied += 1;
                    }
                }
            }
            // keep R invertible: raise its spectrum to a tiny positive floor (reported)
            let floor = 1e-12 * m.amax().max(f64::MIN_POSITIVE);
            match make_dynamic_symmetric_psd(&mut m, floor) {
                Ok(rep) if rep.changed() => result.psd_repairs += 1,
                Ok(_) => {}
                Err(e) => {
                    result.outcome = divergence(&EstimationError::Covariance {
                        what: "M-step estimate of R",
                        source: e,
                    });
                    return Ok(result);
                }
            }
            r_new.push(m);
        }
        // parameters and initial state from the E-step's smoothed x̂(0|N)
        let x0a = e.first_mean.unwrap_or(e.prior.mean);
        let params_new = SVector::<f64, NP>::from_fn(|i, _| x0a[NX + i]);
        if params_new.iter().any(|v| !v.is_finite()) || q_new.iter().any(|v| !v.is_finite()) {
            result.outcome = Outcome::diverged(
                Reason::NonFinite,
                "an estimate became non-finite",
                None,
                None,
            );
            return Ok(result);
        }
        if let Some(outcome) = collapse(
            settings.collapse_ratio,
            (&q_new, model.process_noise.matrix()),
            &r_new,
            &model.sensors,
            result.history.len() + 1,
        ) {
            result.outcome = outcome;
            return Ok(result);
        }
        let change_ll = result.history.last().map_or(f64::INFINITY, |h| {
            (ll - h.log_likelihood).abs() / ll.abs().max(1.0)
        });
        let change_p = (0..NP)
            .map(|i| (params_new[i] - result.params[i]).abs() / result.params[i].abs().max(1e-12))
            .fold(0.0, f64::max);
        let change_q = relative_change(
            &DMatrix::from_column_slice(NX, NX, q_new.as_slice()),
            &q_old,
        );
        let change_r = r_new
            .iter()
            .zip(&r)
            .map(|(a, b)| relative_change(a, b))
            .fold(0.0, f64::max);
        // record
        result.history.push(EmIteration {
            log_likelihood: ll,
            params: params_new.iter().copied().collect(),
            q: DMatrix::from_column_slice(NX, NX, q_new.as_slice()),
            r: r_new.clone(),
            ieks_passes: e.passes,
        });
        if let Some(record) = result.history.last() {
            settings.progress.report(result.history.len(), record);
        }
        q = q_new;
        r = r_new;
        let mut next_mean = x0a;
        if !settings.estimate.initial_mean {
            next_mean.fixed_rows_mut::<NX>(0).copy_from(&prior.mean);
        }
        if settings.estimate.initial_covariance {
            // pykalman's M-step: E[x₀x₀ᵀ] − m₀E[x₀]ᵀ − E[x₀]m₀ᵀ + m₀m₀ᵀ over the plant states
            let d = (x0a - next_mean).fixed_rows::<NX>(0).into_owned();
            let p0 = e
                .first_cov
                .unwrap_or(e.prior.cov)
                .fixed_view::<NX, NX>(0, 0)
                + d * d.transpose();
            prior_a.cov.fixed_view_mut::<NX, NX>(0, 0).copy_from(&p0);
        }
        prior_a.mean = next_mean;
        result.params = params_new;
        result.q = q;
        result.r = sensor_names
            .iter()
            .cloned()
            .zip(r.iter().cloned())
            .collect();
        // the initial state used next: x̂(0|N), or the prior mean it is held at
        result.initial_state = SVector::from_fn(|i, _| next_mean[i]);
        result.initial_cov = prior_a.cov.fixed_view::<NX, NX>(0, 0).into_owned();
        if settings.keep_trajectory {
            result.smoothed_times.clone_from(&grid.times);
            result.smoothed_states = plant_states(&e.means);
        }
        let settled =
            change_p < settings.tolerance && change_ll < settings.log_likelihood_tolerance;
        if change_p.max(change_q).max(change_r) < settings.tolerance || settled {
            // EM's fixed points include saddles: a noise estimate started far too small can stay
            // there while the other absorbs the misfit. Test the point against its neighbours
            // along each estimated noise scale and go on from a better one.
            if result.saddle_escapes.len() < ESCAPE_LIMIT {
                let estimated_q = settings.estimate.process_noise
                    && !matches!(settings.q_structure, Structure::Fixed);
                let mut candidates: Vec<(Option<usize>, f64)> = Vec::new();
                for scale in ESCAPE_SCALES {
                    if estimated_q {
                        candidates.push((None, scale));
                    }
                    for (j, name) in sensor_names.iter().enumerate() {
                        if settings.estimate.measurement_noise
                            && !matches!(structure_of(name), Structure::Fixed)
                        {
                            candidates.push((Some(j), scale));
                        }
                    }
                }
                let mut likelihood_at = |q: &SMatrix<f64, NX, NX>, r: &[DMatrix<f64>]| {
                    e_step_at::<_, R, NA, NU>(
                        &mut aug,
                        noise_of(q),
                        r,
                        &prior_a,
                        (inputs, log, &grid),
                        (settings, segment, false),
                    )
                    .ok()
                    .map(|e| e.log_likelihood)
                    .filter(|ll| ll.is_finite())
                };
                if !candidates.is_empty()
                    && let Some(here) = likelihood_at(&q, &r)
                {
                    let mut better: Option<(Option<usize>, f64, f64)> = None;
                    for &(which, scale) in &candidates {
                        let (mut q_try, mut r_try) = (q, r.clone());
                        match which {
                            None => q_try *= scale,
                            Some(j) => r_try[j] *= scale,
                        }
                        // a variance held at its floor would always gain below it: not a move
                        // the M-step could keep
                        let below_a_floor = which.is_some_and(|j| {
                            settings
                                .r_floors
                                .iter()
                                .filter(|(name, _)| *name == sensor_names[j])
                                .any(|(_, floor)| {
                                    (0..r_try[j].nrows()).any(|i| r_try[j][(i, i)] < *floor)
                                })
                        });
                        if below_a_floor {
                            continue;
                        }
                        if let Some(ll_try) = likelihood_at(&q_try, &r_try)
                            && ll_try > here + ESCAPE_MARGIN * here.abs().max(1.0)
                            && better.is_none_or(|(_, _, best_ll)| ll_try > best_ll)
                        {
                            better = Some((which, scale, ll_try));
                        }
                    }
                    if let Some((which, scale, ll_try)) = better {
                        let what = match which {
                            None => {
                                q *= scale;
                                "process noise Q".to_string()
                            }
                            Some(j) => {
                                r[j] *= scale;
                                format!("measurement noise R of sensor `{}`", sensor_names[j])
                            }
                        };
                        // the estimates the run now stands at, also if the iteration limit
                        // ends it before the next M-step
                        result.q = q;
                        result.r = sensor_names
                            .iter()
                            .cloned()
                            .zip(r.iter().cloned())
                            .collect();
                        result.saddle_escapes.push(format!(
                            "iteration {}: {what} ×{scale} raised the log-likelihood from \
                             {here:.6e} to {ll_try:.6e}; the run went on from there",
                            result.history.len()
                        ));
                        continue;
                    }
                }
            }
            result.outcome = Outcome::Converged;
            return Ok(result);
        }
    }
    result.outcome = Outcome::IterationLimit;
    Ok(result)
}
