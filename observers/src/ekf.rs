//! The extended Kalman filter: prediction through the discrete model with its AD Jacobian and
//! Joseph-form corrections from any number of sensors at their own times, both by the
//! inference core ([`crate::inference`]).

use nalgebra::{Const, SMatrix, SVector};
use serde::Serialize;
use steer_framework::{DiscretePlant, Gaussian, linearize_state};

use crate::filter::{FilterState, core_error, correct_sensor, model_error, predict_in_pieces};
use crate::inference::{
    CorrectionMemo, Factor, MEMO_MIN_STATES, PredictedCovariance, PredictionMemo, correct,
    predict_covariance_and_cross, predict_covariance_and_cross_reusing,
};
use crate::{
    BeliefMut, EstimationError, Filter, Prediction, SensorLinearization, StateSpaceModel,
    UpdateRecord,
};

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
    /// Run at least until this time, s (default: the last measurement): the steps after the last
    /// measurement, and a run with no measurement at all, are predictions to it.
    pub until: Option<f64>,
}

impl EkfSettings {
    /// Enables NIS gating at `threshold` (e.g. the 99.9 % χ² quantile of the sensor's size).
    ///
    /// # Errors
    /// When `threshold` is not finite and positive.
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

    /// Runs the filter until at least `t` seconds, predicting through the steps after the last
    /// measurement (pykalman's missing observations at the end of a series).
    ///
    /// # Errors
    /// When `t` is not finite.
    ///
    /// # Example
    /// ```
    /// use steer_observers::EkfSettings;
    /// assert_eq!(EkfSettings::default().with_until(9.0)?.until, Some(9.0));
    /// assert!(EkfSettings::default().with_until(f64::NAN).is_err());
    /// # Ok::<(), steer_observers::EstimationError>(())
    /// ```
    pub fn with_until(mut self, t: f64) -> Result<Self, EstimationError> {
        if !t.is_finite() {
            return Err(EstimationError::Settings {
                name: "until",
                why: format!("must be finite, got {t}"),
            });
        }
        self.until = Some(t);
        Ok(self)
    }

    /// Checks the settings (for values set on the public fields directly); every filter calls
    /// it when it is built, so a bad setting never surfaces mid-run.
    ///
    /// # Errors
    /// [`EstimationError::Settings`] naming the setting.
    ///
    /// # Example
    /// ```
    /// use steer_observers::EkfSettings;
    /// assert!(EkfSettings { max_step: Some(0.0), ..EkfSettings::default() }.validate().is_err());
    /// assert!(EkfSettings::default().validate().is_ok());
    /// ```
    pub fn validate(&self) -> Result<(), EstimationError> {
        let check = |name: &'static str, v: Option<f64>| match v {
            Some(v) if !(v.is_finite() && v > 0.0) => Err(EstimationError::Settings {
                name,
                why: format!("must be finite and > 0, got {v}"),
            }),
            _ => Ok(()),
        };
        check("nis_gate", self.nis_gate)?;
        check("max_step", self.max_step)?;
        match self.until {
            Some(t) if !t.is_finite() => Err(EstimationError::Settings {
                name: "until",
                why: format!("must be finite, got {t}"),
            }),
            _ => Ok(()),
        }
    }

    /// Subdivides prediction intervals longer than `h` seconds.
    ///
    /// # Errors
    /// When `h` is not finite and positive.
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

/// An online EKF: predict over any interval, correct with any sensor as readings arrive.
///
/// # Example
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
/// ekf.predict(&SVector::from([1e-3, 0.0, 0.0, 0.0]), 1.0)?;
/// let rec = ekf.correct(0, &[0.0, 0.0, 1e-3], &SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// assert!(rec.accepted && rec.nis < 1e-9);
/// assert!((ekf.belief().mean[2] - 1e-3).abs() < 1e-12);
/// # Ok::<(), steer_observers::EstimationError>(())
/// ```
#[derive(Debug)]
pub struct Ekf<'m, F, const NX: usize, const NU: usize, const NP: usize> {
    state: FilterState<'m, F, NX, NU, NP>,
    cov: SMatrix<f64, NX, NX>,
    memos: Memos,
}

