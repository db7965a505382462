//! The unscented Kalman filter: sigma points through the transition and the sensors; its
//! corrections are the core's Joseph update on the statistically linearized factor
//! (`H = Cᵀ P⁻¹`, `R + P_yy − H P Hᵀ`), so the UKF shares every line of the update with the EKF.

use nalgebra::{Const, SMatrix, SVector};
use steer_framework::{DiscretePlant, Gaussian};

use crate::filter::{FilterState, core_error, correct_sensor, model_error, predict_in_pieces};
use crate::inference::{SigmaPoints, SigmaRule, check_definiteness, right_solve_psd};
use crate::{
    BeliefMut, EkfSettings, EstimationError, Filter, Prediction, SensorLinearization,
    StateSpaceModel, UpdateRecord,
};

/// An online unscented Kalman filter (scaled unscented transform or cubature rule, see
/// [`SigmaRule`]); NIS gating and `max_step` as in [`EkfSettings`].
#[derive(Debug)]
pub struct Ukf<'m, F, const NX: usize, const NU: usize, const NP: usize> {
    state: FilterState<'m, F, NX, NU, NP>,
    cov: SMatrix<f64, NX, NX>,
    rule: SigmaRule,
    /// The prediction's sigma points and their images, kept from step to step: a prediction
    /// allocates nothing for them after the first (docs/performance.md).
    scratch: PredictionScratch<NX>,
}

/// Storage for one prediction's sigma points and images (its contents are redrawn every step).
#[derive(Debug)]
struct PredictionScratch<const NX: usize> {
    points: SigmaPoints<Const<NX>>,
    images: Vec<SVector<f64, NX>>,
}

impl<const NX: usize> PredictionScratch<NX> {
    fn new() -> Self {
        Self {
            points: SigmaPoints {
                points: Vec::new(),
                mean_weights: Vec::new(),
                cov_weights: Vec::new(),
                mean: SVector::zeros(),
            },
            images: Vec::new(),
        }
    }
}

impl<'m, F, const NX: usize, const NU: usize, const NP: usize> Ukf<'m, F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// A filter starting from `prior` at time `t0`, with the default sigma rule
    /// (`α = 1, β = 2, κ = 0`).
    ///
    /// # Errors
    /// As [`crate::Ekf::new`].
    pub fn new(
        model: &'m StateSpaceModel<F, NX, NU, NP>,
        prior: Gaussian<NX>,
        t0: f64,
        settings: EkfSettings,
    ) -> Result<Self, EstimationError> {
        Ok(Self {
            state: FilterState::start(model, &prior, t0, settings)?,
            cov: prior.cov,
            rule: SigmaRule::default(),
            scratch: PredictionScratch::new(),
        })
    }

    /// Places the sigma points by `rule` (validated when it was built).
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{DMatrix, SMatrix, SVector};
    /// # use steer_framework::{Discretized, Gaussian, Rk4};
    /// # use steer_observers::{EkfSettings, ProcessNoise, StateSpaceModel, Ukf};
    /// # use steer_plants::TipNeedle;
    /// use steer_observers::inference::SigmaRule;
    /// # let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
    /// #     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9))?;
    /// # let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-6)?;
    /// let ukf = Ukf::new(&model, prior, 0.0, EkfSettings::default())?.with_rule(SigmaRule::Cubature);
    /// assert_eq!(ukf.rule(), SigmaRule::Cubature);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn with_rule(mut self, rule: SigmaRule) -> Self {
        self.rule = rule;
        self
    }

    /// The sigma rule.
    pub fn rule(&self) -> SigmaRule {
        self.rule
    }

    fn predict_step(
        &mut self,
        u: &SVector<f64, NU>,
        h: f64,
    ) -> Result<Prediction<NX>, EstimationError> {
        self.state.step += 1;
        let (step, t) = (self.state.step, self.state.t);
        let PredictionScratch { points, images } = &mut self.scratch;
        points
            .redraw_from_covariance(&self.state.mean, &self.cov, self.rule)
            .map_err(core_error(None, step, t))?;
        points.images_into(images, |x| {
            self.state
                .model
                .transition
                .transition(x, u, &self.state.model.params, t, h)
                .map_err(model_error(step, t))
        })?;
        let moments = points
            .transform(images)
            .map_err(core_error(None, step, t + h))?;
        let cov = moments.cov + self.state.model.process_noise.discrete(h);
        check_definiteness(&cov, "predicted covariance").map_err(core_error(None, step, t + h))?;
        let (jacobian, _) = right_solve_psd(&moments.cross.transpose(), &self.cov, "covariance")
            .map_err(core_error(None, step, t))?;
        let cross = moments.cross;
        self.state.mean = moments.mean;
        self.cov = cov;
        self.state.t += h;
        Ok(Prediction { jacobian, cross })
    }
}

impl<F, const NX: usize, const NU: usize, const NP: usize> Filter<NX, NU> for Ukf<'_, F, NX, NU, NP>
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
        let (settings, start) = (self.state.settings, self.cov);
        predict_in_pieces(&settings, dt, start, |h| self.predict_step(u, h))
    }

    fn correct(
        &mut self,
        sensor: usize,
        y: &[f64],
        u: &SVector<f64, NU>,
    ) -> Result<UpdateRecord, EstimationError> {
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
            (SensorLinearization::Unscented(self.rule), None),
        )
    }
}
