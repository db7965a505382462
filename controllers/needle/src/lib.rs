//! # steer-needle-steering
//!
//! The steering of a magnetic needle through tissue (the thesis's Chapter 3). Generic observed
//! control, for any plant, is the `steer-observed-control` crate.
//!
//! - [`LyapunovController`]: the Lyapunov-redesign needle steering law (thesis Chapter 3), in the
//!   thesis-literal and a blended robust form ([`LyapunovLaw`]), with the Eq 3.4 guard and
//!   saturation-aware field commands.
//! - [`paths`]: reference paths parametrized by arc length (lines, circles, splines through points,
//!   the cube).
//! - [`feasibility`]: whether the needle can follow a path (curvature under per-axis field
//!   saturation, the trailing wire's angle).
//! - [`planner`]: paths from an entry point and direction to a target around obstacles, within
//!   those limits.

mod checks;
mod error;
pub mod feasibility;
mod lyapunov;
pub mod paths;
pub mod planner;

pub use error::ControlError;
#[expect(deprecated, reason = "the old name stays for old code")]
pub use lyapunov::Saturation;
pub use lyapunov::{
    ControlOutput, LyapunovCase, LyapunovController, LyapunovLaw, LyapunovSettings, Reference,
    SteeringLimits,
};
