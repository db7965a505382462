//! Symmetric positive (semi)definite matrices: the definiteness check every operation ends with,
//! square roots and pseudo-inverses.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DMatrix, DVector, DefaultAllocator, Dim, OMatrix, SymmetricEigen};

use super::InferenceError;

/// Relative tolerance of the definiteness check: a covariance whose smallest eigenvalue is below
/// `−DEFINITENESS_TOLERANCE · max|P|` has lost positive semidefiniteness (docs/decisions/0010).
pub const DEFINITENESS_TOLERANCE: f64 = 1e-9;

/// Replaces `m` by its symmetric part `(m + mᵀ)/2`.
pub(crate) fn symmetrize<D: Dim>(m: &mut OMatrix<f64, D, D>)
where
    DefaultAllocator: Allocator<D, D>,
{
    let n = m.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// Checks that a covariance is finite and symmetric positive semidefinite within
/// [`DEFINITENESS_TOLERANCE`]: one factorization of `P + tol·max|Pᵢᵢ|·I`, then, only when that
/// fails, the same with `tol·max|P|` and the smallest eigenvalue, for the error.
///
/// The first, cheap factorization is shifted by the largest diagonal entry, which bounds every
/// entry of a semidefinite matrix. Its shift is never larger than the full test's, so every
/// covariance it accepts the full test accepts too; what it refuses goes to the full test
/// (docs/decisions/0010).
///
/// # Errors
/// [`InferenceError::NonFinite`], or [`InferenceError::LostDefiniteness`] with the smallest
/// eigenvalue.
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::check_definiteness;
/// assert!(check_definiteness(&Matrix2::new(1.0, 0.0, 0.0, 0.0), "P").is_ok()); // singular is fine
/// assert!(check_definiteness(&Matrix2::new(1.0, 2.0, 2.0, 1.0), "P").is_err()); // eigenvalue −1
/// ```
pub fn check_definiteness<D: Dim>(
    cov: &OMatrix<f64, D, D>,
    which: &'static str,
) -> Result<(), InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    // independent tests (no early exit), so the loop has no dependency chain
    if !cov.iter().fold(true, |finite, v| finite & v.is_finite()) {
        return Err(InferenceError::NonFinite { what: which });
    }
    let diagonal_scale = (0..cov.nrows()).fold(0.0_f64, |s, i| s.max(cov[(i, i)].abs()));
    if diagonal_scale > 0.0
        && shifted_cholesky_succeeds(cov, DEFINITENESS_TOLERANCE * diagonal_scale)
    {
        return Ok(());
    }
    let scale = cov.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
    if scale == 0.0 || shifted_cholesky_succeeds(cov, DEFINITENESS_TOLERANCE * scale) {
        return Ok(());
    }
    let eig = symmetric_eigen(&to_dynamic(cov), which)?;
    let min_eigenvalue = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if min_eigenvalue >= -DEFINITENESS_TOLERANCE * scale {
        // the shifted factorization failed at round-off level only
        return Ok(());
    }
    Err(InferenceError::LostDefiniteness {
        which,
        min_eigenvalue,
        scale,
    })
}

/// Whether `m + shift·I` is positive definite (read from its lower triangle): Gaussian
/// elimination of the lower triangle without square roots (the pivots are `LDLᵀ`'s `D`),
/// allocation-free, the test behind [`check_definiteness`].
fn shifted_cholesky_succeeds<D: Dim>(m: &OMatrix<f64, D, D>, shift: f64) -> bool
where
    DefaultAllocator: Allocator<D, D>,
{
    let n = m.nrows();
    let mut a = m.clone();
    for k in 0..n {
        let pivot = a[(k, k)] + shift;
        if pivot.is_nan() || pivot <= 0.0 {
            return false;
        }
        let inv = 1.0 / pivot;
        for j in (k + 1)..n {
            let l = a[(j, k)] * inv;
            for i in j..n {
                a[(i, j)] -= a[(i, k)] * l;
            }
        }
    }
    true
}

/// The symmetric eigen-decomposition with a bounded iteration count (nalgebra's default
/// iterates without limit).
pub(crate) fn symmetric_eigen(
    m: &DMatrix<f64>,
    which: &'static str,
) -> Result<SymmetricEigen<f64, nalgebra::Dyn>, InferenceError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(InferenceError::NonFinite { what: which });
    }
    let sym = (m + m.transpose()) * 0.5;
    SymmetricEigen::try_new(sym, f64::EPSILON, 10_000)
        .ok_or(InferenceError::NoConvergence { which })
}

pub(crate) fn to_dynamic<R: Dim, C: Dim>(m: &OMatrix<f64, R, C>) -> DMatrix<f64>
where
    DefaultAllocator: Allocator<R, C>,
{
    DMatrix::from_column_slice(m.nrows(), m.ncols(), m.as_slice())
}

pub(crate) fn from_dynamic<R: Dim, C: Dim>(m: &DMatrix<f64>, rows: R, cols: C) -> OMatrix<f64, R, C>
where
    DefaultAllocator: Allocator<R, C>,
{
    OMatrix::<f64, R, C>::from_iterator_generic(rows, cols, m.iter().copied())
}

