//! The extended Kalman filter: prediction through the discrete model with its AD Jacobian,
//! sequential Joseph-form updates from any number of sensors at their own times, NIS gating, and
//! the forward pass over a [`TimeGrid`].

use nalgebra::{DMatrix, DVector, Dyn, OMatrix, SMatrix, SVector};
use serde::Serialize;
use steer_framework::gaussian::make_symmetric_psd;
use steer_framework::{
    DiscretePlant, Gaussian, InputSchedule, MeasurementLog, ModelError, linearize_state,
};

use crate::{EstimationError, SensorSpec, StateSpaceModel, TimeGrid};

/// Settings of the EKF.
///
/// # Example
/// ```
/// use steer_observers::EkfSettings;
/// let s = EkfSettings::default().with_nis_gate(16.0)?.with_max_step(0.1)?;
/// assert_eq!(s.nis_gate, Some(16.0));
/// assert!(EkfSettings::default().with_nis_gate(-1.0).is_err());
/// # Ok::<(), steer_observers::EstimationError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EkfSettings {
    /// Reject an update whose normalized innovation squared exceeds this (default: no gating).
    pub nis_gate: Option<f64>,
    /// Largest model step, s; longer intervals between grid points are subdivided (default none).
    pub max_step: Option<f64>,
}

impl EkfSettings {
    /// Enables NIS gating at `threshold` (e.g. the 99.9 % χ² quantile of the sensor's size).
    ///
    /// # Errors
    /// When `threshold` is not finite and positive.
    ///
    /// # Example
    /// See [`EkfSettings`].
    pub fn with_nis_gate(mut self, threshold: f64) -> Result<Self, EstimationError> {
        if !(threshold.is_finite() && threshold > 0.0) {
            return Err(EstimationError::Settings {
                name: "nis_gate",
                why: format!("must be finite and > 0, got {threshold}"),
            });
        }
        self.nis_gate = Some(threshold);
        Ok(self)
    }

    /// Subdivides prediction intervals longer than `h` seconds.
    ///
    /// # Errors
    /// When `h` is not finite and positive.
    ///
    /// # Example
    /// See [`EkfSettings`].
    pub fn with_max_step(mut self, h: f64) -> Result<Self, EstimationError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(EstimationError::Settings {
                name: "max_step",
                why: format!("must be finite and > 0, got {h}"),
            });
        }
        self.max_step = Some(h);
        Ok(self)
    }
}

/// One sensor update.
///
/// # Example
/// See [`Ekf`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UpdateRecord {
    /// Sensor index in the model.
    pub sensor: usize,
    /// Innovation `y − h(x̂⁻)`.
    pub innovation: Vec<f64>,
    /// Normalized innovation squared `νᵀ S⁻¹ ν`.
    pub nis: f64,
    /// Gaussian log-likelihood of the innovation, `−½(νᵀS⁻¹ν + ln det S + m ln 2π)`.
    pub log_likelihood: f64,
    /// False when the NIS gate rejected it (the state was not changed).
    pub accepted: bool,
}

/// A covariance repair made during a pass (never silent).
///
/// # Example
/// ```
/// use steer_observers::RepairRecord;
/// let r = RepairRecord { step: 3, t: 0.5, clipped_eigenvalues: 1, min_eigenvalue: -1e-18 };
/// assert_eq!(r.step, 3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RepairRecord {
    /// Grid index.
    pub step: usize,
    /// Time, s.
    pub t: f64,
    /// Eigenvalues raised to zero.
    pub clipped_eigenvalues: usize,
    /// The smallest eigenvalue before the repair.
    pub min_eigenvalue: f64,
}

/// The filter's state at one grid point.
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
    /// Jacobian `A(n−1)` of the step into this point (identity at `n = 0`).
    pub jacobian_in: SMatrix<f64, NX, NX>,
    /// The updates applied here.
    pub updates: Vec<UpdateRecord>,
}

