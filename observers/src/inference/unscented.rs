//! The unscented transform: sigma points of a Gaussian, and the mean, covariance and
//! cross-covariance of their images under any function.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};
use serde::Serialize;

use super::psd::{psd_square_root, right_solve_psd, symmetrize};
use super::{Factor, InferenceError};

/// How sigma points are placed.
///
/// # Example
/// ```
/// use steer_observers::inference::SigmaRule;
/// let rule = SigmaRule::unscented(1.0, 2.0, 0.0)?;
/// assert_eq!(rule, SigmaRule::default());
/// assert!(SigmaRule::unscented(0.0, 2.0, 0.0).is_err());
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum SigmaRule {
    /// The scaled unscented transform (Julier; Wan & van der Merwe): `2n + 1` points at
    /// `m ± √(n + λ)` columns of `√P`, `λ = α²(n + κ) − n`, weights `W₀ᵐ = λ/(n + λ)`,
    /// `W₀ᶜ = W₀ᵐ + 1 − α² + β`, `Wᵢ = 1/(2(n + λ))`.
    Unscented {
        /// Spread α > 0.
        alpha: f64,
        /// Prior-knowledge parameter β (2 is optimal for Gaussians).
        beta: f64,
        /// Secondary scaling κ (`n + κ > 0`).
        kappa: f64,
    },
    /// The third-degree spherical–radial cubature rule (Arasaratnam & Haykin): `2n` points at
    /// `m ± √n` columns of `√P`, equal weights `1/(2n)`; no tuning, never a negative weight.
    Cubature,
}

