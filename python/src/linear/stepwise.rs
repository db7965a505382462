//! The Kalman filter step by step (filterpy's `predict`/`update`) on the core's prediction and
//! Joseph-form correction, at run-time sizes.

use nalgebra::{DMatrix, DVector};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use steer_observers::inference::{Factor, correct, predict_covariance};

use crate::conversions::arrays::{matrix, matrix_out, vector_out};
use crate::errors::{invalid, steer_error};

/// `x ← F x + B u`, `P ← F P Fᵀ + Q`: the new `(x, P)`.
#[pyfunction]
#[pyo3(signature = (x, P, F, Q, B=None, u=None))]
#[expect(non_snake_case, reason = "filterpy's names")]
pub(crate) fn kalman_predict<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    P: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
    Q: &Bound<'py, PyAny>,
    B: Option<&Bound<'py, PyAny>>,
    u: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyTuple>> {
    let x = crate::conversions::arrays::state("x", x, None)?;
    let n = x.len();
    let (p, f, q) = (
        matrix("P", P, n, n)?,
        matrix("F", F, n, n)?,
        matrix("Q", Q, n, n)?,
    );
    let mut mean = &f * &x;
    if let (Some(b), Some(u)) = (B.filter(|b| !b.is_none()), u.filter(|u| !u.is_none())) {
        let (_, uv) = crate::conversions::arrays::values("u", u)?;
        let b = matrix("B", b, n, uv.len())?;
        let u = DVector::from_vec(uv);
        if u.iter().any(|v| !v.is_finite()) {
            return Err(invalid("u", "not finite"));
        }
        mean += b * u;
    }
    let cov = predict_covariance(&p, &f, &q).map_err(|e| steer_error(&e))?;
    PyTuple::new(py, [vector_out(py, &mean)?, matrix_out(py, &cov)?])
}

/// The Joseph-form update with `z`: `(x, P, y, K, S, log_likelihood)`.
#[pyfunction]
#[pyo3(signature = (x, P, z, H, R))]
#[expect(non_snake_case, reason = "filterpy's names")]
pub(crate) fn kalman_update<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    P: &Bound<'py, PyAny>,
    z: &Bound<'py, PyAny>,
    H: &Bound<'py, PyAny>,
    R: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let mut mean = crate::conversions::arrays::state("x", x, None)?;
    let n = mean.len();
    let mut cov = matrix("P", P, n, n)?;
    let (_, zv) = crate::conversions::arrays::values("z", z)?;
    let m = zv.len();
    let h: DMatrix<f64> = matrix("H", H, m, n)?;
    let r = matrix("R", R, m, m)?;
    let residual = DVector::from_vec(zv) - &h * &mean;
    let factor = Factor::new(residual.clone(), h, r.clone()).map_err(|e| steer_error(&e))?;
    let c = correct(&mut mean, &mut cov, &factor, None).map_err(|e| steer_error(&e))?;
    let s = c.innovation.unpack();
    let s = &s * s.transpose();
    PyTuple::new(
        py,
        [
            vector_out(py, &mean)?,
            matrix_out(py, &cov)?,
            vector_out(py, &residual)?,
            matrix_out(py, &c.gain)?,
            matrix_out(py, &s)?,
            c.log_likelihood.into_pyobject(py)?.into_any(),
        ],
    )
}
