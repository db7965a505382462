//! One Rauch–Tung–Striebel step, shared by the extended and the unscented smoothers and by
//! observed control.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};

use super::InferenceError;
use super::psd::{right_solve_psd, symmetrize};

/// How the smoother gain inverted the predicted covariance.
///
/// # Example
/// ```
/// use steer_observers::inference::GainInverse;
/// assert_ne!(GainInverse::Cholesky, GainInverse::PseudoInverse);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainInverse {
    /// The predicted covariance was definite.
    Cholesky,
    /// It was singular (e.g. states with no process noise and no prior spread, or observed
    /// control's exactly known state): its Moore–Penrose pseudo-inverse was used.
    PseudoInverse,
}

/// The smoother gain `G = C P⁻⁻¹`, `C = Cov(x_n, x_{n+1} | n)` (`P(n|n) Aᵀ` for the EKF, the
/// sigma-point cross-covariance for the UKF), `P⁻ = P(n+1|n)`.
///
/// # Errors
/// A predicted covariance that is not positive semidefinite, or non-finite values.
///
/// # Example
/// ```
/// use nalgebra::Matrix1;
/// use steer_observers::inference::{smoother_gain, GainInverse};
/// let (g, how) = smoother_gain(&Matrix1::new(0.5), &Matrix1::new(2.0))?;
/// assert!((g[(0, 0)] - 0.25).abs() < 1e-15 && how == GainInverse::Cholesky);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn smoother_gain<D: Dim>(
    cross: &OMatrix<f64, D, D>,
    predicted_cov: &OMatrix<f64, D, D>,
) -> Result<(OMatrix<f64, D, D>, GainInverse), InferenceError>
where
    DefaultAllocator: Allocator<D, D>,
{
    let (g, pseudo) = right_solve_psd(cross, predicted_cov, "predicted covariance")?;
    if g.iter().any(|v| !v.is_finite()) {
        return Err(InferenceError::NonFinite {
            what: "smoother gain",
        });
    }
    Ok((
        g,
        if pseudo {
            GainInverse::PseudoInverse
        } else {
            GainInverse::Cholesky
        },
    ))
}

/// One smoothed grid point.
///
/// # Example
/// A random walk `x⁺ = x + w`, `Q = 1`, from `x(0|0) ~ N(0, 1)`: the gain is `P(0|0) / P(1|0) = ½`:
/// ```
/// use nalgebra::{Matrix1, Vector1};
/// use steer_observers::inference::{rts_step, GainInverse, Moments};
/// let (m0, p0, m1, p1, ms, ps) = (Vector1::new(0.0), Matrix1::new(1.0), Vector1::new(0.0),
///     Matrix1::new(2.0), Vector1::new(1.0), Matrix1::new(1.0));
/// let s = rts_step(Moments { mean: &m0, cov: &p0 }, Moments { mean: &m1, cov: &p1 }, &p0,
///     Moments { mean: &ms, cov: &ps })?;
/// assert!((s.gain[(0, 0)] - 0.5).abs() < 1e-15);
/// assert!(matches!(s.inverse, GainInverse::Cholesky));
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone)]
pub struct RtsStep<D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// `x̂(n|N)`.
    pub mean: OVector<f64, D>,
    /// `P(n|N)`.
    pub cov: OMatrix<f64, D, D>,
    /// The smoother gain `G(n)`.
    pub gain: OMatrix<f64, D, D>,
    /// The lag-one cross-covariance `P(n+1, n | N) = P(n+1|N) G(n)ᵀ`.
    pub cross: OMatrix<f64, D, D>,
    /// How the gain inverted `P(n+1|n)`.
    pub inverse: GainInverse,
}

/// The filtered or predicted moments of one grid point.
#[derive(Debug, Clone, Copy)]
pub struct Moments<'a, D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// Mean.
    pub mean: &'a OVector<f64, D>,
    /// Covariance.
    pub cov: &'a OMatrix<f64, D, D>,
}

/// One RTS step back from `n + 1` to `n`:
/// `G = C P(n+1|n)⁻¹`, `x̂(n|N) = x̂(n|n) + G (x̂(n+1|N) − x̂(n+1|n))`,
/// `P(n|N) = P(n|n) + G (P(n+1|N) − P(n+1|n)) Gᵀ`, `P(n+1, n|N) = P(n+1|N) Gᵀ`.
///
/// # Errors
/// As [`smoother_gain`]; a non-finite smoothed mean.
///
/// # Example
/// A random walk `x⁺ = x + w`, `Q = 1`: from `x(0|0) ~ N(0, 1)` the prediction is `N(0, 2)`;
/// with `x(1|N) ~ N(1, 1)` the gain is ½:
/// ```
/// use nalgebra::{Matrix1, Vector1};
/// use steer_observers::inference::{rts_step, Moments};
/// let (m0, p0, m1, p1, ms, ps) = (Vector1::new(0.0), Matrix1::new(1.0), Vector1::new(0.0),
///     Matrix1::new(2.0), Vector1::new(1.0), Matrix1::new(1.0));
/// let s = rts_step(Moments { mean: &m0, cov: &p0 }, Moments { mean: &m1, cov: &p1 }, &p0,
///     Moments { mean: &ms, cov: &ps })?;
/// assert!((s.mean[0] - 0.5).abs() < 1e-15 && (s.cov[(0, 0)] - 0.75).abs() < 1e-15);
/// assert!((s.cross[(0, 0)] - 0.5).abs() < 1e-15);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
pub fn rts_step<D: Dim>(
    filtered: Moments<'_, D>,
    predicted: Moments<'_, D>,
    cross: &OMatrix<f64, D, D>,
    smoothed_next: Moments<'_, D>,
) -> Result<RtsStep<D>, InferenceError>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    let (gain, inverse) = smoother_gain(cross, predicted.cov)?;
    let mean = filtered.mean + &gain * (smoothed_next.mean - predicted.mean);
    if mean.iter().any(|v| !v.is_finite()) {
        return Err(InferenceError::NonFinite {
            what: "smoothed mean",
        });
    }
    let mut cov = filtered.cov + &gain * (smoothed_next.cov - predicted.cov) * gain.transpose();
    symmetrize(&mut cov);
    let cross = smoothed_next.cov * gain.transpose();
    Ok(RtsStep {
        mean,
        cov,
        gain,
        cross,
        inverse,
    })
}
