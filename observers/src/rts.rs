//! The extended Rauch–Tung–Striebel smoother, with the lag-one cross-covariances EM needs.

use nalgebra::{SMatrix, SVector};

use crate::inference::{GainInverse, Moments, rts_step};
use crate::{EstimationError, FilterPass};

/// Smoothed means and covariances `x̂(n|N)`, `P(n|N)` at every grid point, and the lag-one
/// cross-covariances `P(n+1, n | N) = Cov(x_{n+1}, x_n | all data)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothed<const NX: usize> {
    /// Grid times, s.
    pub times: Vec<f64>,
    /// `x̂(n|N)`.
    pub means: Vec<SVector<f64, NX>>,
    /// `P(n|N)`.
    pub covs: Vec<SMatrix<f64, NX, NX>>,
    /// `P(n+1, n | N)` for `n = 0 … N−2`.
    pub cross_covs: Vec<SMatrix<f64, NX, NX>>,
    /// Log-likelihood of the data under the model (from the forward pass).
    pub log_likelihood: f64,
    /// Steps whose predicted covariance was singular, so the gain used its pseudo-inverse.
    pub pseudo_inverse_steps: usize,
}

/// Smooths a forward pass of any filter of this crate by the core's [`rts_step`] (the extended
/// RTS smoother for the EKF, the unscented RTS smoother for the UKF):
/// `J(n) = C(n) P(n+1|n)⁻¹` with `C(n) = Cov(x(n), x(n+1) | n)` (`P(n|n) A(n)ᵀ` for the EKF),
/// `x̂(n|N) = x̂(n|n) + J(n)(x̂(n+1|N) − x̂(n+1|n))`,
/// `P(n|N) = P(n|n) + J(n)(P(n+1|N) − P(n+1|n))J(n)ᵀ`, `P(n+1,n|N) = P(n+1|N) J(n)ᵀ`.
///
/// # Errors
/// [`EstimationError::Inference`] when a predicted covariance is not positive semidefinite or a
/// smoothed value is not finite.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
/// use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
/// use steer_observers::{filter, smooth, EkfSettings, ProcessNoise, SensorModel, StateSpaceModel};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
///     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-10))?
///     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
/// let mut u = InputSchedule::new();
/// u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
///     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
/// for k in 0..=10 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
/// let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-4)?;
/// let pass = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
/// let s = smooth(&pass)?;
/// // smoothing never increases the variance
/// assert!(s.covs[0][(2, 2)] <= pass.steps[0].filtered_cov[(2, 2)]);
/// assert_eq!(s.cross_covs.len(), s.means.len() - 1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn smooth<const NX: usize>(pass: &FilterPass<NX>) -> Result<Smoothed<NX>, EstimationError> {
    let n = pass.steps.len();
    let mut means = vec![SVector::<f64, NX>::zeros(); n];
    let mut covs = vec![SMatrix::<f64, NX, NX>::zeros(); n];
    let mut cross_covs = vec![SMatrix::<f64, NX, NX>::zeros(); n.saturating_sub(1)];
    let Some(last) = pass.steps.last() else {
        return Ok(Smoothed {
            times: Vec::new(),
            means,
            covs,
            cross_covs,
            log_likelihood: pass.log_likelihood,
            pseudo_inverse_steps: 0,
        });
    };
    means[n - 1] = last.filtered_mean;
    covs[n - 1] = last.filtered_cov;
    let mut pseudo_inverse_steps = 0;
    for k in (0..n - 1).rev() {
        let now = &pass.steps[k];
        let next = &pass.steps[k + 1];
        let step = rts_step(
            Moments {
                mean: &now.filtered_mean,
                cov: &now.filtered_cov,
            },
            Moments {
                mean: &next.predicted_mean,
                cov: &next.predicted_cov,
            },
            &next.cross_in,
            Moments {
                mean: &means[k + 1],
                cov: &covs[k + 1],
            },
        )
        .map_err(|source| EstimationError::Inference {
            source,
            sensor: None,
            step: k,
            t: now.t,
        })?;
        if step.inverse == GainInverse::PseudoInverse {
            pseudo_inverse_steps += 1;
        }
        means[k] = step.mean;
        covs[k] = step.cov;
        cross_covs[k] = step.cross;
    }
    Ok(Smoothed {
        times: pass.steps.iter().map(|s| s.t).collect(),
        means,
        covs,
        cross_covs,
        log_likelihood: pass.log_likelihood,
        pseudo_inverse_steps,
    })
}