impl Default for SigmaRule {
    /// `α = 1, β = 2, κ = 0`: points at `±√n` standard deviations, the centre weighted 2.
    fn default() -> Self {
        Self::Unscented {
            alpha: 1.0,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

impl SigmaRule {
    /// The scaled unscented rule, validated.
    ///
    /// # Errors
    /// [`InferenceError::Settings`] unless α > 0 and α, β, κ are finite.
    pub fn unscented(alpha: f64, beta: f64, kappa: f64) -> Result<Self, InferenceError> {
        if !(alpha.is_finite() && alpha > 0.0 && beta.is_finite() && kappa.is_finite()) {
            return Err(InferenceError::Settings {
                name: "sigma rule",
                why: format!(
                    "need finite α > 0, β and κ, got α = {alpha}, β = {beta}, κ = {kappa}"
                ),
            });
        }
        Ok(Self::Unscented { alpha, beta, kappa })
    }

    /// `(spread, centre mean weight, centre covariance weight, other weight, has centre)` for a
    /// state of size `n`.
    fn weights(&self, n: usize) -> Result<(f64, f64, f64, f64, bool), InferenceError> {
        let nf = n as f64;
        match *self {
            Self::Unscented { alpha, beta, kappa } => {
                let lambda = alpha * alpha * (nf + kappa) - nf;
                let c = nf + lambda;
                if c.is_nan() || c <= 0.0 {
                    return Err(InferenceError::Settings {
                        name: "sigma rule",
                        why: format!("n + λ = α²(n + κ) must be > 0, got {c} for n = {n}"),
                    });
                }
                let wm0 = lambda / c;
                Ok((
                    c.sqrt(),
                    wm0,
                    wm0 + 1.0 - alpha * alpha + beta,
                    0.5 / c,
                    true,
                ))
            }
            Self::Cubature => {
                if n == 0 {
                    return Err(InferenceError::Settings {
                        name: "sigma rule",
                        why: "the cubature rule needs a state of size ≥ 1".into(),
                    });
                }
                Ok((nf.sqrt(), 0.0, 0.0, 0.5 / nf, false))
            }
        }
    }
}

/// What a failed square root of the sigma points' covariance names.
const POINTS_COVARIANCE: &str = "covariance of the sigma points";

/// Sigma points of a Gaussian and their weights.
///
/// # Example
/// ```
/// use nalgebra::{Matrix2, Vector2};
/// use steer_observers::inference::{SigmaPoints, SigmaRule};
/// let sp = SigmaPoints::new(&Vector2::new(1.0, 0.0), &Matrix2::identity(), SigmaRule::default())?;
/// assert_eq!(sp.points.len(), 5);
/// // the transform of the identity returns the moments
/// let t = sp.transform(&sp.points)?;
/// assert!((t.mean[0] - 1.0).abs() < 1e-15 && (t.cov - Matrix2::identity()).amax() < 1e-14);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone)]
pub struct SigmaPoints<D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    /// The points: the mean first (unscented rule), then `m + c·√P eᵢ` and `m − c·√P eᵢ` in turn.
    pub points: Vec<OVector<f64, D>>,
    /// The mean weight of each point.
    pub mean_weights: Vec<f64>,
    /// The covariance weight of each point.
    pub cov_weights: Vec<f64>,
    /// The Gaussian's mean.
    pub mean: OVector<f64, D>,
}

/// The unscented estimate of `y = f(x)`: mean, covariance (without any added noise) and the
/// cross-covariance `Cov(x, y)`.
///
/// # Example
/// The transform of `y = 2x` is exact: `Cov(y) = 4P` and `Cov(x, y) = 2P`:
/// ```
/// use nalgebra::{Matrix2, Vector2};
/// use steer_observers::inference::{SigmaPoints, SigmaRule};
/// let p = Matrix2::new(2.0, 0.5, 0.5, 1.0);
/// let sp = SigmaPoints::new(&Vector2::new(1.0, -1.0), &p, SigmaRule::default())?;
/// let images: Vec<Vector2<f64>> = sp.points.iter().map(|x| x * 2.0).collect();
/// let t = sp.transform(&images)?;
/// assert!((t.mean - Vector2::new(2.0, -2.0)).amax() < 1e-12);
/// assert!((t.cov - p * 4.0).amax() < 1e-12 && (t.cross - p * 2.0).amax() < 1e-12);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone)]
pub struct UnscentedTransform<D: Dim, E: Dim>
where
    DefaultAllocator: Allocator<E> + Allocator<E, E> + Allocator<D, E>,
{
    /// Mean of `y`.
    pub mean: OVector<f64, E>,
    /// Covariance of `y`.
    pub cov: OMatrix<f64, E, E>,
    /// `Cov(x, y)` (D × E).
    pub cross: OMatrix<f64, D, E>,
}

impl<D: Dim> SigmaPoints<D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// The sigma points of `N(mean, cov)`; `cov` may be singular (its square root then comes
    /// from the eigen-decomposition) but not indefinite.
    ///
    /// # Errors
    /// Invalid rule for this size, or a covariance that is not positive semidefinite.
    pub fn new(
        mean: &OVector<f64, D>,
        cov: &OMatrix<f64, D, D>,
        rule: SigmaRule,
    ) -> Result<Self, InferenceError> {
        let root = psd_square_root(cov, POINTS_COVARIANCE)?;
        Self::from_square_root(mean, &root, rule)
    }

    /// [`SigmaPoints::new`] in place: the points of `N(mean, cov)` drawn into these, reusing
    /// their storage ([`SigmaPoints::redraw`]).
    ///
    /// # Errors
    /// As [`SigmaPoints::new`]; on an error the points are unchanged.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use steer_observers::inference::{SigmaPoints, SigmaRule};
    /// let (rule, cov) = (SigmaRule::Cubature, Matrix2::new(2.0, 0.3, 0.3, 1.0));
    /// let mut sp = SigmaPoints::new(&Vector2::zeros(), &Matrix2::identity(), rule)?;
    /// sp.redraw_from_covariance(&Vector2::new(0.5, 0.0), &cov, rule)?;
    /// assert_eq!(sp.points, SigmaPoints::new(&Vector2::new(0.5, 0.0), &cov, rule)?.points);
    /// # Ok::<(), steer_observers::inference::InferenceError>(())
    /// ```
    pub fn redraw_from_covariance(
        &mut self,
        mean: &OVector<f64, D>,
        cov: &OMatrix<f64, D, D>,
        rule: SigmaRule,
    ) -> Result<(), InferenceError> {
        let root = psd_square_root(cov, POINTS_COVARIANCE)?;
        self.redraw(mean, &root, rule)
    }

    /// The sigma points from a square root `L` (`L Lᵀ = P`) the caller already has (the
    /// square-root filters).
    ///
    /// # Errors
    /// Invalid rule for this size.
    ///
    /// # Example
    /// The cubature rule puts `2n` points at `m ± √n L eⱼ`:
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use steer_observers::inference::{SigmaPoints, SigmaRule};
    /// let root = Matrix2::new(2.0, 0.0, 0.0, 1.0); // P = diag(4, 1)
    /// let sp = SigmaPoints::from_square_root(&Vector2::new(1.0, 0.0), &root, SigmaRule::Cubature)?;
    /// assert_eq!(sp.points.len(), 4);
    /// assert!((sp.points[0][0] - (1.0 + 2.0 * 2f64.sqrt())).abs() < 1e-15);
    /// assert!((sp.points[3][1] + 2f64.sqrt()).abs() < 1e-15);
    /// assert!(sp.mean_weights.iter().all(|w| (w - 0.25).abs() < 1e-15));
    /// # Ok::<(), steer_observers::inference::InferenceError>(())
    /// ```
    pub fn from_square_root(
        mean: &OVector<f64, D>,
        root: &OMatrix<f64, D, D>,
        rule: SigmaRule,
    ) -> Result<Self, InferenceError> {
        // room for the unscented rule's 2n + 1 points (the cubature rule's 2n fit)
        let room = 2 * mean.len() + 1;
        let mut drawn = Self {
            points: Vec::with_capacity(room),
            mean_weights: Vec::with_capacity(room),
            cov_weights: Vec::with_capacity(room),
            mean: mean.clone(),
        };
        drawn.redraw(mean, root, rule)?;
        Ok(drawn)
    }

    /// Draws the sigma points of `N(mean, root rootᵀ)` into these, in place: the points and
    /// weights [`SigmaPoints::from_square_root`] returns, in storage that is reused, so a filter
    /// that keeps one set from step to step allocates nothing for it after the first step.
    ///
    /// # Errors
    /// As [`SigmaPoints::from_square_root`]; on an error the points are unchanged.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use steer_observers::inference::{SigmaPoints, SigmaRule};
    /// let rule = SigmaRule::default();
    /// let mut sp = SigmaPoints::from_square_root(&Vector2::zeros(), &Matrix2::identity(), rule)?;
    /// let root = Matrix2::new(2.0, 0.0, 0.5, 1.0);
    /// sp.redraw(&Vector2::new(1.0, -1.0), &root, rule)?;
    /// let fresh = SigmaPoints::from_square_root(&Vector2::new(1.0, -1.0), &root, rule)?;
    /// assert_eq!((&sp.points, &sp.mean_weights, &sp.mean), (&fresh.points, &fresh.mean_weights, &fresh.mean));
    /// # Ok::<(), steer_observers::inference::InferenceError>(())
    /// ```
    pub fn redraw(
        &mut self,
        mean: &OVector<f64, D>,
        root: &OMatrix<f64, D, D>,
        rule: SigmaRule,
    ) -> Result<(), InferenceError> {
        let n = mean.len();
        let (spread, wm0, wc0, wi, centre) = rule.weights(n)?;
        let count = 2 * n + usize::from(centre);
        // the weights: `wi` for every point, the centre's first
        for (weights, w0) in [(&mut self.mean_weights, wm0), (&mut self.cov_weights, wc0)] {
            weights.clear();
            weights.resize(count, wi);
            if centre && let Some(first) = weights.first_mut() {
                *first = w0;
            }
        }
        let points = &mut self.points;
        points.clear();
        points.reserve(count);
        if centre {
            points.push(mean.clone());
        }
        for j in 0..n {
            let c = root.column(j) * spread;
            points.push(mean + &c);
            points.push(mean - &c);
        }
        self.mean.clone_from(mean);
        Ok(())
    }

    /// The images `f(points[i])` in the points' order, into a vector of exactly their number
    /// (collecting `Result`s would grow one from empty); the first error ends it.
    ///
    /// # Errors
    /// The first error `f` returns.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use steer_observers::inference::{SigmaPoints, SigmaRule};
    /// let sp = SigmaPoints::new(&Vector2::new(1.0, 0.0), &Matrix2::identity(), SigmaRule::Cubature)?;
    /// let images = sp.images(|x| Ok::<_, String>(x * 2.0))?;
    /// assert_eq!(images.len(), 4);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn images<T, E>(
        &self,
        f: impl FnMut(&OVector<f64, D>) -> Result<T, E>,
    ) -> Result<Vec<T>, E> {
        let mut images = Vec::with_capacity(self.points.len());
        self.images_into(&mut images, f)?;
        Ok(images)
    }

