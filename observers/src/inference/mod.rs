//! The Gaussian-inference core: the one implementation of every Kalman operation in steer, used
//! by the estimators of this crate (EKF, UKF, square-root EKF, RTS and unscented RTS smoothers,
//! iterated smoothers, EM) and by observed control in `steer-controllers`
//! (docs/decisions/0010).
//!
//! - [`Belief`]: mean and covariance, fixed-size or run-time sized;
//! - [`Factor`]: residual, Jacobian and noise: what a sensor's linearization and an
//!   observed-control objective both produce;
//! - [`correct`] (Joseph form) and [`correct_square_root`] (Potter, on `P = S Sᵀ`);
//! - [`correct_reusing`] and [`predict_covariance_and_cross_reusing`], which hand back the last
//!   update when its inputs repeat to the bit ([`CorrectionMemo`], [`PredictionMemo`]: a linear
//!   time-invariant model at its steady state);
//! - [`predict_covariance`] (`A P Aᵀ + Q`), [`predict_covariance_and_cross`] (with `P Aᵀ`) and [`predict_square_root`] (LQ of `[A S | L_Q]`);
//! - [`SigmaPoints`] and [`UnscentedTransform`] ([`SigmaRule`]: scaled unscented or cubature);
//! - [`smoother_gain`] and [`rts_step`], with the lag-one cross-covariance;
//! - [`check_definiteness`], which every covariance-producing operation ends with, so a
//!   covariance never silently leaves the positive semidefinite cone.
//!
//! Everything is generic over nalgebra dimensions: fixed sizes (`Const<N>`, allocation-free) for
//! the estimators, run-time sizes (`Dyn`) for observed control's augmented state.
//!
//! # Example
//! A linear Kalman filter step written with the core:
//! ```
//! use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
//! use steer_observers::inference::{correct, predict_covariance, Factor};
//! let a = Matrix2::new(1.0, 1.0, 0.0, 1.0); // constant velocity, Δt = 1
//! let (mut x, mut p) = (Vector2::new(0.0, 1.0), Matrix2::identity());
//! x = a * x;
//! p = predict_covariance(&p, &a, &(Matrix2::identity() * 0.01))?;
//! let h = Matrix1x2::new(1.0, 0.0);
//! let factor = Factor::new(Vector1::new(1.2) - h * x, h, Matrix1::new(0.1))?;
//! let c = correct(&mut x, &mut p, &factor, None)?;
//! assert!(c.accepted && x[0] > 1.0 && x[0] < 1.2);
//! # Ok::<(), steer_observers::inference::InferenceError>(())
//! ```

mod belief;
mod error;
mod factor;
mod memo;
mod psd;
mod smoother;
mod square_root;
mod unscented;

pub use belief::Belief;
pub use error::InferenceError;
pub use factor::{
    Correction, Factor, PredictedCovariance, correct, correct_reusing, predict_covariance,
    predict_covariance_and_cross, predict_covariance_and_cross_reusing,
};
pub use memo::{
    CorrectionMemo, EAGER_MISSES, MEMO_MIN_STATES, MEMO_UPDATES, PROBE_PERIOD, PredictionMemo,
};
pub(crate) use psd::right_solve_psd;
pub use psd::{DEFINITENESS_TOLERANCE, check_definiteness, principal_square_root, psd_square_root};
pub use smoother::{GainInverse, Moments, RtsStep, rts_step, smoother_gain};
pub use square_root::{SquareRootCorrection, correct_square_root, predict_square_root};
pub use unscented::{SigmaPoints, SigmaRule, UnscentedTransform, statistical_factor};
