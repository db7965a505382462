//! The estimation model: a discrete transition, its parameters, process noise and sensors.

use std::sync::Arc;

use nalgebra::{DMatrix, SMatrix, SVector};
use steer_framework::gaussian::{validate_covariance, validate_dynamic_covariance};
use steer_framework::{CovarianceError, DiscretePlant};

use crate::{EstimationError, ObservationModel};

/// Process noise: per second (continuous-time intensity, `Q Δt` per step, the thesis's
/// convention) or per step (a discrete `Q`, for discrete plants).
///
/// # Example
/// ```
/// use nalgebra::SMatrix;
/// use steer_observers::ProcessNoise;
/// let q = ProcessNoise::PerSecond(SMatrix::<f64, 2, 2>::identity() * 5e-7);
/// assert!((q.discrete(0.27)[(0, 0)] - 1.35e-7).abs() < 1e-20);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProcessNoise<const NX: usize> {
    /// Intensity per second: the step covariance is `Q · Δt`.
    PerSecond(SMatrix<f64, NX, NX>),
    /// Covariance per step, whatever its length.
    PerStep(SMatrix<f64, NX, NX>),
}

impl<const NX: usize> ProcessNoise<NX> {
    /// The covariance of one step of length `dt`.
    pub fn discrete(&self, dt: f64) -> SMatrix<f64, NX, NX> {
        match self {
            Self::PerSecond(q) => q * dt,
            Self::PerStep(q) => *q,
        }
    }

    /// The matrix as given (per second or per step).
    ///
    /// # Example
    /// ```
    /// use nalgebra::SMatrix;
    /// use steer_observers::ProcessNoise;
    /// assert_eq!(ProcessNoise::PerStep(SMatrix::<f64, 1, 1>::new(2.0)).matrix()[(0, 0)], 2.0);
    /// ```
    pub fn matrix(&self) -> &SMatrix<f64, NX, NX> {
        match self {
            Self::PerSecond(q) | Self::PerStep(q) => q,
        }
    }
}

/// One sensor of a [`StateSpaceModel`]: its measurement model and noise covariance `R` (per
/// update, in the squared units of its outputs).
pub struct SensorSpec<const NX: usize, const NU: usize, const NP: usize> {
    /// The measurement model.
    pub model: Arc<dyn ObservationModel<NX, NU, NP>>,
    /// Measurement noise covariance (NY × NY).
    pub noise: DMatrix<f64>,
}

impl<const NX: usize, const NU: usize, const NP: usize> std::fmt::Debug for SensorSpec<NX, NU, NP> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SensorSpec")
            .field("name", &self.model.name())
            .field("noise", &self.noise)
            .finish()
    }
}

/// Everything an estimator needs: `x⁺ = F(x, u, p, t, dt) + w`, `w ~ N(0, Q_n)`, and sensors
/// `y_j = h_j(x, u, p, t) + v_j`, `v_j ~ N(0, R_j)`.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Rk4};
/// use steer_observers::{ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{MagneticNeedle, PositionCameraXY};
/// let model = StateSpaceModel::new(Discretized::new(MagneticNeedle::default(), Rk4), SVector::from([10.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-7))?
///     .with_sensor(SensorModel::<_, 2>::new("camera", PositionCameraXY), DMatrix::identity(2, 2) * 2.7e-9)?;
/// assert_eq!(model.sensor_index("camera")?, 0);
/// # Ok::<(), steer_observers::EstimationError>(())
/// ```
#[derive(Debug)]
pub struct StateSpaceModel<F, const NX: usize, const NU: usize, const NP: usize> {
    /// The discrete transition.
    pub transition: F,
    /// Model parameters `p`.
    pub params: SVector<f64, NP>,
    /// Process noise.
    pub process_noise: ProcessNoise<NX>,
    /// Sensors, in the order their names are looked up.
    pub sensors: Vec<SensorSpec<NX, NU, NP>>,
}

fn covariance_error(what: &'static str, source: CovarianceError) -> EstimationError {
    EstimationError::Covariance { what, source }
}

impl<F, const NX: usize, const NU: usize, const NP: usize> StateSpaceModel<F, NX, NU, NP>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// A model without sensors.
    ///
    /// # Errors
    /// [`EstimationError::Covariance`] for an invalid `Q` or non-finite parameters.
    pub fn new(
        transition: F,
        params: SVector<f64, NP>,
        process_noise: ProcessNoise<NX>,
    ) -> Result<Self, EstimationError> {
        validate_covariance(process_noise.matrix(), "process noise Q")
            .map_err(|e| covariance_error("Q", e))?;
        if params.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::Settings {
                name: "params",
                why: format!("parameters must be finite, got {params:?}"),
            });
        }
        Ok(Self {
            transition,
            params,
            process_noise,
            sensors: Vec::new(),
        })
    }

    /// Adds a sensor with its noise covariance.
    ///
    /// # Errors
    /// When `noise` is not NY × NY, not symmetric PSD, or the name is taken.
    pub fn with_sensor(
        mut self,
        model: impl ObservationModel<NX, NU, NP> + 'static,
        noise: DMatrix<f64>,
    ) -> Result<Self, EstimationError> {
        let ny = model.dimension();
        if noise.nrows() != ny || noise.ncols() != ny {
            return Err(EstimationError::Settings {
                name: "R",
                why: format!(
                    "sensor `{}` has {ny} outputs but R is {}×{}",
                    model.name(),
                    noise.nrows(),
                    noise.ncols()
                ),
            });
        }
        validate_dynamic_covariance(&noise, "R").map_err(|e| covariance_error("R", e))?;
        if self.sensors.iter().any(|s| s.model.name() == model.name()) {
            return Err(EstimationError::Settings {
                name: "sensor",
                why: format!("two sensors are called `{}`", model.name()),
            });
        }
        self.sensors.push(SensorSpec {
            model: Arc::new(model),
            noise,
        });
        Ok(self)
    }

    /// The index of the sensor called `name`.
    ///
    /// # Errors
    /// [`EstimationError::Settings`] listing the known sensors.
    pub fn sensor_index(&self, name: &str) -> Result<usize, EstimationError> {
        self.sensors
            .iter()
            .position(|s| s.model.name() == name)
            .ok_or_else(|| EstimationError::Settings {
                name: "sensor",
                why: format!(
                    "no sensor `{name}` in the model (it has: {})",
                    self.sensors
                        .iter()
                        .map(|s| s.model.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
    }
}
