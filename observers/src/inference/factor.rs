//! Factors and the Joseph-form correction: the one Kalman update of the estimators and of
//! observed control.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DefaultAllocator, Dim, OMatrix, OVector};

use super::InferenceError;
use super::psd::{check_definiteness, symmetrize};

/// A linearized Gaussian factor on the state: the residual `r = y − ŷ` at the linearization
/// point, its Jacobian `H = ∂ŷ/∂x` and the noise covariance `R`. A sensor's linearization and an
/// observed-control objective's pseudo-measurement are both factors.
///
/// # Example
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Vector1, Vector2, Matrix2};
/// use steer_observers::inference::{correct, Factor};
/// // position measured 1.0 with variance 1 on a prior N(0, I): the posterior mean is 0.5
/// let factor = Factor::new(Vector1::new(1.0), Matrix1x2::new(1.0, 0.0), Matrix1::new(1.0))?;
/// let (mut mean, mut cov) = (Vector2::zeros(), Matrix2::identity());
/// let c = correct(&mut mean, &mut cov, &factor, None)?;
/// assert!((mean[0] - 0.5).abs() < 1e-15 && (cov[(0, 0)] - 0.5).abs() < 1e-15);
/// assert!((c.nis - 0.5).abs() < 1e-15);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Factor<D: Dim, M: Dim>
where
    DefaultAllocator: Allocator<M> + Allocator<M, D> + Allocator<M, M>,
{
    /// Residual `r = y − ŷ` (M).
    pub residual: OVector<f64, M>,
    /// Jacobian `H` (M × D).
    pub jacobian: OMatrix<f64, M, D>,
    /// Noise covariance `R` (M × M), symmetric positive semidefinite.
    pub noise: OMatrix<f64, M, M>,
}

impl<D: Dim, M: Dim> Factor<D, M>
where
    DefaultAllocator: Allocator<M> + Allocator<M, D> + Allocator<M, M>,
{
    /// A factor, with its sizes and values checked.
    ///
    /// # Errors
    /// [`InferenceError::SizeMismatch`] or [`InferenceError::NonFinite`].
    pub fn new(
        residual: OVector<f64, M>,
        jacobian: OMatrix<f64, M, D>,
        noise: OMatrix<f64, M, M>,
    ) -> Result<Self, InferenceError> {
        let f = Self {
            residual,
            jacobian,
            noise,
        };
        f.check(f.jacobian.ncols())?;
        Ok(f)
    }

    /// Checks a belief's matrix (`what`: its covariance or factor) against a mean of size `nx`,
    /// then the factor against that state.
    pub(crate) fn check_operands(
        &self,
        nx: usize,
        matrix: (usize, usize),
        what: &'static str,
    ) -> Result<(), InferenceError> {
        if matrix != (nx, nx) {
            return Err(InferenceError::SizeMismatch {
                what,
                expected: format!("{nx}×{nx}"),
                got: format!("{}×{}", matrix.0, matrix.1),
            });
        }
        self.check(nx)
    }

    /// Checks the shapes against a state of size `nx` and that every value is finite.
    pub(crate) fn check(&self, nx: usize) -> Result<(), InferenceError> {
        let m = self.residual.len();
        if self.jacobian.shape() != (m, nx) || self.noise.shape() != (m, m) {
            return Err(InferenceError::SizeMismatch {
                what: "factor",
                expected: format!("r {m}, H {m}×{nx}, R {m}×{m}"),
                got: format!(
                    "H {}×{}, R {}×{}",
                    self.jacobian.nrows(),
                    self.jacobian.ncols(),
                    self.noise.nrows(),
                    self.noise.ncols()
                ),
            });
        }
        let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
        if !finite(self.residual.as_slice()) {
            return Err(InferenceError::NonFinite { what: "residual" });
        }
        if !finite(self.jacobian.as_slice()) {
            return Err(InferenceError::NonFinite { what: "Jacobian" });
        }
        if !finite(self.noise.as_slice()) {
            return Err(InferenceError::NonFinite {
                what: "noise covariance",
            });
        }
        Ok(())
    }
}

