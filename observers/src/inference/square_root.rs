//! The square-root (factored) form: the covariance is carried as `P = S Sᵀ`, so it is symmetric
//! positive semidefinite by construction whatever the round-off (docs/decisions/0010).
//!
//! - correction: the factor is whitened by the Cholesky factor of `R`, then its scalar
//!   components are applied one after the other by Potter's square-root update
//!   `S ← S (I − α γ φ φᵀ)`, `φ = Sᵀ h`, `α = 1/(φᵀφ + 1)`, `γ = 1/(1 + √α)`;
//! - prediction: `S⁻` is the lower-triangular factor of `[A S | L_Q]` by Householder
//!   reflections (an LQ decomposition), `L_Q Lᵀ_Q = Q`.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DefaultAllocator, Dim, OMatrix, OVector};

use super::factor::gaussian_constant;
use super::{Factor, InferenceError};

/// The innovation statistics of a square-root correction.
///
/// # Example
/// The same reading accepted, then refused by a gate below its NIS of ½:
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
/// use steer_observers::inference::{correct_square_root, Factor};
/// let factor = Factor::new(Vector1::new(1.0), Matrix1x2::new(1.0, 0.0), Matrix1::new(1.0))?;
/// let (mut mean, mut s) = (Vector2::zeros(), Matrix2::identity());
/// let gated = correct_square_root(&mut mean, &mut s, &factor, Some(0.1))?;
/// assert!(!gated.accepted && mean == Vector2::zeros() && s == Matrix2::identity());
/// let c = correct_square_root(&mut mean, &mut s, &factor, None)?;
/// let expected = -0.5 * (0.5 + 2f64.ln() + (2.0 * std::f64::consts::PI).ln());
/// assert!(c.accepted && (c.log_likelihood - expected).abs() < 1e-14);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareRootCorrection {
    /// Normalized innovation squared `rᵀ S⁻¹ r`.
    pub nis: f64,
    /// Gaussian log-likelihood of the residual.
    pub log_likelihood: f64,
    /// False when the NIS gate rejected the factor (the belief was not changed).
    pub accepted: bool,
}

/// The Kalman correction in square-root form: `mean` and the factor `sqrt_cov` (`P = S Sᵀ`) are
/// replaced by the posterior's. Equal to [`super::correct`] in exact arithmetic; the
/// covariance cannot lose its semidefiniteness.
///
/// # Errors
/// Size mismatches, non-finite values, or a noise covariance `R` that is not positive definite.
///
/// # Example
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
/// use steer_observers::inference::{correct_square_root, Factor};
/// let factor = Factor::new(Vector1::new(1.0), Matrix1x2::new(1.0, 0.0), Matrix1::new(1.0))?;
/// let (mut mean, mut s) = (Vector2::zeros(), Matrix2::identity());
/// let c = correct_square_root(&mut mean, &mut s, &factor, None)?;
/// let p = s * s.transpose();
/// assert!((mean[0] - 0.5).abs() < 1e-15 && (p[(0, 0)] - 0.5).abs() < 1e-15 && (c.nis - 0.5).abs() < 1e-15);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn correct_square_root<D: Dim, M: Dim>(
    mean: &mut OVector<f64, D>,
    sqrt_cov: &mut OMatrix<f64, D, D>,
    factor: &Factor<D, M>,
    gate: Option<f64>,
) -> Result<SquareRootCorrection, InferenceError>
where
    DefaultAllocator:
        Allocator<D> + Allocator<D, D> + Allocator<M> + Allocator<M, M> + Allocator<M, D>,
{
    factor.check_operands(mean.len(), sqrt_cov.shape(), "covariance factor")?;
    let noise = Cholesky::new(factor.noise.clone()).ok_or(InferenceError::NotPositiveDefinite {
        which: "measurement noise R",
    })?;
    let l = noise.l_dirty();
    let h =
        l.solve_lower_triangular(&factor.jacobian)
            .ok_or(InferenceError::NotPositiveDefinite {
                which: "measurement noise R",
            })?;
    let r =
        l.solve_lower_triangular(&factor.residual)
            .ok_or(InferenceError::NotPositiveDefinite {
                which: "measurement noise R",
            })?;
    let (mut x, mut s) = (mean.clone(), sqrt_cov.clone());
    let start = mean.clone();
    let mut nis = 0.0;
    let mut log_det = noise.ln_determinant();
    for i in 0..r.len() {
        let hi = h.row(i).transpose();
        // the whitened residual of component i at the current mean
        let e = r[i] - hi.dot(&(&x - &start));
        let phi = s.tr_mul(&hi);
        let variance = phi.norm_squared() + 1.0;
        let alpha = 1.0 / variance;
        let gamma = 1.0 / (1.0 + alpha.sqrt());
        let s_phi = &s * &phi;
        x += &s_phi * (alpha * e);
        s.ger(-alpha * gamma, &s_phi, &phi, 1.0);
        nis += e * e * alpha;
        log_det += variance.ln();
    }
    let log_likelihood = -0.5 * (nis + log_det) + gaussian_constant(r.len());
    if !(nis.is_finite() && log_likelihood.is_finite()) {
        return Err(InferenceError::NonFinite { what: "innovation" });
    }
    let accepted = gate.is_none_or(|g| nis <= g);
    if accepted {
        if x.iter().chain(s.iter()).any(|v| !v.is_finite()) {
            return Err(InferenceError::NonFinite {
                what: "updated belief",
            });
        }
        *mean = x;
        *sqrt_cov = s;
    }
    Ok(SquareRootCorrection {
        nis,
        log_likelihood,
        accepted,
    })
}

