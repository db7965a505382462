//! The belief: a Gaussian over a state of any nalgebra dimension.

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DefaultAllocator, Dim, OMatrix, OVector};
use steer_framework::Gaussian;

use super::psd::check_definiteness;
use super::{Correction, Factor, InferenceError, Moments, correct};

/// A Gaussian belief `N(mean, cov)`: `Belief<Const<N>>` for the estimators' fixed sizes (the
/// framework's `Gaussian<N>` converts both ways), `Belief<Dyn>` for observed control's augmented
/// state `[x; u]`.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use steer_observers::inference::{Belief, Factor};
/// let mut b = Belief::new(DVector::zeros(2), DMatrix::identity(2, 2))?;
/// let f = Factor::new(DVector::from_vec(vec![1.0]), DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
///     DMatrix::identity(1, 1))?;
/// b.correct(&f, None)?;
/// assert!((b.mean[0] - 0.5).abs() < 1e-15 && (b.cov[(0, 0)] - 0.5).abs() < 1e-15);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Belief<D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// Mean.
    pub mean: OVector<f64, D>,
    /// Covariance (symmetric positive semidefinite).
    pub cov: OMatrix<f64, D, D>,
}

impl<D: Dim> Belief<D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// A belief, checked: matching sizes, a finite mean, a finite positive semidefinite
    /// covariance.
    ///
    /// # Errors
    /// [`InferenceError::SizeMismatch`], [`InferenceError::NonFinite`] or
    /// [`InferenceError::LostDefiniteness`].
    pub fn new(mean: OVector<f64, D>, cov: OMatrix<f64, D, D>) -> Result<Self, InferenceError> {
        if cov.shape() != (mean.len(), mean.len()) {
            return Err(InferenceError::SizeMismatch {
                what: "belief",
                expected: format!("a {0}×{0} covariance", mean.len()),
                got: format!("{}×{}", cov.nrows(), cov.ncols()),
            });
        }
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(InferenceError::NonFinite { what: "mean" });
        }
        check_definiteness(&cov, "covariance")?;
        Ok(Self { mean, cov })
    }

    /// The Joseph-form correction ([`correct`]) of this belief.
    ///
    /// # Errors
    /// As [`correct`]; on error the belief is unchanged.
    pub fn correct<M: Dim>(
        &mut self,
        factor: &Factor<D, M>,
        gate: Option<f64>,
    ) -> Result<Correction<D, M>, InferenceError>
    where
        DefaultAllocator: Allocator<M> + Allocator<M, M> + Allocator<M, D> + Allocator<D, M>,
    {
        correct(&mut self.mean, &mut self.cov, factor, gate)
    }

    /// The belief as the borrowed moments [`super::rts_step`] takes.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix1, Vector1};
    /// use steer_observers::inference::Belief;
    /// let b = Belief::new(Vector1::new(2.0), Matrix1::new(3.0))?;
    /// assert_eq!(b.moments().mean[0], 2.0);
    /// # Ok::<(), steer_observers::inference::InferenceError>(())
    /// ```
    pub fn moments(&self) -> Moments<'_, D> {
        Moments {
            mean: &self.mean,
            cov: &self.cov,
        }
    }
}

impl<const N: usize> Belief<Const<N>> {
    /// The belief of a `Gaussian`, checked as [`Belief::new`] checks.
    ///
    /// # Errors
    /// As [`Belief::new`].
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix1, Vector1};
    /// use steer_framework::Gaussian;
    /// use steer_observers::inference::Belief;
    /// let g = Gaussian { mean: Vector1::new(f64::NAN), cov: Matrix1::new(1.0) };
    /// assert!(Belief::from_gaussian_checked(&g).is_err());
    /// ```
    pub fn from_gaussian_checked(g: &Gaussian<N>) -> Result<Self, InferenceError> {
        Self::new(g.mean, g.cov)
    }
}

impl<const N: usize> From<Gaussian<N>> for Belief<Const<N>> {
    fn from(g: Gaussian<N>) -> Self {
        Self {
            mean: g.mean,
            cov: g.cov,
        }
    }
}

impl<const N: usize> From<Belief<Const<N>>> for Gaussian<N> {
    fn from(b: Belief<Const<N>>) -> Self {
        Self {
            mean: b.mean,
            cov: b.cov,
        }
    }
}
