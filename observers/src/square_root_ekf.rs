//! The square-root EKF: the EKF with its covariance carried as a factor `P = S Sᵀ`
//! (docs/decisions/0010), so it stays symmetric positive semidefinite whatever the conditioning
//! of `R` and `Q`.

use nalgebra::{SMatrix, SVector};
use steer_framework::{DiscretePlant, Gaussian, linearize_state};

use crate::filter::{FilterState, core_error, correct_sensor, model_error, predict_in_pieces};
use crate::inference::{predict_square_root, psd_square_root};
use crate::{
    BeliefMut, EkfSettings, EstimationError, Filter, Prediction, ProcessNoise, SensorLinearization,
    StateSpaceModel, UpdateRecord,
};

/// An online square-root EKF: the same model, Jacobians and settings as [`crate::Ekf`];
/// predictions by an LQ factorization, corrections by Potter's update after whitening by `R`.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, Rk4};
/// use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, SquareRootEkf, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
/// let (mut a, mut b) = (Ekf::new(&model, prior, 0.0, EkfSettings::default())?,
///     SquareRootEkf::new(&model, prior, 0.0, EkfSettings::default())?);
/// let u = SVector::from([1e-3, 0.0, 0.0, 0.0]);
/// a.predict(&u, 1.0)?; b.predict(&u, 1.0)?;
/// a.correct(0, &[0.0, 0.0, 1.1e-3], &u)?; b.correct(0, &[0.0, 0.0, 1.1e-3], &u)?;
/// assert!((a.belief().cov - b.belief().cov).amax() < 1e-18);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct SquareRootEkf<'m, F, const NX: usize, const NU: usize, const NP: usize> {
    state: FilterState<'m, F, NX, NU, NP>,
    sqrt_cov: SMatrix<f64, NX, NX>,
    /// `√Q` of the model's matrix as given (per second or per step).
    sqrt_q: SMatrix<f64, NX, NX>,
}

impl<'m, F, const NX: usize, const NU: usize, const NP: usize> SquareRootEkf<'m, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// A filter starting from `prior` at time `t0`.
    ///
    /// # Errors
    /// As [`crate::Ekf::new`]; a process-noise covariance that is not positive semidefinite.
    pub fn new(
        model: &'m StateSpaceModel<F, NX, NU, NP>,
        prior: Gaussian<NX>,
        t0: f64,
        settings: EkfSettings,
    ) -> Result<Self, EstimationError> {
        let state = FilterState::start(model, &prior, t0, settings)?;
        let sqrt_cov =
            psd_square_root(&prior.cov, "prior covariance").map_err(core_error(None, 0, t0))?;
        let sqrt_q = psd_square_root(model.process_noise.matrix(), "process noise Q")
            .map_err(core_error(None, 0, t0))?;
        Ok(Self {
            state,
            sqrt_cov,
            sqrt_q,
        })
    }

    /// The covariance factor `S` (`P = S Sᵀ`).
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{SMatrix, SVector};
    /// # use steer_framework::{Discretized, Gaussian, Rk4};
    /// # use steer_observers::{EkfSettings, Filter, ProcessNoise, SquareRootEkf, StateSpaceModel};
    /// # use steer_plants::TipNeedle;
    /// # let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
    /// #     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?;
    /// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 4e-6)?;
    /// let mut f = SquareRootEkf::new(&model, prior, 0.0, EkfSettings::default())?;
    /// assert!((f.sqrt_cov()[(0, 0)] - 2e-3).abs() < 1e-15); // √(4e-6)
    /// f.predict(&SVector::from([1e-3, 0.0, 0.0, 0.0]), 1.0)?;
    /// let s = f.sqrt_cov();
    /// assert!((s * s.transpose() - f.belief().cov).amax() < 1e-18); // P = S Sᵀ
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn sqrt_cov(&self) -> &SMatrix<f64, NX, NX> {
        &self.sqrt_cov
    }

    fn predict_step(
        &mut self,
        u: &SVector<f64, NU>,
        h: f64,
    ) -> Result<Prediction<NX>, EstimationError> {
        self.state.step += 1;
        let (step, t) = (self.state.step, self.state.t);
        let lin = linearize_state(
            &self.state.model.transition,
            &self.state.mean,
            u,
            &self.state.model.params,
            t,
            h,
        )
        .map_err(model_error(step, t))?;
        let sqrt_noise = match self.state.model.process_noise {
            ProcessNoise::PerSecond(_) => self.sqrt_q * h.sqrt(),
            ProcessNoise::PerStep(_) => self.sqrt_q,
        };
        let sqrt_cov = predict_square_root(&self.sqrt_cov, &lin.a, &sqrt_noise)
            .map_err(core_error(None, step, t + h))?;
        if lin.next.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::NonFinite {
                what: "predicted state",
                step,
                t: t + h,
            });
        }
        let cross = self.sqrt_cov * (self.sqrt_cov.transpose() * lin.a.transpose());
        self.state.mean = lin.next;
        self.sqrt_cov = sqrt_cov;
        self.state.t += h;
        Ok(Prediction {
            jacobian: lin.a,
            cross,
        })
    }
}

impl<F, const NX: usize, const NU: usize, const NP: usize> Filter<NX, NU>
    for SquareRootEkf<'_, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    fn belief(&self) -> Gaussian<NX> {
        Gaussian {
            mean: self.state.mean,
            cov: self.sqrt_cov * self.sqrt_cov.transpose(),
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
        let (settings, start) = (
            self.state.settings,
            self.sqrt_cov * self.sqrt_cov.transpose(),
        );
        predict_in_pieces(&settings, dt, start, |h| self.predict_step(u, h))
    }

    fn correct(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
    ) -> Result<UpdateRecord, EstimationError> {
        let belief = BeliefMut::SquareRoot {
            mean: &mut self.state.mean,
            sqrt_cov: &mut self.sqrt_cov,
        };
        correct_sensor(
            self.state.model,
            sensor,
            y,
            u,
            (self.state.step, self.state.t),
            self.state.settings.nis_gate,
            belief,
            (SensorLinearization::AtMean, None),
        )
    }
}
