//! Small dense helpers on run-time-sized matrices.

use nalgebra::{DMatrix, DVector};

use super::{ObservedControlError, PseudoMeasurement};

/// `S = Hᵀ (H P Hᵀ + R̀)⁻¹` and the Kalman gain `K = P S` of one pseudo-measurement (the one
/// inverse of a step).
pub(crate) fn innovation_gains(
    p: &DMatrix<f64>,
    m: &PseudoMeasurement,
    step: usize,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ObservedControlError> {
    let ph = p * m.sensitivity.transpose();
    let innovation = &m.sensitivity * &ph + &m.covariance;
    let inv = spd_inverse(&innovation, step, "innovation covariance H P Hᵀ + R̀")?;
    let s = m.sensitivity.transpose() * inv;
    let gain = p * &s;
    Ok((s, gain))
}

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

/// The Moore–Penrose pseudo-inverse of a symmetric positive-semidefinite matrix, by its
/// eigen-decomposition; eigenvalues below `1e-12 · λ_max` count as zero (the prior covariances of
/// observed control are singular by construction: the current state is known exactly).
pub(crate) fn psd_pseudo_inverse(
    m: &DMatrix<f64>,
    step: usize,
) -> Result<DMatrix<f64>, ObservedControlError> {
    let eig = bounded_symmetric_eigen(m, step)?;
    let max = eig.eigenvalues.iter().fold(0.0_f64, |a, b| a.max(b.abs()));
    let tol = 1e-12 * max;
    let inv = DVector::from_iterator(
        eig.eigenvalues.len(),
        eig.eigenvalues
            .iter()
            .map(|&l| if l > tol { 1.0 / l } else { 0.0 }),
    );
    Ok(&eig.eigenvectors * DMatrix::from_diagonal(&inv) * eig.eigenvectors.transpose())
}

/// The symmetric eigen-decomposition of the symmetric part of `m`, with a bounded iteration
/// count (nalgebra's default iterates without limit).
pub(crate) fn bounded_symmetric_eigen(
    m: &DMatrix<f64>,
    step: usize,
) -> Result<nalgebra::SymmetricEigen<f64, nalgebra::Dyn>, ObservedControlError> {
    let sym = (m + m.transpose()) * 0.5;
    if !finite(&sym) {
        return Err(ObservedControlError::NonFinite {
            step,
            what: "covariance",
        });
    }
    nalgebra::SymmetricEigen::try_new(sym, f64::EPSILON, 10_000).ok_or(
        ObservedControlError::Singular {
            step,
            what: "covariance eigen-decomposition (no convergence)",
        },
    )
}

/// A square root `S Sᵀ = M` of a symmetric positive-semidefinite matrix (negative rounding
/// eigenvalues count as zero), for sigma points.
pub(crate) fn psd_sqrt(
    m: &DMatrix<f64>,
    step: usize,
) -> Result<DMatrix<f64>, ObservedControlError> {
    let eig = bounded_symmetric_eigen(m, step)?;
    let root = DVector::from_iterator(
        eig.eigenvalues.len(),
        eig.eigenvalues.iter().map(|&l| l.max(0.0).sqrt()),
    );
    Ok(&eig.eigenvectors * DMatrix::from_diagonal(&root))
}

pub(crate) fn finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}