/// The filter's last predictions and each sensor's last corrections, reused when their inputs
/// repeat to the bit (docs/design/inference-core.md, "Repeated updates").
#[derive(Debug, Default)]
pub(crate) struct Memos {
    pub(crate) prediction: PredictionMemo,
    /// One per sensor of the model.
    pub(crate) corrections: Vec<CorrectionMemo>,
}

impl Memos {
    /// Empty memos for a filter of `states` states and `sensors` sensors (none below
    /// [`MEMO_MIN_STATES`]).
    pub(crate) fn new(states: usize, sensors: usize) -> Self {
        let sensors = if states >= MEMO_MIN_STATES {
            sensors
        } else {
            0
        };
        Self {
            prediction: PredictionMemo::default(),
            corrections: vec![CorrectionMemo::default(); sensors],
        }
    }

    /// The reuses so far.
    pub(crate) fn reused(&self) -> ReusedUpdates {
        ReusedUpdates {
            predictions: self.prediction.reuses(),
            corrections: self.corrections.iter().map(CorrectionMemo::reuses).sum(),
        }
    }

    /// Sensor `sensor`'s memo (none below [`MEMO_MIN_STATES`] states).
    pub(crate) fn correction(&mut self, sensor: usize) -> Option<&mut CorrectionMemo> {
        self.corrections.get_mut(sensor)
    }
}

/// How many of an EKF's covariance updates were handed back from its memos because their inputs
/// repeated those of a stored update to the bit ([`Ekf::reused_updates`]).
///
/// # Example
/// ```
/// use steer_observers::ReusedUpdates;
/// let r = ReusedUpdates { predictions: 3, corrections: 2 };
/// assert_eq!(r.predictions + r.corrections, 5);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ReusedUpdates {
    /// Predictions whose `P`, `A` and `Q` were those of a stored one.
    pub predictions: u64,
    /// Corrections (all sensors) whose `P`, `H` and `R` were those of one the sensor stored.
    pub corrections: u64,
}

/// A copy of the filter at this point (a checkpoint: the same readings give the same numbers
/// from here on). The copy starts with empty memos: they only save work, never change a number,
/// and a streamed EM keeps a copy at every segment start. By hand: a derived Clone would ask
/// for `F: Clone`.
impl<F, const NX: usize, const NU: usize, const NP: usize> Clone for Ekf<'_, F, NX, NU, NP> {
    fn clone(&self) -> Self {
        Self {
            state: self.state.clone(),
            cov: self.cov,
            memos: Memos::new(NX, self.state.model.sensors.len()),
        }
    }
}

