//! The [`Filter`] trait: what every online Gaussian filter offers (the EKF, the UKF and the
//! square-root EKF), and the records a prediction and a correction return.

use nalgebra::{SMatrix, SVector};
use serde::Serialize;
use steer_framework::Gaussian;

use crate::inference::InferenceError;
use crate::{EstimationError, SensorSpec, StateSpaceModel};

/// An online Gaussian filter over a [`StateSpaceModel`]: predict over any interval, correct with
/// any sensor as its readings arrive. The batch passes ([`crate::filter`],
/// [`crate::filter_unscented`], [`crate::filter_square_root`]) are loops over these.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, Rk4};
/// use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel, Ukf};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// fn step(f: &mut impl Filter<6, 4>) -> Result<f64, steer_observers::EstimationError> {
///     let u = SVector::from([1e-3, 0.0, 0.0, 0.0]);
///     f.predict(&u, 1.0)?;
///     let rec = f.correct(0, &[0.0, 0.0, 1e-3], &u)?;
///     assert!(rec.accepted && rec.nis < 1e-6);
///     Ok(f.belief().mean[2])
/// }
/// let z_ekf = step(&mut Ekf::new(&model, prior, 0.0, EkfSettings::default())?)?;
/// let z_ukf = step(&mut Ukf::new(&model, prior, 0.0, EkfSettings::default())?)?;
/// assert!((z_ekf - 1e-3).abs() < 1e-9 && (z_ukf - 1e-3).abs() < 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub trait Filter<const NX: usize, const NU: usize> {
    /// The current belief.
    fn belief(&self) -> Gaussian<NX>;
    /// The current time, s.
    fn time(&self) -> f64;
    /// Predicts `dt` seconds ahead under input `u` (subdivided to the settings' `max_step`).
    ///
    /// # Errors
    /// A non-positive `dt`, model failures, non-finite values, or a predicted covariance that
    /// lost its definiteness.
    fn predict(&mut self, u: &SVector<f64, NU>, dt: f64)
    -> Result<Prediction<NX>, EstimationError>;
    /// Corrects with one reading `y` of sensor `sensor` (its index in the model) at the current
    /// time.
    ///
    /// # Errors
    /// An unknown sensor, a reading of the wrong size or not finite, model failures, an
    /// innovation covariance that is not positive definite, or an updated covariance that lost
    /// its definiteness.
    fn correct(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
    ) -> Result<UpdateRecord, EstimationError>;
}

/// What a prediction over one interval produced.
///
/// # Example
/// The EKF's prediction carries its transition Jacobian `F` and `Cov(x_before, x_after) = P Fᵀ`:
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, Rk4};
/// use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default())?;
/// let p = ekf.predict(&SVector::from([1e-3, 0.0, 0.0, 0.0]), 1.0)?;
/// assert!((p.jacobian[(2, 2)] - 1.0).abs() < 1e-12); // depth carries over
/// assert!((p.cross - prior.cov * p.jacobian.transpose()).amax() < 1e-18);
/// # Ok::<(), steer_observers::EstimationError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction<const NX: usize> {
    /// The Jacobian of the interval's transition (EKF), or its statistical linearization
    /// `Cᵀ P⁻¹` (UKF).
    pub jacobian: SMatrix<f64, NX, NX>,
    /// `Cov(x_before, x_after | data so far)`: what the smoother gain needs.
    pub cross: SMatrix<f64, NX, NX>,
}