/// What a correction computed: the innovation statistics, the gain and the factorized
/// innovation covariance `S = H P Hᵀ + R`.
///
/// # Example
/// Position measured 1.0 with variance 1 on a prior `N(0, I)`: `S = 2`, `K = [½, 0]ᵀ`:
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
/// use steer_observers::inference::{correct, Factor};
/// let factor = Factor::new(Vector1::new(1.0), Matrix1x2::new(1.0, 0.0), Matrix1::new(1.0))?;
/// let (mut mean, mut cov) = (Vector2::zeros(), Matrix2::identity());
/// let c = correct(&mut mean, &mut cov, &factor, None)?;
/// assert!(c.accepted && (c.gain[0] - 0.5).abs() < 1e-15 && c.gain[1].abs() < 1e-15);
/// assert!((c.innovation.l()[(0, 0)] - 2f64.sqrt()).abs() < 1e-15);
/// let expected = -0.5 * (0.5 + 2f64.ln() + (2.0 * std::f64::consts::PI).ln());
/// assert!((c.log_likelihood - expected).abs() < 1e-14);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Correction<D: Dim, M: Dim>
where
    DefaultAllocator: Allocator<D, M> + Allocator<M, M>,
{
    /// Normalized innovation squared `rᵀ S⁻¹ r`.
    pub nis: f64,
    /// Gaussian log-likelihood of the residual, `−½(rᵀS⁻¹r + ln det S + m ln 2π)`.
    pub log_likelihood: f64,
    /// False when the NIS gate rejected the factor (the belief was not changed).
    pub accepted: bool,
    /// The Kalman gain `K = P Hᵀ S⁻¹` (D × M).
    pub gain: OMatrix<f64, D, M>,
    /// The Cholesky factorization of `S`.
    pub innovation: Cholesky<f64, M>,
}

/// `−½ m ln 2π`.
pub(crate) fn gaussian_constant(m: usize) -> f64 {
    -0.5 * m as f64 * (2.0 * std::f64::consts::PI).ln()
}

/// The Kalman correction with one factor, Joseph form:
/// `x ← x + K r`, `P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ`, `K = P Hᵀ S⁻¹`, `S = H P Hᵀ + R`.
/// With `gate`, a factor whose NIS exceeds it leaves the belief unchanged. The updated
/// covariance is checked ([`check_definiteness`]); on any error the belief is unchanged.
///
/// # Errors
/// Size mismatches, non-finite values, an innovation covariance that is not positive definite,
/// or an updated covariance that lost its definiteness.
pub fn correct<D: Dim, M: Dim>(
    mean: &mut OVector<f64, D>,
    cov: &mut OMatrix<f64, D, D>,
    factor: &Factor<D, M>,
    gate: Option<f64>,
) -> Result<Correction<D, M>, InferenceError>
where
    DefaultAllocator: Allocator<D>
        + Allocator<D, D>
        + Allocator<M>
        + Allocator<M, M>
        + Allocator<M, D>
        + Allocator<D, M>,
{
    factor.check_operands(mean.len(), cov.shape(), "covariance")?;
    let h = &factor.jacobian;
    let pht = &*cov * h.transpose();
    let mut s = h * &pht + &factor.noise;
    symmetrize(&mut s);
    let innovation = Cholesky::new(s).ok_or(InferenceError::NotPositiveDefinite {
        which: "innovation covariance",
    })?;
    let white = innovation.solve(&factor.residual);
    let nis = factor.residual.dot(&white);
    let log_likelihood =
        -0.5 * (nis + innovation.ln_determinant()) + gaussian_constant(factor.residual.len());
    if !(nis.is_finite() && log_likelihood.is_finite()) {
        return Err(InferenceError::NonFinite { what: "innovation" });
    }
    let gain = innovation.solve(&pht.transpose()).transpose();
    let accepted = gate.is_none_or(|g| nis <= g);
    if accepted {
        let new_mean = &*mean + &pht * &white;
        let mut i_kh: OMatrix<f64, D, D> = -(&gain * h);
        for i in 0..mean.len() {
            i_kh[(i, i)] += 1.0;
        }
        let mut joseph =
            &i_kh * &*cov * i_kh.transpose() + &gain * &factor.noise * gain.transpose();
        symmetrize(&mut joseph);
        if new_mean.iter().any(|v| !v.is_finite()) {
            return Err(InferenceError::NonFinite {
                what: "updated mean",
            });
        }
        check_definiteness(&joseph, "updated covariance")?;
        *mean = new_mean;
        *cov = joseph;
    }
    Ok(Correction {
        nis,
        log_likelihood,
        accepted,
        gain,
        innovation,
    })
}

