//! The constant-velocity target in the plane, the textbook filtering benchmark (filterpy's
//! documentation model): a reference plant for comparing estimators with their peers.

use nalgebra::SVector;
use steer_framework::{DiscretePlant, Measurement, ModelError, Scalar, Signal};

/// `x = [px, py, vx, vy]` (m, m/s) moving at constant velocity: `p ← p + v·dt`.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::DiscretePlant;
/// use steer_plants::ConstantVelocityPlane;
/// let x = ConstantVelocityPlane.transition(&SVector::from([0.0, 0.0, 1.0, 0.5]), &SVector::zeros(), &SVector::zeros(), 0.0, 0.1)?;
/// assert_eq!(x.as_slice(), &[0.1, 0.05, 1.0, 0.5]);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct ConstantVelocityPlane;

impl DiscretePlant<4, 0> for ConstantVelocityPlane {
    fn states(&self) -> [Signal; 4] {
        [
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("vx", "m/s"),
            Signal::new("vy", "m/s"),
        ]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 4>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        _t: f64,
        dt: f64,
    ) -> Result<SVector<D, 4>, ModelError> {
        Ok(SVector::from([
            x[0] + x[2] * dt,
            x[1] + x[3] * dt,
            x[2],
            x[3],
        ]))
    }
}

/// The position `[px, py]` (m) of a [`ConstantVelocityPlane`].
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Measurement;
/// use steer_plants::PlanePosition;
/// let y = PlanePosition.observe(&SVector::from([0.1, 0.2, 1.0, 0.5]), &SVector::zeros(), &SVector::<f64, 0>::zeros(), 0.0)?;
/// assert_eq!(y.as_slice(), &[0.1, 0.2]);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct PlanePosition;

impl Measurement<4, 0, 0, 2> for PlanePosition {
    fn outputs(&self) -> [Signal; 2] {
        [Signal::new("px", "m"), Signal::new("py", "m")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 4>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([x[0], x[1]]))
    }
}
