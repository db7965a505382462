//! Factors and the Joseph-form correction: the one Kalman update of the estimators and of
//! observed control.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DefaultAllocator, Dim, OMatrix, OVector};

use super::InferenceError;
use super::memo::{CorrectionMemo, CorrectionOutputs, PredictionMemo, keep};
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
    correct_with(mean, cov, factor, gate, None)
}

/// [`correct`], reusing the covariance part of `memo`'s last correction when `P`, `H` and `R`
/// are the same to the bit (a linear time-invariant model at its steady state), and keeping this
/// one's in `memo` otherwise ([`CorrectionMemo`]). The result is [`correct`]'s to the bit.
///
/// # Errors
/// As [`correct`].
///
/// # Example
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Vector1, Vector2, Matrix2};
/// use steer_observers::inference::{correct_reusing, CorrectionMemo, Factor};
/// let factor = Factor::new(Vector1::new(1.0), Matrix1x2::new(1.0, 0.0), Matrix1::new(1.0))?;
/// let mut memo = CorrectionMemo::default();
/// let (mut mean, mut cov) = (Vector2::zeros(), Matrix2::identity());
/// correct_reusing(&mut mean, &mut cov, &factor, None, &mut memo)?;
/// let (mut again, mut cov_again) = (Vector2::zeros(), Matrix2::identity());
/// correct_reusing(&mut again, &mut cov_again, &factor, None, &mut memo)?; // P, H, R repeat
/// assert_eq!((memo.reuses(), again, cov_again), (1, mean, cov));
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn correct_reusing<D: Dim, M: Dim>(
    mean: &mut OVector<f64, D>,
    cov: &mut OMatrix<f64, D, D>,
    factor: &Factor<D, M>,
    gate: Option<f64>,
    memo: &mut CorrectionMemo,
) -> Result<Correction<D, M>, InferenceError>
where
    DefaultAllocator: Allocator<D>
        + Allocator<D, D>
        + Allocator<M>
        + Allocator<M, M>
        + Allocator<M, D>
        + Allocator<D, M>,
{
    correct_with(mean, cov, factor, gate, Some(memo))
}

/// The Joseph form `(I − KH) P (I − KH)ᵀ + K R Kᵀ`, symmetrized (not yet checked).
#[inline(always)]
fn joseph<D: Dim, M: Dim>(
    cov: &OMatrix<f64, D, D>,
    factor: &Factor<D, M>,
    gain: &OMatrix<f64, D, M>,
) -> OMatrix<f64, D, D>
where
    DefaultAllocator:
        Allocator<D, D> + Allocator<M> + Allocator<M, M> + Allocator<M, D> + Allocator<D, M>,
{
    let mut i_kh: OMatrix<f64, D, D> = -(gain * &factor.jacobian);
    for i in 0..cov.nrows() {
        i_kh[(i, i)] += 1.0;
    }
    let mut updated = &i_kh * cov * i_kh.transpose() + gain * &factor.noise * gain.transpose();
    symmetrize(&mut updated);
    updated
}

/// Stores a correction's covariance part in a memo's slot (one update in several while a memo
/// probes, so out of the way of the update itself).
#[cold]
fn keep_part<D: Dim, M: Dim>(
    kept: &mut CorrectionOutputs,
    pht: &OMatrix<f64, D, M>,
    innovation: &Cholesky<f64, M>,
    ln_det: f64,
    gain: &OMatrix<f64, D, M>,
) where
    DefaultAllocator: Allocator<D, M> + Allocator<M, M>,
{
    keep(&mut kept.pht, pht.as_slice());
    keep(
        &mut kept.innovation,
        innovation.clone().unpack_dirty().as_slice(),
    );
    kept.ln_det = ln_det;
    keep(&mut kept.gain, gain.as_slice());
    kept.updated.clear();
}