/// The linearized prediction of a covariance with its cross-covariance: `C = P Aᵀ` (the
/// smoothers' `Cov(x_k, x_{k+1})`) and `A C + Q`, symmetrized and checked. One product fewer
/// than [`predict_covariance`] followed by `P Aᵀ`: the cross-covariance is the prediction's
/// first factor.
///
/// # Errors
/// Non-finite values or a result that lost its definiteness.
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::predict_covariance_and_cross;
/// let a = Matrix2::new(1.0, 0.1, 0.0, 1.0);
/// let p = predict_covariance_and_cross(&Matrix2::identity(), &a, &(Matrix2::identity() * 0.01))?;
/// assert!((p.cov[(0, 0)] - 1.02).abs() < 1e-15 && (p.cov[(0, 1)] - 0.1).abs() < 1e-15);
/// assert_eq!(p.cross, a.transpose()); // P = I
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn predict_covariance_and_cross<D: Dim>(
    cov: &OMatrix<f64, D, D>,
    jacobian: &OMatrix<f64, D, D>,
    process_noise: &OMatrix<f64, D, D>,
) -> Result<PredictedCovariance<D>, InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    let cross = cov * jacobian.transpose();
    let mut p = jacobian * &cross + process_noise;
    symmetrize(&mut p);
    check_definiteness(&p, "predicted covariance")?;
    Ok(PredictedCovariance { cov: p, cross })
}

/// A predicted covariance with its cross-covariance ([`predict_covariance_and_cross`]).
///
/// # Example
/// ```
/// use nalgebra::Matrix1;
/// use steer_observers::inference::predict_covariance_and_cross;
/// let p = predict_covariance_and_cross(&Matrix1::new(2.0), &Matrix1::new(0.5), &Matrix1::new(1.0))?;
/// assert_eq!((p.cov[(0, 0)], p.cross[(0, 0)]), (1.5, 1.0)); // 0.5 · 2 · 0.5 + 1, 2 · 0.5
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone)]
pub struct PredictedCovariance<D: Dim>
where
    DefaultAllocator: Allocator<D, D>,
{
    /// `A P Aᵀ + Q`, symmetrized and checked.
    pub cov: OMatrix<f64, D, D>,
    /// `P Aᵀ`, the covariance of the state before and after the step.
    pub cross: OMatrix<f64, D, D>,
}

/// The linearized prediction of a covariance, `A P Aᵀ + Q`, symmetrized and checked.
///
/// # Errors
/// Non-finite values or a result that lost its definiteness.
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::predict_covariance;
/// let a = Matrix2::new(1.0, 0.1, 0.0, 1.0);
/// let p = predict_covariance(&Matrix2::identity(), &a, &(Matrix2::identity() * 0.01))?;
/// assert!((p[(0, 0)] - 1.02).abs() < 1e-15 && (p[(0, 1)] - 0.1).abs() < 1e-15);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn predict_covariance<D: Dim>(
    cov: &OMatrix<f64, D, D>,
    jacobian: &OMatrix<f64, D, D>,
    process_noise: &OMatrix<f64, D, D>,
) -> Result<OMatrix<f64, D, D>, InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    let mut p = jacobian * cov * jacobian.transpose() + process_noise;
    symmetrize(&mut p);
    check_definiteness(&p, "predicted covariance")?;
    Ok(p)
}