/// One sensor correction.
///
/// # Example
/// A reading 0.5 mm deeper than predicted, then one a metre off that the NIS gate rejects:
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, Rk4};
/// use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let u = SVector::from([1e-3, 0.0, 0.0, 0.0]);
/// let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default().with_nis_gate(16.0)?)?;
/// ekf.predict(&u, 1.0)?;
/// let rec = ekf.correct(0, &[0.0, 0.0, 1.5e-3], &u)?;
/// assert_eq!(rec.sensor, 0);
/// assert!(rec.accepted && (rec.innovation[2] - 5e-4).abs() < 1e-12);
/// let before = ekf.belief().mean;
/// let far = ekf.correct(0, &[1.0, 0.0, 1.5e-3], &u)?;
/// assert!(!far.accepted && far.nis > 16.0 && ekf.belief().mean == before);
/// # Ok::<(), steer_observers::EstimationError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UpdateRecord {
    /// Sensor index in the model.
    pub sensor: usize,
    /// Innovation `y − ŷ`.
    pub innovation: crate::Innovation,
    /// Normalized innovation squared `νᵀ S⁻¹ ν`.
    pub nis: f64,
    /// Gaussian log-likelihood of the innovation, `−½(νᵀS⁻¹ν + ln det S + m ln 2π)`.
    pub log_likelihood: f64,
    /// False when the NIS gate rejected it (the state was not changed).
    pub accepted: bool,
}

/// The context of a core failure.
pub(crate) fn core_error(
    sensor: Option<&str>,
    step: usize,
    t: f64,
) -> impl Fn(InferenceError) -> EstimationError + '_ {
    move |source| EstimationError::Inference {
        source,
        sensor: sensor.map(str::to_string),
        step,
        t,
    }
}

/// The context of a failed sensor correction.
pub(crate) fn correction_error(
    sensor: &str,
    step: usize,
    t: f64,
) -> impl Fn(crate::CorrectionError) -> EstimationError + '_ {
    move |e| match e {
        crate::CorrectionError::Model(source) => EstimationError::Model { step, t, source },
        crate::CorrectionError::Inference(source) => EstimationError::Inference {
            source,
            sensor: Some(sensor.to_string()),
            step,
            t,
        },
    }
}

/// The update record of a sensor correction.
pub(crate) fn record_of(sensor: usize, c: crate::SensorCorrection) -> UpdateRecord {
    UpdateRecord {
        sensor,
        innovation: c.innovation,
        nis: c.nis,
        log_likelihood: c.log_likelihood,
        accepted: c.accepted,
    }
}

/// What the three filters ([`crate::Ekf`], [`crate::Ukf`], [`crate::SquareRootEkf`]) carry
/// between steps apart from their spread (a covariance, or its square-root factor): the model,
/// the mean, the time and step reached, and the settings. Built once, by [`FilterState::start`],
/// which checks the start the same way for all three.
#[derive(Debug)]
pub(crate) struct FilterState<'m, F, const NX: usize, const NU: usize, const NP: usize> {
    pub(crate) model: &'m StateSpaceModel<F, NX, NU, NP>,
    pub(crate) mean: SVector<f64, NX>,
    pub(crate) t: f64,
    pub(crate) step: usize,
    pub(crate) settings: crate::EkfSettings,
}

// by hand: a derived Clone would ask for `F: Clone`, and only the reference is copied
impl<F, const NX: usize, const NU: usize, const NP: usize> Clone
    for FilterState<'_, F, NX, NU, NP>
{
    fn clone(&self) -> Self {
        Self {
            model: self.model,
            mean: self.mean,
            t: self.t,
            step: self.step,
            settings: self.settings,
        }
    }
}

impl<'m, F, const NX: usize, const NU: usize, const NP: usize> FilterState<'m, F, NX, NU, NP> {
    /// The state at `t0` (step 0) from `prior`'s mean, after [`check_start`].
    pub(crate) fn start(
        model: &'m StateSpaceModel<F, NX, NU, NP>,
        prior: &Gaussian<NX>,
        t0: f64,
        settings: crate::EkfSettings,
    ) -> Result<Self, EstimationError> {
        check_start(prior, t0, &settings)?;
        Ok(Self {
            model,
            mean: prior.mean,
            t: t0,
            step: 0,
            settings,
        })
    }
}

