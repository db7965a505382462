//! Measurement models `y = h(x, u, p, t)`.

use nalgebra::SVector;

use crate::{ModelError, Scalar, Signal};

/// A measurement model `y = h(x, u, p, t)` with `NY` outputs.
///
/// Generic over [`Scalar`] like [`crate::Plant`], so its Jacobians come from automatic
/// differentiation ([`crate::linearize_measurement`]). Sensors that ignore `u` or `p` are usually
/// implemented for every `NU` and `NP`.
///
/// # Example
/// A sensor that sees the first state component:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{Measurement, ModelError, Scalar, Signal};
/// struct FirstState;
/// impl<const NU: usize, const NP: usize> Measurement<2, NU, NP, 1> for FirstState {
///     fn outputs(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn observe<D: Scalar>(&self, x: &SVector<D, 2>, _u: &SVector<D, NU>, _p: &SVector<D, NP>, _t: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([x[0]])) }
/// }
/// let y = Measurement::<2, 0, 0, 1>::observe(&FirstState, &SVector::from([3.0, 4.0]), &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!(y[0], 3.0);
/// # Ok::<(), ModelError>(())
/// ```
pub trait Measurement<const NX: usize, const NU: usize, const NP: usize, const NY: usize> {
    /// Names and units of the outputs.
    fn outputs(&self) -> [Signal; NY];
    /// The predicted measurement.
    ///
    /// # Errors
    /// A [`ModelError`] when the model is undefined at this point.
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
    ) -> Result<SVector<D, NY>, ModelError>;
}
