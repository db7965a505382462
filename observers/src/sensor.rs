//! Sensors as the estimators see them: a named, object-safe view of a
//! [`steer_framework::Measurement`] with its noise covariance.

use nalgebra::{DMatrix, DVector, SVector};
use steer_framework::{Measurement, ModelError, Signal, linearize_measurement};

/// A predicted measurement with its Jacobians `H = ∂h/∂x` and `Hp = ∂h/∂p`.
///
/// # Example
/// See [`ObservationModel`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationLinearization {
    /// Predicted measurement.
    pub y: DVector<f64>,
    /// `∂h/∂x` (NY × NX).
    pub h: DMatrix<f64>,
    /// `∂h/∂p` (NY × NP).
    pub hp: DMatrix<f64>,
}

/// An object-safe measurement model over `f64`, so sensors of different sizes can share a list.
///
/// Implemented for [`SensorModel`], which wraps any [`Measurement`] and gets its Jacobians by AD.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_observers::{ObservationModel, SensorModel};
/// use steer_plants::PositionCameraXY;
/// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
/// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
/// let lin = ObservationModel::<9, 4, 1>::linearize(&cam, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!(lin.y.as_slice(), &[0.0, 1.0]);
/// assert_eq!(lin.h[(1, 1)], 1.0);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
pub trait ObservationModel<const NX: usize, const NU: usize, const NP: usize>: Send + Sync {
    /// Sensor name (matches the sensor column prefix in a measurement CSV).
    fn name(&self) -> &str;
    /// Output signals.
    fn outputs(&self) -> Vec<Signal>;
    /// Number of outputs.
    fn dimension(&self) -> usize;
    /// Predicted measurement.
    ///
    /// # Errors
    /// The model's error.
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<DVector<f64>, ModelError>;
    /// Predicted measurement and Jacobians.
    ///
    /// # Errors
    /// The model's error.
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<ObservationLinearization, ModelError>;
}

/// A named [`Measurement`] with `NY` outputs.
///
/// # Example
/// See [`ObservationModel`].
#[derive(Debug, Clone)]
pub struct SensorModel<M, const NY: usize> {
    name: String,
    model: M,
}

impl<M, const NY: usize> SensorModel<M, NY> {
    /// Names a measurement model.
    ///
    /// # Example
    /// See [`ObservationModel`].
    pub fn new(name: &str, model: M) -> Self {
        Self {
            name: name.to_string(),
            model,
        }
    }
}

impl<M, const NX: usize, const NU: usize, const NP: usize, const NY: usize>
    ObservationModel<NX, NU, NP> for SensorModel<M, NY>
where
    M: Measurement<NX, NU, NP, NY> + Send + Sync,
{
    fn name(&self) -> &str {
        &self.name
    }
    fn outputs(&self) -> Vec<Signal> {
        self.model.outputs().to_vec()
    }
    fn dimension(&self) -> usize {
        NY
    }
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<DVector<f64>, ModelError> {
        let y = self.model.observe(x, u, p, t)?;
        Ok(DVector::from_column_slice(y.as_slice()))
    }
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<ObservationLinearization, ModelError> {
        let lin = linearize_measurement(&self.model, x, u, p, t)?;
        Ok(ObservationLinearization {
            y: DVector::from_column_slice(lin.y.as_slice()),
            h: DMatrix::from_column_slice(NY, NX, lin.h.as_slice()),
            hp: DMatrix::from_column_slice(NY, NP, lin.hp.as_slice()),
        })
    }
}
