//! # steer-observers
//!
//! State and parameter estimation for any plant written against `steer_framework` traits:
//! - [`filter`] / [`Ekf`]: the extended Kalman filter with asynchronous multi-rate sensors
//!   (sequential Joseph-form updates, NIS gating, innovations and log-likelihood per update);
//! - [`smooth`]: the extended RTS smoother with lag-one cross-covariances;
//! - [`smooth_initial_condition`] (the thesis's IEKS) and [`smooth_gauss_newton`] (Gauss–Newton
//!   IEKS with Levenberg–Marquardt or line-search damping);
//! - [`identify`]: EM identification of `Q`, each sensor's `R` and the model parameters
//!   (state augmentation, structure options, floors, status and history).
//!
//! A model is a [`StateSpaceModel`]: a `DiscretePlant` (e.g. a plant discretized by RK4), its
//! parameters, process noise ([`ProcessNoise`], per second as in the thesis) and named sensors
//! with their noise covariances. Measurements come as a `MeasurementLog` (several sensors at
//! their own rates) and inputs as an `InputSchedule` (zero-order hold).
//!
//! # Example
//! See [`filter`] and [`smooth`].

mod augment;
mod ekf;
mod em;
mod error;
mod grid;
mod iterated;
mod model;
mod rts;
mod sensor;

pub use augment::Augmented;
pub use ekf::{Ekf, EkfSettings, FilterPass, FilterStep, RepairRecord, UpdateRecord, filter};
pub use em::{EmIteration, EmResult, EmSettings, EmStatus, Structure, identify};
pub use error::EstimationError;
pub use grid::{TIME_MERGE_TOLERANCE, TimeGrid};
pub use iterated::{
    Damping, GaussNewtonResult, GaussNewtonSettings, InitialConditionResult,
    InitialConditionSettings, smooth_data, smooth_gauss_newton, smooth_initial_condition,
};
pub use model::{ProcessNoise, SensorSpec, StateSpaceModel};
pub use rts::{Smoothed, smooth};
pub use sensor::{ObservationLinearization, ObservationModel, SensorModel};
