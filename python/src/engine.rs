//! The linear-Gaussian model at run-time sizes on the steer core: one implementation per state
//! size (1 to [`MAX_STATES`], the core's state is sized at compile time), any number of outputs
//! (the sensor is run-time sized), and the control input and the offsets folded into one
//! per-step drive `B u_k + b_k`, so pykalman's time-varying offsets come for free.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::measurements::{MeasurementLog, SensorChannel};
use steer_framework::{
    DiscretePlant, Gaussian, InputSchedule, Measurement, ModelError, Outcome, Scalar, Signal,
};
use steer_observers::{
    EkfSettings, EmSettings, EmVariables, EstimationError, ObservationLinearization,
    ObservationModel, ProcessNoise, SensorModel, StateSpaceModel, identify_augmented,
};

/// The most states a model from Python may have (one compiled implementation per size).
pub(crate) const MAX_STATES: usize = 12;

/// The sensor's name in the core's model.
const SENSOR: &str = "y";

/// A linear-Gaussian problem at run-time sizes: the model and its data.
#[derive(Debug, Clone)]
pub(crate) struct LinearProblem {
    /// `A`, nx × nx.
    pub a: DMatrix<f64>,
    /// `H`, ny × nx.
    pub h: DMatrix<f64>,
    /// `Q`, nx × nx.
    pub q: DMatrix<f64>,
    /// `R`, ny × ny.
    pub r: DMatrix<f64>,
    /// `m₀`.
    pub m0: DVector<f64>,
    /// `P₀`.
    pub p0: DMatrix<f64>,
    /// The drive `B u_k + b_k` of the step from `k` to `k + 1`, one per time step (the last one
    /// unused).
    pub drive: Vec<DVector<f64>>,
    /// `y_k − d_k`, `None` where missing.
    pub observations: Vec<Option<DVector<f64>>>,
}

/// The filter's moments, row-major flat: `means[k·nx + i]`, `covs[(k·nx + i)·nx + j]`.
#[derive(Debug, Clone)]
pub(crate) struct Moments {
    pub means: Vec<f64>,
    pub covs: Vec<f64>,
    /// `Cov(x_k, x_{k−1})`, zero at `k = 0` (pykalman's pairwise covariances); smoother only.
    pub lag_one: Vec<f64>,
    pub log_likelihood: f64,
}

/// An EM fit.
#[derive(Debug, Clone)]
pub(crate) struct Fit {
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub m0: DVector<f64>,
    pub p0: DMatrix<f64>,
    pub log_likelihoods: Vec<f64>,
    pub outcome: Outcome,
}

impl Fit {
    /// The fit of an EM run over `NX` states: its Q, first R (else `r`), initial mean (the
    /// identified one when `vars` estimates it, else `m0`), initial covariance and history.
    pub(crate) fn from_em<const NX: usize, const NP: usize>(
        fit: &steer_observers::EmResult<NX, NP>,
        r: &DMatrix<f64>,
        m0: &DVector<f64>,
        vars: EmVariables,
    ) -> Self {
        Self {
            q: DMatrix::from_column_slice(NX, NX, fit.q.as_slice()),
            r: fit.r.first().map_or_else(|| r.clone(), |(_, r)| r.clone()),
            m0: if vars.initial_mean {
                DVector::from_column_slice(fit.initial_state.as_slice())
            } else {
                m0.clone()
            },
            p0: DMatrix::from_column_slice(NX, NX, fit.initial_cov.as_slice()),
            log_likelihoods: fit.history.iter().map(|h| h.log_likelihood).collect(),
            outcome: fit.outcome.clone(),
        }
    }
}

/// The observed steps as the core's log: one sensor `y` of `ny` outputs, step `k` at `k·dt`.
pub(crate) fn observation_log(
    ny: usize,
    observations: &[Option<DVector<f64>>],
    dt: f64,
) -> Result<MeasurementLog, EstimationError> {
    let outputs = vec![Signal::new("y", ""); ny];
    let mut log = MeasurementLog::new(vec![SensorChannel::new(SENSOR, &outputs)])?;
    for (k, y) in observations.iter().enumerate() {
        if let Some(y) = y {
            log.push(k as f64 * dt, 0, y.iter().copied().collect())?;
        }
    }
    Ok(log)
}

/// `ekf` running to the schedule's last step (every front end here gives one schedule entry per
/// step), so steps without observations at the end are predicted through, as in pykalman.
pub(crate) fn to_last_step<const NU: usize>(
    ekf: EkfSettings,
    schedule: &InputSchedule<NU>,
) -> EkfSettings {
    EkfSettings {
        until: schedule.times().last().copied(),
        ..ekf
    }
}

/// The pass, checked to have one grid point per time step (every step has a schedule entry, so
/// nothing else is expected; anything else would misalign the returned rows).
pub(crate) fn one_point_per_step<const NX: usize>(
    pass: steer_observers::FilterPass<NX>,
    steps: usize,
) -> Result<steer_observers::FilterPass<NX>, EstimationError> {
    if pass.steps.len() == steps {
        return Ok(pass);
    }
    Err(EstimationError::Settings {
        name: "time grid",
        why: format!("{steps} steps gave {} grid points", pass.steps.len()),
    })
}

