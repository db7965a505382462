//! Linear-Gaussian models: pykalman's `KalmanFilter` (`steer.LinearGaussian`) at run-time
//! sizes, and filterpy's `KalmanFilter` step by step.

pub(crate) mod gaussian;
pub(crate) mod sizes;
pub(crate) mod stepwise;