impl<'m, F, const NX: usize, const NU: usize, const NP: usize> Ekf<'m, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// A filter starting from `prior` at time `t0`.
    ///
    /// # Errors
    /// Invalid settings, a non-finite `t0`, or a prior that is not finite and positive
    /// semidefinite.
    pub fn new(
        model: &'m StateSpaceModel<F, NX, NU, NP>,
        prior: Gaussian<NX>,
        t0: f64,
        settings: EkfSettings,
    ) -> Result<Self, EstimationError> {
        Ok(Self {
            state: FilterState::start(model, &prior, t0, settings)?,
            cov: prior.cov,
            memos: Memos::new(NX, model.sensors.len()),
        })
    }

    /// How many covariance updates were reused so far: a linear time-invariant model at a fixed
    /// interval settles to a covariance that repeats to the bit, and from then on each
    /// prediction and correction hands back the stored one instead of computing it again. The
    /// numbers are those computed afresh, to the bit (docs/design/inference-core.md, "Repeated
    /// updates"). Filters of fewer than [`MEMO_MIN_STATES`] states keep no memos: their updates
    /// cost less than the comparison.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, SMatrix, SVector, Vector4};
    /// use steer_framework::Gaussian;
    /// use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
    /// use steer_plants::{ConstantVelocityPlane, PlanePosition};
    /// let model = StateSpaceModel::new(ConstantVelocityPlane, SVector::zeros(),
    ///     ProcessNoise::PerSecond(SMatrix::<f64, 4, 4>::identity() * 0.1))?
    ///     .with_sensor(SensorModel::<_, 2>::new("position", PlanePosition), DMatrix::identity(2, 2) * 0.01)?;
    /// let prior = Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 0.5), SMatrix::identity())?;
    /// let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default())?;
    /// for k in 1..=400 {
    ///     ekf.predict(&SVector::zeros(), 0.1)?;
    ///     ekf.correct(0, &[0.1 * k as f64, 0.05 * k as f64], &SVector::zeros())?;
    /// }
    /// let reused = ekf.reused_updates();
    /// assert!(reused.predictions > 150 && reused.corrections > 150);
    /// # Ok::<(), steer_observers::EstimationError>(())
    /// ```
    pub fn reused_updates(&self) -> ReusedUpdates {
        self.memos.reused()
    }

    /// Predicts one model step of `h` seconds, linearized at `nominal` (Gauss–Newton iterated
    /// smoothing: `x⁻ = F(x̄) + A (x − x̄)`) or at the estimate.
    pub(crate) fn predict_step(
        &mut self,
        u: &SVector<f64, NU>,
        h: f64,
        nominal: Option<&SVector<f64, NX>>,
    ) -> Result<Prediction<NX>, EstimationError> {
        self.state.step += 1;
        let (step, t) = (self.state.step, self.state.t);
        let at = nominal.unwrap_or(&self.state.mean);
        let lin = linearize_state(
            &self.state.model.transition,
            at,
            u,
            &self.state.model.params,
            t,
            h,
        )
        .map_err(model_error(step, t))?;
        let mean = match nominal {
            Some(xbar) => lin.next + lin.a * (self.state.mean - xbar),
            None => lin.next,
        };
        let process_noise = self.state.model.process_noise.discrete(h);
        // the same threshold as the corrections' memos (`Memos::new`), decided at compile time
        let PredictedCovariance { cov, cross } = if NX >= MEMO_MIN_STATES {
            predict_covariance_and_cross_reusing(
                &self.cov,
                &lin.a,
                &process_noise,
                &mut self.memos.prediction,
            )
        } else {
            predict_covariance_and_cross(&self.cov, &lin.a, &process_noise)
        }
        .map_err(core_error(None, step, t + h))?;
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::NonFinite {
                what: "predicted state",
                step,
                t: t + h,
            });
        }
        self.state.mean = mean;
        self.cov = cov;
        self.state.t += h;
        Ok(Prediction {
            jacobian: lin.a,
            cross,
        })
    }

    /// Corrects with sensor `sensor`, linearized at `nominal` or at the estimate.
    pub(crate) fn correct_at(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
        nominal: Option<&SVector<f64, NX>>,
    ) -> Result<UpdateRecord, EstimationError> {
        let how = nominal.map_or(SensorLinearization::AtMean, SensorLinearization::About);
        let belief = BeliefMut::Covariance {
            mean: &mut self.state.mean,
            cov: &mut self.cov,
        };
        correct_sensor(
            self.state.model,
            sensor,
            y,
            u,
            (self.state.step, self.state.t),
            self.state.settings.nis_gate,
            belief,
            (how, self.memos.correction(sensor)),
        )
    }

    /// Applies a factor that is not a sensor (the Levenberg–Marquardt damping of the
    /// Gauss–Newton smoother), ungated.
    pub(crate) fn correct_factor(
        &mut self,
        factor: &Factor<Const<NX>, Const<NX>>,
        what: &str,
    ) -> Result<(), EstimationError> {
        correct(&mut self.state.mean, &mut self.cov, factor, None).map_err(core_error(
            Some(what),
            self.state.step,
            self.state.t,
        ))?;
        Ok(())
    }
}

impl<F, const NX: usize, const NU: usize, const NP: usize> Filter<NX, NU> for Ekf<'_, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    fn belief(&self) -> Gaussian<NX> {
        Gaussian {
            mean: self.state.mean,
            cov: self.cov,
        }
    }

    fn time(&self) -> f64 {
        self.state.t
    }

    fn predict(
        &mut self,
        u: &SVector<f64, NU>,
        dt: f64,
    ) -> Result<Prediction<NX>, EstimationError> {
        let settings = self.state.settings;
        predict_in_pieces(&settings, dt, self.cov, |h| self.predict_step(u, h, None))
    }

    fn correct(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
    ) -> Result<UpdateRecord, EstimationError> {
        self.correct_at(sensor, y, u, None)
    }
}