/// The prior `N(m0, P0)` at compile-time size.
pub(crate) fn prior<const NX: usize>(
    m0: &DVector<f64>,
    p0: &DMatrix<f64>,
) -> Result<Gaussian<NX>, EstimationError> {
    Gaussian::new(
        SVector::from_iterator(m0.iter().copied()),
        SMatrix::from_iterator(p0.iter().copied()),
    )
    .map_err(|source| EstimationError::Covariance {
        what: "initial state covariance P0",
        source,
    })
}

/// The work one state size can do.
pub(crate) trait LinearEngine: Send + Sync {
    fn filter(&self, problem: &LinearProblem) -> Result<Moments, EstimationError>;
    fn smooth(&self, problem: &LinearProblem) -> Result<Moments, EstimationError>;
    fn em(
        &self,
        problem: &LinearProblem,
        vars: EmVariables,
        iterations: usize,
    ) -> Result<Fit, EstimationError>;
}

/// The implementation for `nx` states and `ny` outputs: sized at compile time for up to 8
/// states and 3 outputs (the sensor's correction then allocates nothing), with a run-time sized
/// sensor otherwise.
///
/// # Errors
/// A message for 0 or more than [`MAX_STATES`] states.
pub(crate) fn engine(nx: usize, ny: usize) -> Result<Box<dyn LinearEngine>, String> {
    macro_rules! fixed {
        ($($n:literal),*) => {
            match (nx, ny) {
                $(
                    ($n, 1) => return Ok(Box::new(Engine::<$n, 1>)),
                    ($n, 2) => return Ok(Box::new(Engine::<$n, 2>)),
                    ($n, 3) => return Ok(Box::new(Engine::<$n, 3>)),
                )*
                _ => {}
            }
        };
    }
    fixed!(1, 2, 3, 4, 5, 6, 7, 8);
    macro_rules! sizes {
        ($($n:literal),*) => {
            match nx {
                $($n => Ok(Box::new(Engine::<$n, 0>)),)*
                _ => Err(format!(
                    "{nx} states: models from Python have 1 to {MAX_STATES} states (one compiled \
                     implementation per size)"
                )),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)
}

/// `x⁺ = A x + drive`.
#[derive(Debug, Clone, Copy)]
struct Drive<const NX: usize> {
    a: SMatrix<f64, NX, NX>,
}

impl<const NX: usize> DiscretePlant<NX, NX> for Drive<NX> {
    fn states(&self) -> [Signal; NX] {
        [Signal::new("x", ""); NX]
    }
    fn inputs(&self) -> [Signal; NX] {
        [Signal::new("drive", ""); NX]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NX>,
        _p: &SVector<D, 0>,
        _t: f64,
        _dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            let mut v = u[i];
            for j in 0..NX {
                v += x[j] * self.a[(i, j)];
            }
            v
        }))
    }
}

/// `y = H x` at compile-time sizes.
#[derive(Debug, Clone, Copy)]
struct FixedSensor<const NX: usize, const NY: usize> {
    h: SMatrix<f64, NY, NX>,
}

impl<const NX: usize, const NY: usize> Measurement<NX, NX, 0, NY> for FixedSensor<NX, NY> {
    fn outputs(&self) -> [Signal; NY] {
        [Signal::new("y", ""); NY]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NX>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, NY>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            let mut v = D::from(0.0);
            for j in 0..NX {
                v += x[j] * self.h[(i, j)];
            }
            v
        }))
    }
}

/// `y = H x` at run-time output size.
#[derive(Debug, Clone)]
struct LinearSensor {
    h: DMatrix<f64>,
}

impl<const NX: usize> ObservationModel<NX, NX, 0> for LinearSensor {
    fn name(&self) -> &str {
        SENSOR
    }
    fn outputs(&self) -> Vec<Signal> {
        vec![Signal::new("y", ""); self.h.nrows()]
    }
    fn dimension(&self) -> usize {
        self.h.nrows()
    }
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        _u: &SVector<f64, NX>,
        _p: &SVector<f64, 0>,
        _t: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok(&self.h * x)
    }
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        _u: &SVector<f64, NX>,
        _p: &SVector<f64, 0>,
        _t: f64,
    ) -> Result<ObservationLinearization, ModelError> {
        Ok(ObservationLinearization {
            y: &self.h * x,
            h: self.h.clone(),
            hp: DMatrix::zeros(self.h.nrows(), 0),
        })
    }
}

/// `NY = 0`: the sensor is sized at run time.
struct Engine<const NX: usize, const NY: usize>;

type Model<const NX: usize> = StateSpaceModel<Drive<NX>, NX, NX, 0>;