/// A forward pass over a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterPass<const NX: usize> {
    /// One entry per grid point.
    pub steps: Vec<FilterStep<NX>>,
    /// Sum of the accepted updates' log-likelihoods.
    pub log_likelihood: f64,
    /// Updates rejected by the NIS gate.
    pub rejected: usize,
    /// Covariance repairs.
    pub repairs: Vec<RepairRecord>,
}

/// How the transition and the sensors are linearized in a pass.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Linearization<'a, const NX: usize> {
    /// At the current estimate (the EKF).
    AtEstimate,
    /// About a nominal trajectory (Gauss–Newton iterated smoothing), with an optional
    /// Levenberg–Marquardt pseudo-measurement `x = x̄` of covariance `diag(scale)/λ`.
    About {
        nominal: &'a [SVector<f64, NX>],
        damping: Option<(f64, &'a SVector<f64, NX>)>,
    },
}

fn model_error(step: usize, t: f64) -> impl Fn(ModelError) -> EstimationError {
    move |source| EstimationError::Model { step, t, source }
}

/// Mean, covariance and Jacobian after one prediction.
pub(crate) struct Propagated<const NX: usize> {
    pub mean: SVector<f64, NX>,
    pub cov: SMatrix<f64, NX, NX>,
    pub jacobian: SMatrix<f64, NX, NX>,
}

/// Propagates mean and covariance over one interval.
pub(crate) fn predict_step<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    mean: &SVector<f64, NX>,
    cov: &SMatrix<f64, NX, NX>,
    u: &SVector<f64, NU>,
    t: f64,
    dt: f64,
    nominal: Option<&SVector<f64, NX>>,
    step: usize,
) -> Result<Propagated<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let at = nominal.unwrap_or(mean);
    let lin = linearize_state(&model.transition, at, u, &model.params, t, dt)
        .map_err(model_error(step, t))?;
    let next = match nominal {
        Some(xbar) => lin.next + lin.a * (mean - xbar),
        None => lin.next,
    };
    let p = lin.a * cov * lin.a.transpose() + model.process_noise.discrete(dt);
    Ok(Propagated {
        mean: next,
        cov: (p + p.transpose()) * 0.5,
        jacobian: lin.a,
    })
}

/// Applies one measurement (Joseph form). Returns the record; on rejection the belief is unchanged.
#[expect(
    clippy::too_many_arguments,
    reason = "sensor, belief, measurement, input, parameters, nominal, gate, step"
)]
pub(crate) fn update_step<const NX: usize, const NU: usize, const NP: usize>(
    sensor: &SensorSpec<NX, NU, NP>,
    sensor_index: usize,
    mean: &mut SVector<f64, NX>,
    cov: &mut SMatrix<f64, NX, NX>,
    y: &[f64],
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    nominal: Option<&SVector<f64, NX>>,
    gate: Option<f64>,
    step: usize,
) -> Result<UpdateRecord, EstimationError> {
    let at = nominal.unwrap_or(mean);
    let lin = sensor
        .model
        .linearize(at, u, p, t)
        .map_err(model_error(step, t))?;
    let ny = y.len();
    let h = OMatrix::<f64, Dyn, nalgebra::Const<NX>>::from_column_slice_generic(
        Dyn(ny),
        nalgebra::Const::<NX>,
        lin.h.as_slice(),
    );
    let mut predicted = lin.y;
    if let Some(xbar) = nominal {
        predicted += &h * (*mean - xbar);
    }
    let innovation = DVector::from_column_slice(y) - predicted;
    apply_update(
        &h,
        &sensor.noise,
        &innovation,
        mean,
        cov,
        sensor.model.name(),
        sensor_index,
        gate,
        step,
        t,
    )
}

