//! The 4-state constant-velocity model in the plane with a position sensor, shared by the
//! `cv4_predict_correct` benches (`benches/filters.rs`) and `examples/filter_steps.rs`, which
//! include this file.

use nalgebra::{DMatrix, SMatrix, SVector};
use steer_framework::{DiscretePlant, Measurement, ModelError, Scalar, Signal};
use steer_observers::{EstimationError, ProcessNoise, SensorModel, StateSpaceModel};

/// x = [px, py, vx, vy], constant velocity.
pub struct ConstantVelocity;
impl DiscretePlant<4, 0> for ConstantVelocity {
    fn states(&self) -> [Signal; 4] {
        ["px", "py", "vx", "vy"]
            .map(|n| Signal::new(n, if n.starts_with('p') { "m" } else { "m/s" }))
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 4>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        _t: f64,
        dt: f64,
    ) -> Result<SVector<D, 4>, ModelError> {
        Ok(SVector::from([
            x[0] + x[2] * dt,
            x[1] + x[3] * dt,
            x[2],
            x[3],
        ]))
    }
}

/// The position, in metres.
pub struct Position;
impl Measurement<4, 0, 0, 2> for Position {
    fn outputs(&self) -> [Signal; 2] {
        [Signal::new("px", "m"), Signal::new("py", "m")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 4>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([x[0], x[1]]))
    }
}

/// The model the step benches filter: process noise `0.1 I` per second, the position read with
/// variance `0.01 m²`.
pub fn cv4_model() -> Result<StateSpaceModel<ConstantVelocity, 4, 0, 0>, EstimationError> {
    StateSpaceModel::new(
        ConstantVelocity,
        SVector::zeros(),
        ProcessNoise::PerSecond(SMatrix::<f64, 4, 4>::identity() * 0.1),
    )?
    .with_sensor(
        SensorModel::<_, 2>::new("position", Position),
        DMatrix::identity(2, 2) * 0.01,
    )
}
