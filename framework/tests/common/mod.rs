//! Test plants with closed-form solutions, shared by the framework's integration tests.
#![allow(dead_code, missing_docs)]

use nalgebra::SVector;
use steer_framework::{ModelError, Plant, Scalar, Signal};

/// y'' = -ω² y as x = [y, y'], parameter ω.
pub struct Oscillator;
impl Plant<2, 0, 1> for Oscillator {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("y", "m"), Signal::new("dy", "m/s")]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn parameters(&self) -> [Signal; 1] {
        [Signal::new("omega", "rad/s")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        _u: &SVector<D, 0>,
        p: &SVector<D, 1>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([x[1], -p[0] * p[0] * x[0]]))
    }
}

/// y_i' = -0.3 (i + 1) y_i, 9 components.
pub struct Linear9;
impl Plant<9, 0> for Linear9 {
    fn states(&self) -> [Signal; 9] {
        [Signal::new("y", ""); 9]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 9>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 9>, ModelError> {
        Ok(SVector::from_fn(|i, _| x[i] * (-0.3 * (i as f64 + 1.0))))
    }
}

/// y' = 7 t⁶ (non-autonomous; y = t⁷).
pub struct Power7;
impl Plant<1, 0> for Power7 {
    fn states(&self) -> [Signal; 1] {
        [Signal::new("y", "")]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn derivative<D: Scalar>(
        &self,
        _x: &SVector<D, 1>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(SVector::from([D::from(7.0 * t.powi(6))]))
    }
}

/// Van der Pol, μ = 1, with a forcing input: x'' = μ(1 − x²)x' − x + u.
pub struct VanDerPol;
impl Plant<2, 1> for VanDerPol {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("x", ""), Signal::new("dx", "")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("force", "")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([
            x[1],
            (D::one() - x[0] * x[0]) * x[1] - x[0] + u[0],
        ]))
    }
}

/// A plant whose derivative blows up: y' = y² (finite-time escape at t = 1/y0).
pub struct Escape;
impl Plant<1, 0> for Escape {
    fn states(&self) -> [Signal; 1] {
        [Signal::new("y", "")]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 1>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(SVector::from([x[0] * x[0]]))
    }
}

/// ẋ = u.
pub struct Integrator1;
impl Plant<1, 1> for Integrator1 {
    fn states(&self) -> [Signal; 1] {
        [Signal::new("x", "m")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("v", "m/s")]
    }
    fn derivative<D: Scalar>(
        &self,
        _x: &SVector<D, 1>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(*u)
    }
}