#[expect(
    clippy::too_many_arguments,
    reason = "the Kalman update's operands plus context"
)]
fn apply_update<const NX: usize>(
    h: &OMatrix<f64, Dyn, nalgebra::Const<NX>>,
    r: &DMatrix<f64>,
    innovation: &DVector<f64>,
    mean: &mut SVector<f64, NX>,
    cov: &mut SMatrix<f64, NX, NX>,
    name: &str,
    sensor_index: usize,
    gate: Option<f64>,
    step: usize,
    t: f64,
) -> Result<UpdateRecord, EstimationError> {
    let pht = *cov * h.transpose();
    let s = h * &pht + r;
    let s = (&s + s.transpose()) * 0.5;
    let chol = s
        .cholesky()
        .ok_or_else(|| EstimationError::NotPositiveDefinite {
            which: "innovation covariance",
            sensor: name.to_string(),
            step,
            t,
        })?;
    let white = chol
        .l()
        .solve_lower_triangular(innovation)
        .unwrap_or_else(|| innovation.clone());
    let nis = white.dot(&white);
    let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
    let m = innovation.len() as f64;
    let log_likelihood = -0.5 * (nis + log_det + m * (2.0 * std::f64::consts::PI).ln());
    if !nis.is_finite() {
        return Err(EstimationError::NonFinite {
            what: "innovation",
            step,
            t,
        });
    }
    let accepted = gate.is_none_or(|g| nis <= g);
    if accepted {
        // K = P Hᵀ S⁻¹  ⇔  Kᵀ = S⁻¹ (P Hᵀ)ᵀ
        let gain = chol.solve(&pht.transpose()).transpose();
        *mean += &gain * innovation;
        let i_kh = SMatrix::<f64, NX, NX>::identity() - &gain * h;
        let joseph = i_kh * *cov * i_kh.transpose() + &gain * r * gain.transpose();
        *cov = (joseph + joseph.transpose()) * 0.5;
    }
    Ok(UpdateRecord {
        sensor: sensor_index,
        innovation: innovation.as_slice().to_vec(),
        nis,
        log_likelihood,
        accepted,
    })
}

/// Checks the diagonal of a covariance and repairs it (symmetric PSD) when it has gone negative.
fn guard_covariance<const NX: usize>(
    cov: &mut SMatrix<f64, NX, NX>,
    step: usize,
    t: f64,
    repairs: &mut Vec<RepairRecord>,
) -> Result<(), EstimationError> {
    if cov.iter().any(|v| !v.is_finite()) {
        return Err(EstimationError::NonFinite {
            what: "covariance",
            step,
            t,
        });
    }
    if cov.diagonal().iter().any(|&d| d < 0.0) {
        let repair =
            make_symmetric_psd(cov, 0.0).map_err(|source| EstimationError::Covariance {
                what: "state covariance",
                source,
            })?;
        repairs.push(RepairRecord {
            step,
            t,
            clipped_eigenvalues: repair.clipped,
            min_eigenvalue: repair.min_eigenvalue,
        });
    }
    Ok(())
}

