//! # steer-observers
//!
//! State and parameter estimation for any plant written against `steer_framework` traits, all on
//! one Gaussian-inference core ([`inference`], shared with observed control):
//! - the [`Filter`] trait and its online filters [`Ekf`], [`Ukf`] and [`SquareRootEkf`], with
//!   asynchronous multi-rate sensors (sequential Joseph-form or square-root updates, NIS gating,
//!   innovations and log-likelihood per update); [`filter`], [`filter_unscented`] and
//!   [`filter_square_root`] run them over recorded data;
//! - [`smooth`]: the RTS smoother (extended or unscented) with lag-one cross-covariances;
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
//! Filter and smooth a straight insertion seen by a camera:
//! ```
//! use nalgebra::{DMatrix, SMatrix, SVector};
//! use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
//! use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
//! use steer_observers::{filter, smooth, EkfSettings, ProcessNoise, SensorModel, StateSpaceModel};
//! use steer_plants::{PositionCamera, TipNeedle};
//! let model = StateSpaceModel::new(Discretized::new(TipNeedle::default(), Rk4), SVector::from([455.0]),
//!     ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-10))?
//!     .with_sensor(SensorModel::<_, 3>::new("camera", PositionCamera), DMatrix::identity(3, 3) * 1e-8)?;
//! let mut u = InputSchedule::new();
//! u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0]))?; // 1 mm/s insertion
//! let mut log = MeasurementLog::new(vec![SensorChannel::new("camera",
//!     &[Signal::new("px", "m"), Signal::new("py", "m"), Signal::new("pz", "m")])])?;
//! for k in 0..=10 { log.push(k as f64, 0, vec![0.0, 0.0, 1e-3 * k as f64])?; }
//! let prior = Gaussian::new(SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SMatrix::identity() * 1e-4)?;
//! let pass = filter(&model, &prior, 0.0, &u, &log, &EkfSettings::default())?;
//! let smoothed = smooth(&pass)?;
//! assert!((smoothed.means[10][2] - 1e-2).abs() < 1e-6); // 10 mm deep after 10 s
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod augment;
mod ekf;
mod em;
mod em_estep;
mod em_progress;
mod em_statistics;
mod error;
mod filter;
mod grid;
pub mod inference;
mod innovation;
pub use inference::SigmaRule;
mod iterated;
mod linear;
mod model;
mod pass;
mod problem;
mod rts;
mod sensor;
mod square_root_ekf;
mod ukf;

pub use augment::Augmented;
pub use ekf::{Ekf, EkfSettings, ReusedUpdates};
pub use em::{
    EmIteration, EmResult, EmSettings, EmVariables, Structure, identify_augmented,
    identify_augmented_pipelined,
};
pub use em_progress::EmProgress;
pub use error::EstimationError;
pub use filter::{Filter, Prediction, UpdateRecord};
pub use grid::{TIME_MERGE_TOLERANCE, TimeGrid, substeps};
pub use innovation::Innovation;
pub use iterated::{
    Damping, GaussNewtonResult, GaussNewtonSettings, InitialConditionResult,
    InitialConditionSettings, smooth_data, smooth_gauss_newton, smooth_initial_condition,
};
pub use linear::{LinearFit, LinearGaussian};
pub use model::{ProcessNoise, SensorSpec, StateSpaceModel};
pub use pass::{FilterPass, FilterStep, filter, filter_square_root, filter_unscented};
pub use problem::{AugmentedSize, EstimationProblem, Sizes, identify};
pub use rts::{Smoothed, smooth};
pub use sensor::{
    BeliefMut, CorrectionError, ObservationLinearization, ObservationModel, Reading,
    SensorCorrection, SensorLinearization, SensorModel,
};
pub use square_root_ekf::SquareRootEkf;
pub use ukf::Ukf;
