//! Measurement models of the needle experiments.
//!
//! All of them read the needle state layout `[p, h, …]` (position first, heading second), so they
//! work with [`crate::MagneticNeedle`], [`crate::BicycleNeedle`] and [`crate::TipNeedle`] alike;
//! [`FieldSensor`] needs the 9-state layout with the field direction at indices 6–8.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};
use steer_framework::{Measurement, ModelError, Scalar, Signal};

use crate::vectors::require_states;

/// Overhead camera measuring the full position `y = p` (m).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Measurement;
/// use steer_plants::PositionCamera;
/// let x = SVector::from([1e-3, 2e-3, 3e-3, 0.0, 1.0, 0.0]);
/// let y = Measurement::<6, 4, 1, 3>::observe(&PositionCamera, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!(y[1], 2e-3);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PositionCamera;

impl<const NX: usize, const NU: usize, const NP: usize> Measurement<NX, NU, NP, 3>
    for PositionCamera
{
    fn outputs(&self) -> [Signal; 3] {
        [
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("pz", "m"),
        ]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
    ) -> Result<SVector<D, 3>, ModelError> {
        require_states("position camera state", NX, 3)?;
        Ok(SVector::from([x[0], x[1], x[2]]))
    }
}

/// Overhead camera measuring the in-plane position `y = [p_x, p_y]` (m) (thesis Chapter 2).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Measurement;
/// use steer_plants::PositionCameraXY;
/// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
/// let y = Measurement::<9, 4, 1, 2>::observe(&PositionCameraXY, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!((y[0], y[1]), (0.0, 1.0));
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PositionCameraXY;

impl<const NX: usize, const NU: usize, const NP: usize> Measurement<NX, NU, NP, 2>
    for PositionCameraXY
{
    fn outputs(&self) -> [Signal; 2] {
        [Signal::new("px", "m"), Signal::new("py", "m")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        require_states("xy camera state", NX, 2)?;
        Ok(SVector::from([x[0], x[1]]))
    }
}

/// Field-direction sensor `y = B` of the 9-state needle models (thesis Chapter 2: synthetic,
/// sampled from the commanded field at 18 Hz).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Measurement;
/// use steer_plants::FieldSensor;
/// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
/// let y = Measurement::<9, 4, 1, 3>::observe(&FieldSensor, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!(y[2], 8.0);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FieldSensor;

impl<const NX: usize, const NU: usize, const NP: usize> Measurement<NX, NU, NP, 3> for FieldSensor {
    fn outputs(&self) -> [Signal; 3] {
        [
            Signal::new("Bx", ""),
            Signal::new("By", ""),
            Signal::new("Bz", ""),
        ]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
    ) -> Result<SVector<D, 3>, ModelError> {
        require_states("field sensor state", NX, 9)?;
        Ok(SVector::from([x[6], x[7], x[8]]))
    }
}

/// The Chapter 3 overhead camera: tip centroid and axis in the image plane,
/// `y = [p_x (m), p_y (m), h_x, h_y]` (30 Hz in the thesis's experiments).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Measurement;
/// use steer_plants::TipCamera;
/// let x = SVector::from([1e-3, 2e-3, 3e-3, 0.6, 0.8, 0.0]);
/// let y = Measurement::<6, 4, 1, 4>::observe(&TipCamera, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!((y[2], y[3]), (0.6, 0.8));
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TipCamera;

impl<const NX: usize, const NU: usize, const NP: usize> Measurement<NX, NU, NP, 4> for TipCamera {
    fn outputs(&self) -> [Signal; 4] {
        [
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("hx", ""),
            Signal::new("hy", ""),
        ]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
    ) -> Result<SVector<D, 4>, ModelError> {
        require_states("tip camera state", NX, 6)?;
        Ok(SVector::from([x[0], x[1], x[3], x[4]]))
    }
}

/// Depth from agar opacity (thesis Eq 3.9): the grey value at the tip grows linearly with depth,
/// `y = o₁ + g p_z` (grey levels), with `o₁` the grey value at insertion (`p_z = 0`) and
/// `g = 4.5 grey/mm` by default.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Measurement;
/// use steer_plants::OpacityDepth;
/// let sensor = OpacityDepth { offset_grey: 100.0, ..OpacityDepth::default() };
/// let x = SVector::<f64, 6>::from([0.0, 0.0, 2e-3, 0.0, 1.0, 0.0]); // 2 mm deep
/// let y = Measurement::<6, 4, 1, 1>::observe(&sensor, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert!((y[0] - 109.0).abs() < 1e-12);
/// assert!((sensor.depth_from_grey(109.0) - 2e-3).abs() < 1e-15);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpacityDepth {
    /// Grey value `o₁` at the insertion depth `p_z = 0`.
    pub offset_grey: f64,
    /// Calibration gain in grey levels per metre (thesis: 4.5 per mm = 4500 per m).
    pub gain_grey_per_m: f64,
}

impl Default for OpacityDepth {
    fn default() -> Self {
        Self {
            offset_grey: 0.0,
            gain_grey_per_m: 4500.0,
        }
    }
}

impl OpacityDepth {
    /// Inverts the calibration: depth `p_z` (m) for a grey value.
    pub fn depth_from_grey(&self, grey: f64) -> f64 {
        (grey - self.offset_grey) / self.gain_grey_per_m
    }
}

impl<const NX: usize, const NU: usize, const NP: usize> Measurement<NX, NU, NP, 1>
    for OpacityDepth
{
    fn outputs(&self) -> [Signal; 1] {
        [Signal::new("opacity", "grey")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        require_states("opacity depth state", NX, 3)?;
        Ok(SVector::from([
            x[2] * self.gain_grey_per_m + self.offset_grey
        ]))
    }
}

/// The whole state as the measurement, `y = x` (the thesis's simulation study, §2.5); the
/// outputs carry the plant's state names.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{Measurement, Plant};
/// use steer_plants::{FullState, MagneticNeedle};
/// let sensor = FullState::new(MagneticNeedle::default().states());
/// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
/// let y = Measurement::<9, 4, 1, 9>::observe(&sensor, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!(y, x);
/// assert_eq!(Measurement::<9, 4, 1, 9>::outputs(&sensor)[3].name, "hx");
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FullState<const N: usize> {
    /// Output names (the plant's state signals).
    pub names: [Signal; N],
}

impl<const N: usize> FullState<N> {
    /// A full-state sensor whose outputs are named after `states`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_framework::{Measurement, Signal};
    /// use steer_plants::FullState;
    /// let sensor = FullState::new([Signal::new("x", "m"), Signal::new("v", "m/s")]);
    /// assert_eq!(Measurement::<2, 0, 0, 2>::outputs(&sensor)[1].unit, "m/s");
    /// let y = Measurement::<2, 0, 0, 2>::observe(&sensor, &SVector::from([1.0, 2.0]), &SVector::zeros(), &SVector::zeros(), 0.0)?;
    /// assert_eq!(y, SVector::from([1.0, 2.0]));
    /// # Ok::<(), steer_framework::ModelError>(())
    /// ```
    pub const fn new(states: [Signal; N]) -> Self {
        Self { names: states }
    }
}

impl<const NX: usize, const NU: usize, const NP: usize> Measurement<NX, NU, NP, NX>
    for FullState<NX>
{
    fn outputs(&self) -> [Signal; NX] {
        self.names
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        Ok(*x)
    }
}