/// Runs the forward pass of the EKF over `grid`.
///
/// # Errors
/// Model failures, non-finite values, and innovation covariances that are not positive
/// definite, each with the step and time.
///
/// # Example
/// See [`crate::filter`].
pub(crate) fn forward_pass<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    grid: &TimeGrid,
    settings: &EkfSettings,
    how: Linearization<'_, NX>,
) -> Result<FilterPass<NX>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let mut steps: Vec<FilterStep<NX>> = Vec::with_capacity(grid.times.len());
    let mut repairs = Vec::new();
    let (mut log_likelihood, mut rejected) = (0.0, 0);
    let (mut mean, mut cov) = (prior.mean, prior.cov);
    let mut jacobian_in = SMatrix::<f64, NX, NX>::identity();
    for (n, &t) in grid.times.iter().enumerate() {
        let u = inputs.at(t)?;
        let nominal = match how {
            Linearization::AtEstimate => None,
            Linearization::About { nominal, .. } => {
                Some(nominal.get(n).ok_or_else(|| EstimationError::Settings {
                    name: "nominal trajectory",
                    why: format!(
                        "has {} points, the grid {}",
                        nominal.len(),
                        grid.times.len()
                    ),
                })?)
            }
        };
        if n > 0 {
            let t_prev = grid.times[n - 1];
            let u_prev = inputs.at(t_prev)?;
            let nominal_prev = match how {
                Linearization::AtEstimate => None,
                Linearization::About { nominal, .. } => nominal.get(n - 1),
            };
            let next = predict_step(
                model,
                &mean,
                &cov,
                &u_prev,
                t_prev,
                t - t_prev,
                nominal_prev,
                n,
            )?;
            mean = next.mean;
            cov = next.cov;
            jacobian_in = next.jacobian;
            guard_covariance(&mut cov, n, t, &mut repairs)?;
        }
        let (predicted_mean, predicted_cov) = (mean, cov);
        let mut updates = Vec::with_capacity(grid.updates[n].len());
        for &(j, k) in &grid.updates[n] {
            let record = &log.records[k];
            let rec = update_step(
                &model.sensors[j],
                j,
                &mut mean,
                &mut cov,
                &record.value,
                &u,
                &model.params,
                t,
                nominal,
                settings.nis_gate,
                n,
            )?;
            if rec.accepted {
                log_likelihood += rec.log_likelihood;
            } else {
                rejected += 1;
            }
            updates.push(rec);
            guard_covariance(&mut cov, n, t, &mut repairs)?;
        }
        if let (
            Linearization::About {
                damping: Some((lambda, scale)),
                ..
            },
            Some(xbar),
        ) = (how, nominal)
        {
            // Levenberg–Marquardt: pseudo-measurement x = x̄ with covariance diag(scale)/λ
            let h = OMatrix::<f64, Dyn, nalgebra::Const<NX>>::identity_generic(
                Dyn(NX),
                nalgebra::Const::<NX>,
            );
            let r = DMatrix::<f64>::from_diagonal(&DVector::from_column_slice(scale.as_slice()))
                / lambda;
            let innovation = DVector::from_column_slice((xbar - mean).as_slice());
            apply_update(
                &h,
                &r,
                &innovation,
                &mut mean,
                &mut cov,
                "damping",
                usize::MAX,
                None,
                n,
                t,
            )?;
        }
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::NonFinite {
                what: "state estimate",
                step: n,
                t,
            });
        }
        steps.push(FilterStep {
            t,
            predicted_mean,
            predicted_cov,
            filtered_mean: mean,
            filtered_cov: cov,
            jacobian_in,
            updates,
        });
    }
    Ok(FilterPass {
        steps,
        log_likelihood,
        rejected,
        repairs,
    })
}

/// Runs the EKF over recorded data: builds the grid (start, every measurement and input switch,
/// subdivided to `settings.max_step`) and filters forward from `prior` at `t0`.
///
/// # Errors
/// As [`TimeGrid::build`], plus model failures and non-positive-definite innovation covariances
/// with the step, time and sensor.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurements::{MeasurementLog, SensorChannel};
/// use steer_observers::{filter, EkfSettings, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{MagneticNeedle, PositionCameraXY};
/// let model = StateSpaceModel::new(Discretized::new(MagneticNeedle::default(), Rk4), SVector::from([10.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-8))?
///     .with_sensor(SensorModel::<_, 2>::new("camera", PositionCameraXY), DMatrix::identity(2, 2) * 2.5e-9)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([0.002, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")])]);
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
    let grid = TimeGrid::build(model, inputs, log, t0, settings.max_step, None)?;
    forward_pass(
        model,
        prior,
        inputs,
        log,
        &grid,
        settings,
        Linearization::AtEstimate,
    )
}

