//! # steer-controllers
//!
//! The paths of steer's control laws from before they were split into crates, kept so that
//! code written against them still builds. New code uses the crates themselves
//! (docs/architecture.md):
//!
//! | old path | crate |
//! | --- | --- |
//! | `steer_controllers::{LyapunovController, paths, feasibility, planner, …}` | `steer_needle_steering` |
//! | `steer_controllers::observed` | `steer_observed_control` |
//!
//! # Example
//! ```
//! // the old path and the new one name the same type
//! let old: steer_controllers::observed::Algorithm = steer_observed_control::Algorithm::Efficient;
//! assert_eq!(old, steer_controllers::observed::Algorithm::default());
//! ```

pub use steer_needle_steering::*;
pub use steer_observed_control as observed;