impl<const NX: usize, const NY: usize> Engine<NX, NY> {
    fn model(p: &LinearProblem) -> Result<Model<NX>, EstimationError> {
        let model = StateSpaceModel::new(
            Drive {
                a: SMatrix::from_iterator(p.a.iter().copied()),
            },
            SVector::zeros(),
            ProcessNoise::PerStep(SMatrix::from_iterator(p.q.iter().copied())),
        )?;
        if NY == 0 {
            model.with_sensor(LinearSensor { h: p.h.clone() }, p.r.clone())
        } else {
            let h = FixedSensor::<NX, NY> {
                h: SMatrix::from_iterator(p.h.iter().copied()),
            };
            model.with_sensor(SensorModel::<_, NY>::new(SENSOR, h), p.r.clone())
        }
    }

    /// A unit-spaced schedule (every step a grid point, a missing observation's too) and the
    /// log of the observed steps.
    fn data(p: &LinearProblem) -> Result<(InputSchedule<NX>, MeasurementLog), EstimationError> {
        let mut schedule = InputSchedule::new();
        for (k, u) in p.drive.iter().enumerate() {
            schedule.push(k as f64, SVector::from_iterator(u.iter().copied()))?;
        }
        Ok((
            schedule,
            observation_log(p.h.nrows(), &p.observations, 1.0)?,
        ))
    }

    fn run(p: &LinearProblem, smooth: bool) -> Result<Moments, EstimationError> {
        let model = Self::model(p)?;
        let (schedule, log) = Self::data(p)?;
        // every step has a schedule entry, so the grid is the steps 0 … T−1
        let prior = prior(&p.m0, &p.p0)?;
        let ekf = crate::callables::Method::Ekf;
        moments(
            &model,
            &prior,
            (&schedule, &log),
            ekf,
            smooth,
            p.drive.len(),
        )
    }
}

pub(crate) fn flat_means<const NX: usize>(v: impl Iterator<Item = SVector<f64, NX>>) -> Vec<f64> {
    v.flat_map(|m| m.iter().copied().collect::<Vec<_>>())
        .collect()
}

/// Row-major `nx × nx` blocks (nalgebra stores columns: transpose each).
pub(crate) fn flat_covs<const NX: usize>(
    v: impl Iterator<Item = SMatrix<f64, NX, NX>>,
) -> Vec<f64> {
    v.flat_map(|m| m.transpose().iter().copied().collect::<Vec<_>>())
        .collect()
}

impl<const NX: usize, const NY: usize> LinearEngine for Engine<NX, NY> {
    fn filter(&self, p: &LinearProblem) -> Result<Moments, EstimationError> {
        Self::run(p, false)
    }

    fn smooth(&self, p: &LinearProblem) -> Result<Moments, EstimationError> {
        Self::run(p, true)
    }

    fn em(
        &self,
        p: &LinearProblem,
        vars: EmVariables,
        iterations: usize,
    ) -> Result<Fit, EstimationError> {
        let model = Self::model(p)?;
        let (schedule, log) = Self::data(p)?;
        let mut settings = EmSettings::pykalman(iterations, vars);
        settings.ekf = to_last_step(settings.ekf, &schedule);
        let prior = prior(&p.m0, &p.p0)?;
        let fit = identify_augmented::<_, NX, NX, 0, NX>(
            &model,
            &prior,
            &SMatrix::zeros(),
            0.0,
            &schedule,
            &log,
            &settings,
        )?;
        Ok(Fit::from_em(&fit, &p.r, &p.m0, vars))
    }
}

/// The filter (EKF or UKF) of `model` over the data from `t = 0`, or with `smooth` its RTS
/// smoother, as flat moments; the data must give `steps` grid points.
///
/// # Errors
/// As the core's filter and smoother, and a grid of another length.
pub(crate) fn moments<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    (schedule, log): (&InputSchedule<NU>, &MeasurementLog),
    method: crate::callables::Method,
    smooth: bool,
    steps: usize,
) -> Result<Moments, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let settings = to_last_step(EkfSettings::default(), schedule);
    let pass = match method {
        crate::callables::Method::Ekf => {
            steer_observers::filter(model, prior, 0.0, schedule, log, &settings)?
        }
        crate::callables::Method::Ukf(rule) => {
            steer_observers::filter_unscented(model, prior, 0.0, schedule, log, &settings, rule)?
        }
    };
    let pass = one_point_per_step(pass, steps)?;
    if smooth {
        let s = steer_observers::smooth(&pass)?;
        let lag =
            std::iter::once(SMatrix::<f64, NX, NX>::zeros()).chain(s.cross_covs.iter().copied());
        return Ok(Moments {
            means: flat_means(s.means.iter().copied()),
            covs: flat_covs(s.covs.iter().copied()),
            lag_one: flat_covs(lag),
            log_likelihood: s.log_likelihood,
        });
    }
    Ok(Moments {
        means: flat_means(pass.steps.iter().map(|s| s.filtered_mean)),
        covs: flat_covs(pass.steps.iter().map(|s| s.filtered_cov)),
        lag_one: Vec::new(),
        log_likelihood: pass.log_likelihood,
    })
}