    /// [`SigmaPoints::images`] into `images`, which is cleared first and whose storage is
    /// reused (a filter keeps one list from step to step).
    ///
    /// # Errors
    /// The first error `f` returns; `images` then holds the images before it.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use steer_observers::inference::{SigmaPoints, SigmaRule};
    /// let sp = SigmaPoints::new(&Vector2::new(1.0, 0.0), &Matrix2::identity(), SigmaRule::Cubature)?;
    /// let mut images = vec![Vector2::zeros(); 7];
    /// sp.images_into(&mut images, |x| Ok::<_, String>(x * 2.0))?;
    /// assert_eq!(images, sp.images(|x| Ok::<_, String>(x * 2.0))?);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn images_into<T, E>(
        &self,
        images: &mut Vec<T>,
        mut f: impl FnMut(&OVector<f64, D>) -> Result<T, E>,
    ) -> Result<(), E> {
        images.clear();
        images.reserve(self.points.len());
        for x in &self.points {
            images.push(f(x)?);
        }
        Ok(())
    }

    /// Combines the images `f(points[i])` into the transformed moments.
    ///
    /// # Errors
    /// [`InferenceError::SizeMismatch`] for a wrong number of images, or non-finite images.
    pub fn transform<E: Dim>(
        &self,
        images: &[OVector<f64, E>],
    ) -> Result<UnscentedTransform<D, E>, InferenceError>
    where
        DefaultAllocator: Allocator<E> + Allocator<E, E> + Allocator<D, E>,
    {
        let Some(first) = images.first() else {
            return Err(InferenceError::SizeMismatch {
                what: "sigma-point images",
                expected: format!("{}", self.points.len()),
                got: "0".into(),
            });
        };
        if images.len() != self.points.len() || images.iter().any(|y| y.len() != first.len()) {
            return Err(InferenceError::SizeMismatch {
                what: "sigma-point images",
                expected: format!("{} of size {}", self.points.len(), first.len()),
                got: format!("{}", images.len()),
            });
        }
        if images.iter().any(|y| y.iter().any(|v| !v.is_finite())) {
            return Err(InferenceError::NonFinite {
                what: "sigma-point image",
            });
        }
        let (e, _) = first.shape_generic();
        let (d, _) = self.mean.shape_generic();
        let mut mean = OVector::<f64, E>::zeros_generic(e, nalgebra::Const::<1>);
        for (y, w) in images.iter().zip(&self.mean_weights) {
            mean.axpy(*w, y, 1.0);
        }
        let mut cov = OMatrix::<f64, E, E>::zeros_generic(e, e);
        let mut cross = OMatrix::<f64, D, E>::zeros_generic(d, e);
        for ((x, y), w) in self.points.iter().zip(images).zip(&self.cov_weights) {
            let dy = y - &mean;
            let dx = x - &self.mean;
            cov.ger(*w, &dy, &dy, 1.0);
            cross.ger(*w, &dx, &dy, 1.0);
        }
        symmetrize(&mut cov);
        Ok(UnscentedTransform { mean, cov, cross })
    }
}