/// The square-root prediction: a lower-triangular `S⁻` with `S⁻ S⁻ᵀ = A S Sᵀ Aᵀ + L_Q L_Qᵀ`,
/// from an LQ decomposition of `[A S | L_Q]` (Householder reflections, allocation-free for
/// fixed sizes).
///
/// # Errors
/// [`InferenceError::NonFinite`] for non-finite operands.
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::predict_square_root;
/// let a = Matrix2::new(1.0, 0.1, 0.0, 1.0);
/// let s = predict_square_root(&Matrix2::identity(), &a, &(Matrix2::identity() * 0.1))?;
/// let p = s * s.transpose();
/// assert!((p[(0, 0)] - 1.02).abs() < 1e-14 && (p[(0, 1)] - 0.1).abs() < 1e-14);
/// assert_eq!(s[(0, 1)], 0.0); // lower triangular
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn predict_square_root<D: Dim>(
    sqrt_cov: &OMatrix<f64, D, D>,
    jacobian: &OMatrix<f64, D, D>,
    sqrt_process_noise: &OMatrix<f64, D, D>,
) -> Result<OMatrix<f64, D, D>, InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    let x = jacobian * sqrt_cov;
    let l = triangularize(x, sqrt_process_noise.clone());
    if l.iter().any(|v| !v.is_finite()) {
        return Err(InferenceError::NonFinite {
            what: "predicted covariance factor",
        });
    }
    Ok(l)
}

/// The lower-triangular `L` (n × n) with `L Lᵀ = X Xᵀ + Y Yᵀ`: Householder reflections from the
/// right on the rows of `[X | Y]`.
pub(crate) fn triangularize<D: Dim>(
    mut x: OMatrix<f64, D, D>,
    mut y: OMatrix<f64, D, D>,
) -> OMatrix<f64, D, D>
where
    DefaultAllocator: Allocator<D, D>,
{
    let n = x.nrows();
    for i in 0..n {
        // the active part of row i: X[i, i..n] and Y[i, ..]
        let norm2 = (i..n).map(|j| x[(i, j)].powi(2)).sum::<f64>()
            + (0..n).map(|j| y[(i, j)].powi(2)).sum::<f64>();
        if norm2 == 0.0 {
            continue;
        }
        let head = x[(i, i)];
        let alpha = if head >= 0.0 {
            -norm2.sqrt()
        } else {
            norm2.sqrt()
        };
        // u = v − α e₁, uᵀu = 2(‖v‖² − α v₀)
        let u0 = head - alpha;
        let utu = 2.0 * (norm2 - alpha * head);
        if utu == 0.0 {
            continue;
        }
        for r in i..n {
            let dot = x[(r, i)] * u0
                + ((i + 1)..n).map(|j| x[(r, j)] * x[(i, j)]).sum::<f64>()
                + (0..n).map(|j| y[(r, j)] * y[(i, j)]).sum::<f64>();
            let f = 2.0 * dot / utu;
            if r == i {
                continue;
            }
            x[(r, i)] -= f * u0;
            for j in (i + 1)..n {
                x[(r, j)] -= f * x[(i, j)];
            }
            for j in 0..n {
                y[(r, j)] -= f * y[(i, j)];
            }
        }
        // row i itself becomes α e₁
        x[(i, i)] = alpha;
        for j in (i + 1)..n {
            x[(i, j)] = 0.0;
        }
        for j in 0..n {
            y[(i, j)] = 0.0;
        }
    }
    x
}
