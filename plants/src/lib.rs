//! # steer-plants
//!
//! Plant models of magnetically steered needles and their sensors, written once against
//! [`steer_framework::Plant`] and [`steer_framework::Measurement`] (so every Jacobian comes from
//! automatic differentiation):
//! - [`MagneticNeedle`]: thesis Chapter 2 magnetic needle model (9 states, 4 inputs, κ);
//! - [`BicycleNeedle`]: the bicycle needle model in the same states and inputs (1/ℓ), with a typed
//!   error at its `Bᵀh` singularity;
//! - [`TipNeedle`]: the Chapter 3 tip-heading model (6 states, field vector in tesla);
//!   [`tip_needle::ExactTipNeedle`] steps it in closed form under a held input;
//! - [`ConstantVelocityPlane`] and [`PlanePosition`]: the constant-velocity target in the plane,
//!   the textbook filtering benchmark;
//! - [`sensors`]: position cameras, the field sensor, the Chapter 3 camera and the opacity depth
//!   model.
//!
//! # Example
//! A straight insertion when the field is along the heading:
//! ```
//! use nalgebra::SVector;
//! use steer_framework::{DiscretePlant, Discretized, Rk4};
//! use steer_plants::MagneticNeedle;
//! let model = Discretized::new(MagneticNeedle::default(), Rk4);
//! let x0 = SVector::<f64, 9>::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
//! let x1 = model.transition(&x0, &SVector::from([0.002, 0.0, 0.0, 0.0]), &SVector::from([10.0]), 0.0, 1.0)?;
//! assert!((x1[1] + 0.002).abs() < 1e-15 && x1[0].abs() < 1e-15);
//! # Ok::<(), steer_framework::ModelError>(())
//! ```

pub mod bicycle_needle;
pub mod catheter;
mod constant_velocity;
pub mod magnetic_needle;
pub mod sensors;
pub mod tip_needle;
mod vectors;

pub use bicycle_needle::BicycleNeedle;
pub use constant_velocity::{ConstantVelocityPlane, PlanePosition};
pub use magnetic_needle::MagneticNeedle;
pub use sensors::{
    FieldSensor, FullState, OpacityDepth, PositionCamera, PositionCameraXY, TipCamera,
};
pub use tip_needle::TipNeedle;
