//! Gaussian beliefs `N(mean, cov)` and covariance checks and repairs.

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::CovarianceError;

/// A multivariate normal distribution with mean and covariance.
///
/// Construction validates: finite entries, symmetry (to `1e-9` relative), positive
/// semidefiniteness. Serializes to JSON as `{"mean": [...], "cov": [...]}` (column-major);
/// reading it back goes through the same checks as [`Gaussian::new`].
///
/// # Example
/// ```
/// use nalgebra::{SMatrix, SVector};
/// use steer_framework::Gaussian;
/// let g = Gaussian::new(SVector::from([1.0, 2.0]), SMatrix::<f64, 2, 2>::from_diagonal_element(4.0))?;
/// assert_eq!(g.std_dev()[1], 2.0);
/// // log density at the mean: -ln(2π · sqrt(det Σ)) = -ln(2π · 4)
/// let lp = g.log_pdf(&SVector::from([1.0, 2.0]))?;
/// assert!((lp + (2.0 * std::f64::consts::PI * 4.0).ln()).abs() < 1e-12);
/// # Ok::<(), steer_framework::CovarianceError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GaussianFields<N>")]
pub struct Gaussian<const N: usize> {
    /// Mean.
    pub mean: SVector<f64, N>,
    /// Covariance (symmetric positive semidefinite).
    pub cov: SMatrix<f64, N, N>,
}

/// A Gaussian as read, before [`Gaussian::new`] checks it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GaussianFields<const N: usize> {
    mean: SVector<f64, N>,
    cov: SMatrix<f64, N, N>,
}

impl<const N: usize> TryFrom<GaussianFields<N>> for Gaussian<N> {
    type Error = CovarianceError;
    fn try_from(g: GaussianFields<N>) -> Result<Self, CovarianceError> {
        Self::new(g.mean, g.cov)
    }
}

/// What [`make_symmetric_psd`] changed, so that a repair is never silent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CovarianceRepair {
    /// Largest `|P − Pᵀ|` entry before symmetrization.
    pub asymmetry: f64,
    /// Smallest eigenvalue before clipping.
    pub min_eigenvalue: f64,
    /// Number of eigenvalues raised to the floor.
    pub clipped: usize,
}

impl CovarianceRepair {
    /// Whether anything beyond round-off was changed (eigenvalues clipped).
    ///
    /// # Example
    /// ```
    /// use steer_framework::CovarianceRepair;
    /// assert!(!CovarianceRepair { asymmetry: 1e-18, min_eigenvalue: 1.0, clipped: 0 }.changed());
    /// ```
    pub fn changed(&self) -> bool {
        self.clipped > 0
    }
}

/// Eigen-decomposition of a symmetric matrix (through a dynamic matrix: nalgebra's static
/// `symmetric_eigen` needs a `DimSub` bound that const-generic code cannot name). Off the hot path.
fn symmetric_eigen<const N: usize>(
    m: &SMatrix<f64, N, N>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let eig = nalgebra::DMatrix::from_column_slice(N, N, m.as_slice()).symmetric_eigen();
    (
        SVector::<f64, N>::from_column_slice(eig.eigenvalues.as_slice()),
        SMatrix::<f64, N, N>::from_column_slice(eig.eigenvectors.as_slice()),
    )
}

/// The smallest eigenvalue of a symmetric matrix (`+∞` for `N = 0`).
///
/// # Example
/// ```
/// use nalgebra::SMatrix;
/// use steer_framework::gaussian::min_eigenvalue;
/// assert!((min_eigenvalue(&SMatrix::<f64, 2, 2>::new(2.0, 1.0, 1.0, 2.0)) - 1.0).abs() < 1e-12);
/// ```
pub fn min_eigenvalue<const N: usize>(m: &SMatrix<f64, N, N>) -> f64 {
    symmetric_eigen(m)
        .0
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

fn check_finite<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::RawStorage<f64, R, C>>(
    m: &nalgebra::Matrix<f64, R, C, S>,
    which: &'static str,
) -> Result<(), CovarianceError> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(CovarianceError::NonFinite {
                    which,
                    row: i,
                    col: j,
                });
            }
        }
    }
    Ok(())
}

