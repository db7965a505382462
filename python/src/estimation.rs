//! What every model's estimation shares, whatever its front end (linear, callables, the
//! bundled needle or catheter): the filter to run, the prior at compile-time size, the
//! observations as the core's log, and the moments and EM fits in the layout Python receives.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{DiscretePlant, Gaussian, InputSchedule, Outcome, Signal};
use steer_observers::{EkfSettings, EmVariables, EstimationError, SigmaRule, StateSpaceModel};

/// Which filter runs the pass.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Method {
    Ekf,
    Ukf(SigmaRule),
}

/// The most states a model from Python may have (one compiled implementation per size).
pub(crate) const MAX_STATES: usize = 12;

/// The sensor's name in the core's model.
pub(crate) const SENSOR: &str = "y";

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

/// The filter (EKF or UKF) of `model` over the data from `t = 0`, or with `smooth` its RTS
/// smoother, as flat moments; the data must give `steps` grid points.
///
/// # Errors
/// As the core's filter and smoother, and a grid of another length.
pub(crate) fn moments<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    (schedule, log): (&InputSchedule<NU>, &MeasurementLog),
    method: Method,
    smooth: bool,
    steps: usize,
) -> Result<Moments, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let settings = to_last_step(EkfSettings::default(), schedule);
    let pass = match method {
        Method::Ekf => steer_observers::filter(model, prior, 0.0, schedule, log, &settings)?,
        Method::Ukf(rule) => {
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
