//! Small dense helpers on run-time-sized matrices (the Kalman operations themselves are the
//! inference core's, `steer_observers::inference`).

use nalgebra::DMatrix;

use super::ObservedControlError;

/// The inverse of a symmetric positive-definite matrix (Cholesky).
pub(crate) fn spd_inverse(
    m: &DMatrix<f64>,
    step: usize,
    what: &'static str,
) -> Result<DMatrix<f64>, ObservedControlError> {
    let sym = (m + m.transpose()) * 0.5;
    sym.cholesky()
        .map(|c| c.inverse())
        .ok_or(ObservedControlError::Singular { step, what })
}

/// Whether every entry is finite.
pub(crate) fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}