fn to_dynamic<const N: usize>(m: &SMatrix<f64, N, N>) -> DMatrix<f64> {
    DMatrix::from_column_slice(N, N, m.as_slice())
}

/// Checks that `p` is a finite, symmetric (to `1e-9` relative) positive semidefinite matrix.
///
/// # Errors
/// [`CovarianceError`] naming the problem and the matrix (`which`).
///
/// # Example
/// ```
/// use nalgebra::SMatrix;
/// use steer_framework::gaussian::validate_covariance;
/// let p = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0); // eigenvalues 3, -1
/// assert!(validate_covariance(&p, "P0").is_err());
/// ```
pub fn validate_covariance<const N: usize>(
    p: &SMatrix<f64, N, N>,
    which: &'static str,
) -> Result<(), CovarianceError> {
    check_finite(p, which)?;
    validate_dynamic_covariance(&to_dynamic(p), which)
}

/// [`validate_covariance`] for a square matrix of run-time size (e.g. a sensor's `R`).
///
/// # Errors
/// [`CovarianceError`] naming the problem and the matrix (`which`).
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use steer_framework::gaussian::validate_dynamic_covariance;
/// assert!(validate_dynamic_covariance(&DMatrix::identity(3, 3), "R").is_ok());
/// assert!(validate_dynamic_covariance(&DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.4, 1.0]), "R").is_err());
/// ```
pub fn validate_dynamic_covariance(
    p: &DMatrix<f64>,
    which: &'static str,
) -> Result<(), CovarianceError> {
    check_finite(p, which)?;
    let n = p.nrows().min(p.ncols());
    let scale = p.amax().max(f64::MIN_POSITIVE);
    let mut worst = (0.0, 0, 0);
    for i in 0..n {
        for j in (i + 1)..n {
            let d = (p[(i, j)] - p[(j, i)]).abs();
            if d > worst.0 {
                worst = (d, i, j);
            }
        }
    }
    if worst.0 > 1e-9 * scale {
        return Err(CovarianceError::NotSymmetric {
            which,
            row: worst.1,
            col: worst.2,
            diff: worst.0,
        });
    }
    if n == 0 {
        return Ok(());
    }
    let min = ((p + p.transpose()) * 0.5).symmetric_eigenvalues().min();
    if min < -1e-12 * scale {
        return Err(CovarianceError::NotPositiveDefinite {
            which,
            min_eigenvalue: min,
        });
    }
    Ok(())
}

/// Symmetrizes `p` and raises eigenvalues below `floor` to `floor`, reporting what changed.
///
/// # Errors
/// [`CovarianceError::NonFinite`] if `p` has a NaN or infinite entry (nothing to repair).
///
/// # Example
/// ```
/// use nalgebra::SMatrix;
/// use steer_framework::gaussian::make_symmetric_psd;
/// let mut p = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0);
/// let repair = make_symmetric_psd(&mut p, 0.0)?;
/// assert_eq!(repair.clipped, 1);
/// assert!((repair.min_eigenvalue + 1.0).abs() < 1e-12);
/// assert!(steer_framework::gaussian::min_eigenvalue(&p) > -1e-12);
/// # Ok::<(), steer_framework::CovarianceError>(())
/// ```
pub fn make_symmetric_psd<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    floor: f64,
) -> Result<CovarianceRepair, CovarianceError> {
    let mut d = to_dynamic(p);
    let repair = make_dynamic_symmetric_psd(&mut d, floor)?;
    *p = SMatrix::from_column_slice(d.as_slice());
    Ok(repair)
}

