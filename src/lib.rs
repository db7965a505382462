//! # steer
//!
//! Nonlinear estimation and control of magnetically steered continuum devices, with plug-in
//! plants. This facade names each member crate as a module (the binaries are in `steer-cli`):
//! - [`framework`]: scalar abstraction (f64 and dual numbers), model traits, integrators, AD
//!   linearization, data types, hardware traits;
//! - [`plants`]: magnetic, bicycle and tip-heading needle models and their sensors;
//! - [`observers`]: estimation; [`observed_control`]: model-predictive control solved as
//!   Kalman smoothing, for any plant; [`needle_steering`]: the needle's Lyapunov law, paths,
//!   feasibility and planner; [`controllers`] keeps both under their paths from before the split;
//! - the hardware edge, one crate each: [`runner`] (the closed loop, simulated plants, faults,
//!   replay), [`igtl`] (OpenIGTLink), [`ros2`] (ROS 2), [`cameras`] (camera tip tracking), [`emns`] (coil arrays);
//!   [`adapters`] keeps their paths from before the split;
//! - [`apps`]: the applications (needle and catheter tracking, the rig file and simulator,
//!   recorded data, replay, the thesis's studies) that the CLI and Python share; [`studies`]
//!   keeps their paths from before the split.
//!
//! Features (all on by default): `runner`, `igtl`, `ros2`, `cameras`, `emns`, `adapters` and `apps`.
//! With `default-features = false` the facade holds the framework, the plants, the observers
//! and the controllers only.
//!
//! # Example
//! ```
//! use steer::framework::{nalgebra::SVector, Discretized, DiscretePlant, Rk4};
//! use steer::plants::TipNeedle;
//! let model = Discretized::new(TipNeedle::default(), Rk4);
//! let x0 = SVector::<f64, 6>::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
//! let x1 = model.transition(&x0, &SVector::from([1e-3, 0.0, 0.0, 0.0]), &SVector::from([455.0]), 0.0, 1.0)?;
//! assert!((x1[2] - 1e-3).abs() < 1e-15); // 1 mm/s straight down for 1 s
//! # Ok::<(), steer::framework::ModelError>(())
//! ```

pub use steer_controllers as controllers;
pub use steer_framework as framework;
pub use steer_needle_steering as needle_steering;
pub use steer_observed_control as observed_control;
pub use steer_observers as observers;
pub use steer_plants as plants;

#[cfg(feature = "adapters")]
pub use steer_adapters as adapters;
#[cfg(feature = "apps")]
pub use steer_apps as apps;
#[cfg(feature = "cameras")]
pub use steer_cameras as cameras;
#[cfg(feature = "emns")]
pub use steer_emns as emns;
#[cfg(feature = "igtl")]
pub use steer_igtl as igtl;
#[cfg(feature = "ros2")]
pub use steer_ros2 as ros2;
#[cfg(feature = "runner")]
pub use steer_runner as runner;

/// The applications under their paths from before they became the crate `steer-apps`
/// ([`apps`]): every name of its modules in one list. New code names the module
/// (`steer::apps::needle::run_track`); docs/architecture.md lists where each name went.
///
/// # Example
/// ```
/// use steer::studies::{TrackSettings, TrackTrajectory};
/// let config = TrackSettings::new(TrackTrajectory::Cube);
/// assert_eq!(config.trajectory, steer::apps::needle::TrackTrajectory::Cube);
/// ```
#[cfg(feature = "apps")]
pub mod studies {
    pub use steer_apps::catheter::*;
    pub use steer_apps::coils::*;
    pub use steer_apps::needle::*;
    pub use steer_apps::observed::*;
    pub use steer_apps::recorded::*;
    pub use steer_apps::replay::*;
    pub use steer_apps::rig::*;
    pub use steer_apps::thesis::*;
    pub use steer_apps::{StudyError, report_json};
}

/// The README's code blocks, compiled and run as doctests so they cannot rot.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

/// The user guides' code blocks (docs/guides/), compiled and run as doctests.
#[cfg(doctest)]
pub mod guides {
    /// Writing a plant.
    #[doc = include_str!("../docs/guides/plant.md")]
    pub struct Plant;
    /// Observed control for your own device.
    #[doc = include_str!("../docs/guides/observed-control.md")]
    pub struct ObservedControl;
    /// The needle.
    #[doc = include_str!("../docs/guides/needle.md")]
    pub struct Needle;
    /// The catheter.
    #[doc = include_str!("../docs/guides/catheter.md")]
    pub struct Catheter;
    /// Coil arrays.
    #[doc = include_str!("../docs/guides/emns.md")]
    pub struct Emns;
    /// Running on a rig.
    #[doc = include_str!("../docs/guides/rig.md")]
    pub struct Rig;
    /// steer on ROS 2.
    #[doc = include_str!("../docs/guides/ros2.md")]
    pub struct Ros2;
    /// Files, units and errors.
    #[doc = include_str!("../docs/data-formats.md")]
    pub struct DataFormats;
}
