//! Nonlinear models from Python: `steer.Model` (callables on the EKF, UKF, smoothers and EM,
//! parameters included), filterpy's `UnscentedKalmanFilter`, and `steer.trace` (a function
//! recorded once and run in Rust).

pub(crate) mod callables;
pub(crate) mod model;
pub(crate) mod parameters;
pub(crate) mod tape;
pub(crate) mod unscented;