/// An online EKF: predict over any interval, update with any sensor as readings arrive.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, Rk4};
/// use steer_observers::{Ekf, EkfSettings, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default());
/// ekf.predict(&SVector::from([1e-3, 0.0, 0.0, 0.0]), 1.0)?;
/// let rec = ekf.update(0, &[0.0, 0.0, 1e-3], &SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// assert!(rec.accepted && rec.nis < 1e-9);
/// assert!((ekf.belief().mean[2] - 1e-3).abs() < 1e-12);
/// # Ok::<(), steer_observers::EstimationError>(())
/// ```
#[derive(Debug)]
pub struct Ekf<'m, F, const NX: usize, const NU: usize, const NP: usize> {
    model: &'m StateSpaceModel<F, NX, NU, NP>,
    belief: Gaussian<NX>,
    t: f64,
    step: usize,
    settings: EkfSettings,
    repairs: Vec<RepairRecord>,
}

impl<'m, F, const NX: usize, const NU: usize, const NP: usize> Ekf<'m, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// A filter starting from `prior` at time `t0`.
    ///
    /// # Example
    /// See [`Ekf`].
    pub fn new(
        model: &'m StateSpaceModel<F, NX, NU, NP>,
        prior: Gaussian<NX>,
        t0: f64,
        settings: EkfSettings,
    ) -> Self {
        Self {
            model,
            belief: prior,
            t: t0,
            step: 0,
            settings,
            repairs: Vec::new(),
        }
    }

    /// The current belief.
    ///
    /// # Example
    /// See [`Ekf`].
    pub fn belief(&self) -> &Gaussian<NX> {
        &self.belief
    }

    /// The current time, s.
    ///
    /// # Example
    /// See [`Ekf`].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Covariance repairs so far.
    ///
    /// # Example
    /// See [`Ekf`].
    pub fn repairs(&self) -> &[RepairRecord] {
        &self.repairs
    }

    /// Predicts `dt` seconds ahead with input `u` (subdivided to `max_step`); returns the Jacobian
    /// of the whole interval.
    ///
    /// # Errors
    /// Model failures and non-finite values.
    pub fn predict(
        &mut self,
        u: &SVector<f64, NU>,
        dt: f64,
    ) -> Result<SMatrix<f64, NX, NX>, EstimationError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(EstimationError::Settings {
                name: "dt",
                why: format!("prediction interval must be finite and > 0, got {dt}"),
            });
        }
        let pieces = self
            .settings
            .max_step
            .map_or(1, |h| (dt / h).ceil().max(1.0) as usize);
        let h = dt / pieces as f64;
        let mut total = SMatrix::<f64, NX, NX>::identity();
        for _ in 0..pieces {
            self.step += 1;
            let next = predict_step(
                self.model,
                &self.belief.mean,
                &self.belief.cov,
                u,
                self.t,
                h,
                None,
                self.step,
            )?;
            self.belief.mean = next.mean;
            self.belief.cov = next.cov;
            self.t += h;
            guard_covariance(&mut self.belief.cov, self.step, self.t, &mut self.repairs)?;
            total = next.jacobian * total;
        }
        Ok(total)
    }

    /// Updates with one reading `y` of sensor `sensor` (index in the model) at the current time.
    ///
    /// # Errors
    /// Unknown sensor, wrong size, non-finite reading, model failures, or an innovation
    /// covariance that is not positive definite.
    pub fn update(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
    ) -> Result<UpdateRecord, EstimationError> {
        let spec = self
            .model
            .sensors
            .get(sensor)
            .ok_or_else(|| EstimationError::Settings {
                name: "sensor",
                why: format!(
                    "index {sensor} out of range ({} sensors)",
                    self.model.sensors.len()
                ),
            })?;
        if y.len() != spec.model.dimension() || y.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::Settings {
                name: "measurement",
                why: format!(
                    "sensor `{}` expects {} finite values, got {y:?}",
                    spec.model.name(),
                    spec.model.dimension()
                ),
            });
        }
        let rec = update_step(
            spec,
            sensor,
            &mut self.belief.mean,
            &mut self.belief.cov,
            y,
            u,
            &self.model.params,
            self.t,
            None,
            self.settings.nis_gate,
            self.step,
        )?;
        guard_covariance(&mut self.belief.cov, self.step, self.t, &mut self.repairs)?;
        Ok(rec)
    }
}