/// A square root `L` with `L Lᵀ = P` of a symmetric positive semidefinite covariance: the
/// Cholesky factor when `P` is definite, otherwise `V √Λ` from its eigen-decomposition
/// (eigenvalues within the definiteness tolerance of zero count as zero; below it is an error,
/// never a silent clamp).
///
/// # Errors
/// As [`check_definiteness`].
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::psd_square_root;
/// let p = Matrix2::new(4.0, 2.0, 2.0, 1.0); // singular
/// let l = psd_square_root(&p, "P")?;
/// assert!((l * l.transpose() - p).amax() < 1e-12);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn psd_square_root<D: Dim>(
    cov: &OMatrix<f64, D, D>,
    which: &'static str,
) -> Result<OMatrix<f64, D, D>, InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    if let Some(chol) = Cholesky::new(cov.clone()) {
        return Ok(chol.unpack());
    }
    check_definiteness(cov, which)?;
    let root = eigen_square_root(&to_dynamic(cov), which)?;
    let (r, c) = cov.shape_generic();
    Ok(from_dynamic(&root, r, c))
}

/// The principal (symmetric) square root `V √Λ Vᵀ` of a symmetric positive semidefinite
/// covariance: the one square root that does not depend on the order of the states, used where
/// sigma points must not (observed control's UKF backend, docs/decisions/0010). Costs an
/// eigen-decomposition; [`psd_square_root`] is the fast (Cholesky) choice.
///
/// # Errors
/// As [`check_definiteness`].
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::principal_square_root;
/// let p = Matrix2::new(4.0, 2.0, 2.0, 2.0);
/// let l = principal_square_root(&p, "P")?;
/// assert!((l * l - p).amax() < 1e-12 && (l - l.transpose()).amax() < 1e-15);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn principal_square_root<D: Dim>(
    cov: &OMatrix<f64, D, D>,
    which: &'static str,
) -> Result<OMatrix<f64, D, D>, InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    check_definiteness(cov, which)?;
    let root = eigen_principal_root(&to_dynamic(cov), which)?;
    let (r, c) = cov.shape_generic();
    let mut root = from_dynamic(&root, r, c);
    symmetrize(&mut root);
    Ok(root)
}

/// `V f(Λ)` and, with `symmetric`, `V f(Λ) Vᵀ` of the symmetric part of `m` (run-time sized:
/// generic callers' allocator bounds hide nalgebra's `Dyn` implementations).
fn eigen_map(
    m: &DMatrix<f64>,
    which: &'static str,
    f: impl Fn(f64, f64) -> f64,
    symmetric: bool,
) -> Result<DMatrix<f64>, InferenceError> {
    let eig = symmetric_eigen(m, which)?;
    let max = eig.eigenvalues.iter().fold(0.0_f64, |a, l| a.max(l.abs()));
    let mapped = DVector::from_iterator(
        eig.eigenvalues.len(),
        eig.eigenvalues.iter().map(|&l| f(l, max)),
    );
    let vf = &eig.eigenvectors * DMatrix::from_diagonal(&mapped);
    Ok(if symmetric {
        vf * eig.eigenvectors.transpose()
    } else {
        vf
    })
}

/// `V √Λ Vᵀ` (negative round-off eigenvalues count as zero).
fn eigen_principal_root(
    m: &DMatrix<f64>,
    which: &'static str,
) -> Result<DMatrix<f64>, InferenceError> {
    eigen_map(m, which, |l, _| l.max(0.0).sqrt(), true)
}

/// `V √Λ`.
fn eigen_square_root(
    m: &DMatrix<f64>,
    which: &'static str,
) -> Result<DMatrix<f64>, InferenceError> {
    eigen_map(m, which, |l, _| l.max(0.0).sqrt(), false)
}

/// The Moore–Penrose pseudo-inverse of a symmetric PSD matrix; eigenvalues below
/// `1e-12 · λ_max` count as zero.
fn eigen_pseudo_inverse(
    m: &DMatrix<f64>,
    which: &'static str,
) -> Result<DMatrix<f64>, InferenceError> {
    eigen_map(
        m,
        which,
        |l, max| if l > 1e-12 * max { 1.0 / l } else { 0.0 },
        true,
    )
}

/// Solves `X P = B` for `X` with `P` symmetric positive semidefinite: by Cholesky when `P` is
/// definite (returns `false`), otherwise with the Moore–Penrose pseudo-inverse from the
/// eigen-decomposition, eigenvalues below `1e-12 · λ_max` counting as zero (returns `true`).
/// The pseudo-inverse is exact when the rows of `B` lie in the range of `P`, as smoother gains'
/// cross-covariances do.
pub(crate) fn right_solve_psd<R: Dim, D: Dim>(
    b: &OMatrix<f64, R, D>,
    p: &OMatrix<f64, D, D>,
    which: &'static str,
) -> Result<(OMatrix<f64, R, D>, bool), InferenceError>
where
    DefaultAllocator: Allocator<R, D> + Allocator<D, R> + Allocator<D, D>,
{
    if let Some(chol) = Cholesky::new(p.clone()) {
        // X P = B  ⇔  P Xᵀ = Bᵀ
        return Ok((chol.solve(&b.transpose()).transpose(), false));
    }
    check_definiteness(p, which)?;
    let x = to_dynamic(b) * eigen_pseudo_inverse(&to_dynamic(p), which)?;
    let (r, c) = b.shape_generic();
    Ok((from_dynamic(&x, r, c), true))
}