/// [`make_symmetric_psd`] for a square matrix of run-time size.
///
/// # Errors
/// [`CovarianceError::NonFinite`] if `p` has a NaN or infinite entry.
///
/// # Example
/// ```
/// use nalgebra::DMatrix;
/// use steer_framework::gaussian::make_dynamic_symmetric_psd;
/// let mut r = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
/// assert_eq!(make_dynamic_symmetric_psd(&mut r, 1e-6)?.clipped, 1);
/// assert!(r.symmetric_eigenvalues().min() > 0.0);
/// # Ok::<(), steer_framework::CovarianceError>(())
/// ```
pub fn make_dynamic_symmetric_psd(
    p: &mut DMatrix<f64>,
    floor: f64,
) -> Result<CovarianceRepair, CovarianceError> {
    check_finite(p, "covariance")?;
    let asymmetry = (&*p - p.transpose()).amax();
    let sym = (&*p + p.transpose()) * 0.5;
    let eig = sym.clone().symmetric_eigen();
    let min_eigenvalue = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let clipped = eig.eigenvalues.iter().filter(|&&l| l < floor).count();
    if clipped == 0 {
        *p = sym;
    } else {
        let lambda = eig.eigenvalues.map(|l| l.max(floor));
        let v = &eig.eigenvectors;
        let repaired = v * DMatrix::from_diagonal(&lambda) * v.transpose();
        *p = (&repaired + repaired.transpose()) * 0.5;
    }
    Ok(CovarianceRepair {
        asymmetry,
        min_eigenvalue,
        clipped,
    })
}

impl<const N: usize> Gaussian<N> {
    /// A validated Gaussian.
    ///
    /// # Errors
    /// [`CovarianceError`] for a non-finite mean or an invalid covariance.
    pub fn new(mean: SVector<f64, N>, cov: SMatrix<f64, N, N>) -> Result<Self, CovarianceError> {
        check_finite(&mean, "mean")?;
        validate_covariance(&cov, "covariance")?;
        Ok(Self { mean, cov })
    }

    /// A Gaussian with independent components of the given standard deviations.
    ///
    /// # Errors
    /// [`CovarianceError`] for non-finite entries.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_framework::Gaussian;
    /// let g = Gaussian::from_std_devs(SVector::from([0.0, 0.0]), SVector::from([1.0, 3.0]))?;
    /// assert_eq!(g.cov[(1, 1)], 9.0);
    /// # Ok::<(), steer_framework::CovarianceError>(())
    /// ```
    pub fn from_std_devs(
        mean: SVector<f64, N>,
        std: SVector<f64, N>,
    ) -> Result<Self, CovarianceError> {
        Self::new(mean, SMatrix::from_diagonal(&std.component_mul(&std)))
    }

    /// Standard deviations (square roots of the diagonal).
    pub fn std_dev(&self) -> SVector<f64, N> {
        self.cov.diagonal().map(|v| v.max(0.0).sqrt())
    }

    /// Natural-log density at `x`.
    ///
    /// # Errors
    /// [`CovarianceError::NotPositiveDefinite`] when the covariance is singular.
    pub fn log_pdf(&self, x: &SVector<f64, N>) -> Result<f64, CovarianceError> {
        let chol = self
            .cov
            .cholesky()
            .ok_or(CovarianceError::NotPositiveDefinite {
                which: "covariance",
                min_eigenvalue: min_eigenvalue(&self.cov),
            })?;
        let r = x - self.mean;
        let z = chol
            .l()
            .solve_lower_triangular(&r)
            .unwrap_or_else(SVector::zeros);
        let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        Ok(-0.5 * (z.dot(&z) + log_det + N as f64 * (2.0 * std::f64::consts::PI).ln()))
    }

    /// Maps standard-normal draws `z` to a sample `mean + L z` (`L Lᵀ = cov`, Cholesky, or the
    /// eigen square root when the covariance is only semidefinite). Bring your own seeded RNG.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{SMatrix, SVector};
    /// use steer_framework::Gaussian;
    /// let g = Gaussian::new(SVector::from([1.0, 0.0]), SMatrix::<f64, 2, 2>::from_diagonal_element(4.0))?;
    /// let s = g.sample_from_standard_normal(&SVector::from([1.0, -1.0]));
    /// assert!((s[0] - 3.0).abs() < 1e-12 && (s[1] + 2.0).abs() < 1e-12);
    /// # Ok::<(), steer_framework::CovarianceError>(())
    /// ```
    pub fn sample_from_standard_normal(&self, z: &SVector<f64, N>) -> SVector<f64, N> {
        match self.cov.cholesky() {
            Some(chol) => self.mean + chol.l() * z,
            None => {
                let (values, vectors) = symmetric_eigen(&self.cov);
                let root = vectors
                    * SMatrix::<f64, N, N>::from_diagonal(&values.map(|l| l.max(0.0).sqrt()));
                self.mean + root * z
            }
        }
    }
}
