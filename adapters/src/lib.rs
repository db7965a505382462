//! # steer-adapters
//!
//! The paths of steer's hardware edge from before it was split into crates, kept so that code
//! written against them still builds. New code uses the crates themselves
//! (docs/architecture.md):
//!
//! | old path | crate |
//! | --- | --- |
//! | `steer_adapters::{Runner, SimulatedPlant, …}` | `steer_runner` |
//! | `steer_adapters::igtl` | `steer_igtl` |
//! | `steer_adapters::camera` | `steer_cameras` |
//! | `steer_adapters::emns` | `steer_emns` |
//!
//! # Example
//! ```
//! // the old path and the new one name the same type
//! let old: steer_adapters::RunSettings = steer_runner::RunSettings::simulated(0.2, 10.0);
//! assert_eq!(old.control_period, 0.2);
//! ```

pub use steer_cameras as camera;
pub use steer_emns as emns;
pub use steer_igtl as igtl;
pub use steer_runner::*;
