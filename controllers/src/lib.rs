//! # steer-controllers
//!
//! Control laws for steer plants:
//! - [`LyapunovController`]: the Lyapunov-redesign needle steering law (thesis Chapter 3), in the
//!   thesis-literal and a blended robust form ([`LyapunovLaw`]), with the Eq 3.4 guard and
//!   saturation-aware field commands.
//! - [`paths`]: reference paths parametrized by arc length (lines, circles, splines through points,
//!   the cube).

mod error;
mod lyapunov;
pub mod observed;
pub mod paths;

pub use error::ControlError;
pub use lyapunov::{
    ControlOutput, LyapunovCase, LyapunovController, LyapunovLaw, LyapunovSettings, Reference,
    Saturation,
};
