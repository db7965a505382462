//! The scalar every model is written against: `f64` for simulation, a dual number for Jacobians.

use nalgebra::RealField;
use num_dual::DualNum;

/// A real scalar that is either `f64` or a forward-mode dual number over `f64`.
///
/// Write a model once with `D: Scalar`; the framework evaluates it with `f64` to simulate and with
/// [`num_dual::Dual64`] to differentiate. Rules of thumb (num-dual 0.15):
/// - constants: `D::from(2.0)`, `D::one()`; scalar times plain number: `x * 2.0` (dual on the left);
/// - a vector times a plain number: `v * D::from(2.0)`;
/// - branch on the real part `x.re()`, never on a dual comparison.
///
/// # Example
/// ```
/// use steer_framework::Scalar;
/// use num_dual::Dual64;
/// fn square_plus_sin<D: Scalar>(x: D) -> D { x * x + x.sin() }
/// assert_eq!(square_plus_sin(0.0_f64), 0.0);
/// let d = square_plus_sin(Dual64::new(0.0, 1.0)); // derivative 2x + cos x = 1 at 0
/// assert!((d.eps - 1.0).abs() < 1e-15);
/// ```
pub trait Scalar: DualNum<Primitive = f64> + RealField + Copy + Send + Sync {}

impl<T: DualNum<Primitive = f64> + RealField + Copy + Send + Sync> Scalar for T {}

/// The real (`f64`) part of any [`Scalar`].
///
/// # Example
/// ```
/// use steer_framework::scalar::real;
/// use num_dual::Dual64;
/// assert_eq!(real(Dual64::new(1.5, 3.0)), 1.5);
/// ```
pub fn real<D: Scalar>(x: D) -> f64 {
    x.re()
}