/// [`correct`] with or without a memo: the same operations in the same order either way.
#[inline(always)]
fn correct_with<D: Dim, M: Dim>(
    mean: &mut OVector<f64, D>,
    cov: &mut OMatrix<f64, D, D>,
    factor: &Factor<D, M>,
    gate: Option<f64>,
    mut memo: Option<&mut CorrectionMemo>,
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
    let (d, m) = (mean.shape_generic().0, factor.residual.shape_generic().0);
    let shape = (d.value(), m.value());
    let inputs = [
        cov.as_slice(),
        factor.jacobian.as_slice(),
        factor.noise.as_slice(),
    ];
    // the covariance part: from a stored update whose inputs are these to the bit, or computed
    // (and stored when the memo's policy says so); `slot` holds these inputs afterwards
    let mut slot = memo
        .as_deref_mut()
        .and_then(|memo| memo.ring.find(shape, inputs));
    let kept = memo
        .as_deref()
        .zip(slot)
        .and_then(|(memo, i)| memo.ring.value(i));
    let (pht, innovation, ln_det, gain);
    if let Some(kept) = kept {
        pht = OMatrix::<f64, D, M>::from_column_slice_generic(d, m, &kept.pht);
        innovation =
            Cholesky::pack_dirty(OMatrix::from_column_slice_generic(m, m, &kept.innovation));
        ln_det = kept.ln_det;
        gain = OMatrix::<f64, D, M>::from_column_slice_generic(d, m, &kept.gain);
    } else {
        let h = &factor.jacobian;
        pht = &*cov * h.transpose();
        let mut s = h * &pht + &factor.noise;
        symmetrize(&mut s);
        innovation = Cholesky::new(s).ok_or(InferenceError::NotPositiveDefinite {
            which: "innovation covariance",
        })?;
        ln_det = innovation.ln_determinant();
        gain = innovation.solve(&pht.transpose()).transpose();
        if let Some(memo) = memo.as_deref_mut() {
            slot = memo.ring.claim(shape, inputs);
            if let Some(kept) = slot.and_then(|i| memo.ring.value_mut(i)) {
                keep_part(kept, &pht, &innovation, ln_det, &gain);
            }
        }
    }
    let white = innovation.solve(&factor.residual);
    let nis = factor.residual.dot(&white);
    let log_likelihood = -0.5 * (nis + ln_det) + gaussian_constant(factor.residual.len());
    if !(nis.is_finite() && log_likelihood.is_finite()) {
        return Err(InferenceError::NonFinite { what: "innovation" });
    }
    let accepted = gate.is_none_or(|g| nis <= g);
    if accepted {
        let new_mean = &*mean + &pht * &white;
        let stored = memo
            .as_deref()
            .zip(slot)
            .and_then(|(memo, i)| memo.ring.value(i))
            .filter(|kept| kept.updated.len() == d.value() * d.value())
            .map(|kept| OMatrix::<f64, D, D>::from_column_slice_generic(d, d, &kept.updated));
        let reused = stored.is_some();
        let updated = stored.unwrap_or_else(|| joseph(cov, factor, &gain));
        if new_mean.iter().any(|v| !v.is_finite()) {
            return Err(InferenceError::NonFinite {
                what: "updated mean",
            });
        }
        if !reused {
            // a stored covariance passed this check when it was computed
            check_definiteness(&updated, "updated covariance")?;
            if let Some(kept) = memo.zip(slot).and_then(|(memo, i)| memo.ring.value_mut(i)) {
                keep(&mut kept.updated, updated.as_slice());
            }
        }
        *mean = new_mean;
        *cov = updated;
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

/// [`predict_covariance_and_cross`], reusing `memo`'s last prediction when `P`, `A` and `Q`
/// are the same to the bit, and keeping this one's in `memo` otherwise ([`PredictionMemo`]). The
/// result is [`predict_covariance_and_cross`]'s to the bit.
///
/// # Errors
/// As [`predict_covariance_and_cross`].
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::{predict_covariance_and_cross, predict_covariance_and_cross_reusing, PredictionMemo};
/// let (p, a, q) = (Matrix2::identity(), Matrix2::new(1.0, 0.1, 0.0, 1.0), Matrix2::identity() * 0.01);
/// let mut memo = PredictionMemo::default();
/// let fresh = predict_covariance_and_cross(&p, &a, &q)?;
/// for _ in 0..3 {
///     let kept = predict_covariance_and_cross_reusing(&p, &a, &q, &mut memo)?;
///     assert_eq!((kept.cov, kept.cross), (fresh.cov, fresh.cross));
/// }
/// assert_eq!(memo.reuses(), 2);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[inline]
pub fn predict_covariance_and_cross_reusing<D: Dim>(
    cov: &OMatrix<f64, D, D>,
    jacobian: &OMatrix<f64, D, D>,
    process_noise: &OMatrix<f64, D, D>,
    memo: &mut PredictionMemo,
) -> Result<PredictedCovariance<D>, InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    let d = cov.shape_generic().0;
    let shape = (d.value(), d.value());
    let inputs = [
        cov.as_slice(),
        jacobian.as_slice(),
        process_noise.as_slice(),
    ];
    let found = memo.ring.find(shape, inputs);
    if let Some(kept) = found.and_then(|i| memo.ring.value(i)) {
        return Ok(PredictedCovariance {
            cov: OMatrix::from_column_slice_generic(d, d, &kept.cov),
            cross: OMatrix::from_column_slice_generic(d, d, &kept.cross),
        });
    }
    predict_covariance_and_cross(cov, jacobian, process_noise).inspect(|predicted| {
        let slot = memo.ring.claim(shape, inputs);
        if let Some(kept) = slot.and_then(|i| memo.ring.value_mut(i)) {
            keep(&mut kept.cov, predicted.cov.as_slice());
            keep(&mut kept.cross, predicted.cross.as_slice());
        }
    })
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