/// Checks what a filter starts from: its settings, a finite start time, a finite positive
/// semidefinite prior.
pub(crate) fn check_start<const NX: usize>(
    prior: &Gaussian<NX>,
    t0: f64,
    settings: &crate::EkfSettings,
) -> Result<(), EstimationError> {
    settings.validate()?;
    if !t0.is_finite() {
        return Err(EstimationError::Settings {
            name: "t0",
            why: format!("the start time must be finite, got {t0}"),
        });
    }
    check_prior(prior, t0)
}

/// A prior's mean is finite and its covariance finite and positive semidefinite (the core's
/// [`crate::inference::Belief::new`] checks).
pub(crate) fn check_prior<const NX: usize>(
    prior: &Gaussian<NX>,
    t0: f64,
) -> Result<(), EstimationError> {
    crate::inference::Belief::from_gaussian_checked(prior)
        .map(|_| ())
        .map_err(core_error(None, 0, t0))
}

/// The context of a model failure.
pub(crate) fn model_error(
    step: usize,
    t: f64,
) -> impl Fn(steer_framework::ModelError) -> EstimationError {
    move |source| EstimationError::Model { step, t, source }
}

/// A prediction of `dt` seconds in pieces of at most `max_step` ([`crate::substeps`]): the
/// pieces' Jacobians compose, and over several pieces `Cov(x_start, x_end)` is `P_start Jᵀ`.
pub(crate) fn predict_in_pieces<const NX: usize>(
    settings: &crate::EkfSettings,
    dt: f64,
    start_cov: SMatrix<f64, NX, NX>,
    mut piece: impl FnMut(f64) -> Result<Prediction<NX>, EstimationError>,
) -> Result<Prediction<NX>, EstimationError> {
    check_interval(dt)?;
    let pieces = settings.max_step.map_or(1, |h| crate::substeps(dt, h));
    let h = dt / pieces as f64;
    let mut jacobian = SMatrix::<f64, NX, NX>::identity();
    let mut cross = SMatrix::<f64, NX, NX>::zeros();
    for _ in 0..pieces {
        let p = piece(h)?;
        jacobian = p.jacobian * jacobian;
        cross = p.cross;
    }
    if pieces > 1 {
        cross = start_cov * jacobian.transpose();
    }
    Ok(Prediction { jacobian, cross })
}

/// One reading of sensor `sensor` applied to `belief` by the sensor's own correction.
pub(crate) fn correct_sensor<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    sensor: usize,
    y: &[f64],
    u: &SVector<f64, NU>,
    (step, t): (usize, f64),
    gate: Option<f64>,
    belief: crate::BeliefMut<'_, NX>,
    (how, memo): (
        crate::SensorLinearization<'_, NX>,
        Option<&mut crate::inference::CorrectionMemo>,
    ),
) -> Result<UpdateRecord, EstimationError> {
    let spec = sensor_for(model, sensor, y)?;
    let reading = crate::Reading {
        y,
        noise: &spec.noise,
        u,
        p: &model.params,
        t,
        gate,
    };
    let c = match memo {
        Some(memo) => spec.model.correct_reusing(belief, &reading, how, memo),
        None => spec.model.correct(belief, &reading, how),
    }
    .map_err(correction_error(spec.model.name(), step, t))?;
    Ok(record_of(sensor, c))
}

/// Checks a prediction interval.
pub(crate) fn check_interval(dt: f64) -> Result<(), EstimationError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(EstimationError::Settings {
            name: "dt",
            why: format!("prediction interval must be finite and > 0, got {dt}"),
        })
    }
}

/// The sensor of a reading, with the reading's size and values checked.
pub(crate) fn sensor_for<'m, F, const NX: usize, const NU: usize, const NP: usize>(
    model: &'m StateSpaceModel<F, NX, NU, NP>,
    sensor: usize,
    y: &[f64],
) -> Result<&'m SensorSpec<NX, NU, NP>, EstimationError> {
    let spec = model
        .sensors
        .get(sensor)
        .ok_or_else(|| EstimationError::Settings {
            name: "sensor",
            why: format!(
                "index {sensor} out of range ({} sensors)",
                model.sensors.len()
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
    Ok(spec)
}