/// The statistically linearized factor of sigma-point `images` of a measurement `y` with noise
/// `R`: `H = Cᵀ P⁻¹` (C the points' cross-covariance with their images), noise
/// `R + P_yy − H P Hᵀ`, residual `y − ŷ`. Its correction has the unscented Kalman filter's
/// innovation covariance `P_yy + R` and gain `C (P_yy + R)⁻¹`.
///
/// # Errors
/// Sizes that disagree, non-finite images, or a covariance `P` that is not positive
/// semidefinite.
///
/// # Example
/// ```
/// use nalgebra::{Matrix1, Vector1};
/// use steer_observers::inference::{correct, statistical_factor, SigmaPoints, SigmaRule};
/// // y = x²: on N(1, 0.1) the unscented mean of y is 1.1 (exact for a quadratic)
/// let (mut m, mut p) = (Vector1::new(1.0), Matrix1::new(0.1));
/// let points = SigmaPoints::new(&m, &p, SigmaRule::default())?;
/// let images: Vec<Vector1<f64>> = points.points.iter().map(|x| Vector1::new(x[0] * x[0])).collect();
/// let f = statistical_factor(&points, &p, &images, &[1.2], Matrix1::new(0.01))?;
/// assert!((f.residual[0] - (1.2 - 1.1)).abs() < 1e-12);
/// correct(&mut m, &mut p, &f, None)?;
/// assert!(p[(0, 0)] < 0.1);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn statistical_factor<D: Dim, M: Dim>(
    points: &SigmaPoints<D>,
    cov: &OMatrix<f64, D, D>,
    images: &[OVector<f64, M>],
    y: &[f64],
    noise: OMatrix<f64, M, M>,
) -> Result<Factor<D, M>, InferenceError>
where
    DefaultAllocator: Allocator<D>
        + Allocator<D, D>
        + Allocator<M>
        + Allocator<M, M>
        + Allocator<M, D>
        + Allocator<D, M>,
{
    let moments = points.transform(images)?;
    let cross_t: OMatrix<f64, M, D> = moments.cross.transpose();
    let (jacobian, _) = right_solve_psd::<M, D>(&cross_t, cov, "covariance")?;
    let hp: OMatrix<f64, M, D> = &jacobian * cov;
    let hph: OMatrix<f64, M, M> = hp * jacobian.transpose();
    let mut noise = noise + &moments.cov - hph;
    symmetrize::<M>(&mut noise);
    let (m, _) = moments.mean.shape_generic();
    if y.len() != moments.mean.len() {
        return Err(InferenceError::SizeMismatch {
            what: "measurement",
            expected: format!("{}", moments.mean.len()),
            got: format!("{}", y.len()),
        });
    }
    let measured =
        OVector::<f64, M>::from_iterator_generic(m, nalgebra::Const::<1>, y.iter().copied());
    Ok(Factor {
        residual: measured - moments.mean,
        jacobian,
        noise,
    })
}
