//! The magnetic needle model (MNM), thesis Chapter 2, Eqs 2.5–2.7.

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};
use steer_framework::{ModelError, Plant, Scalar, Signal};

use crate::vectors::{get3, normalization, perpendicular_part, set3};

/// Magnetic needle model: a magnetic tip steered by a homogeneous field of *direction* `B`.
///
/// State `x = [p (m), h_w, B]` (9): ball-joint position, trailing-wire heading and field
/// direction, both unit vectors kept near unit length by the stabilizing terms. Input
/// `u = [v (m/s), ω_B (rad/s)]` (4): insertion speed and field angular rate. Parameter
/// `p = [κ (1/m)]`: the curvature gain (the field magnitude is absorbed into κ).
///
/// ```text
/// ṗ   = h_w v
/// ḣ_w = κ v (h_w × B) × h_w + λ h_w (1 − |h_w|²)
/// Ḃ   = ω_B × B + λ B (1 − |B|²)
/// ```
/// `λ` ([`MagneticNeedle::normalization_gain`], 1/s, default 1 as in the thesis) sets how fast
/// the soft unit-norm terms act. The cross-product form `(h × B) × h` is exactly orthogonal to
/// `h`, so `d|h|²/dt = 2λ|h|²(1 − |h|²)` and the unit sphere attracts for every input.
///
/// # Example
/// Curvature of the wire path with the field perpendicular to the heading is κ:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Plant;
/// use steer_plants::MagneticNeedle;
/// let x = SVector::<f64, 9>::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0]);
/// let u = SVector::from([0.002, 0.0, 0.0, 0.0]); // 2 mm/s, field fixed
/// let dx = MagneticNeedle::default().derivative(&x, &u, &SVector::from([10.0]), 0.0)?;
/// let curvature = (dx[3].powi(2) + dx[4].powi(2) + dx[5].powi(2)).sqrt() / 0.002;
/// assert!((curvature - 10.0).abs() < 1e-12);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MagneticNeedle {
    /// Gain λ of the unit-norm stabilizing terms, 1/s (thesis: 1).
    pub normalization_gain: f64,
}

impl Default for MagneticNeedle {
    fn default() -> Self {
        Self {
            normalization_gain: 1.0,
        }
    }
}

/// Index of the first position component in the MNM and bicycle-needle states.
pub const POSITION: usize = 0;
/// Index of the first heading component.
pub const HEADING: usize = 3;
/// Index of the first field-direction component.
pub const FIELD: usize = 6;

/// State signals shared by the Chapter 2 needle models (`h` is `h_w` or `h_t`).
pub(crate) const NEEDLE9_STATES: [Signal; 9] = [
    Signal::new("px", "m"),
    Signal::new("py", "m"),
    Signal::new("pz", "m"),
    Signal::new("hx", ""),
    Signal::new("hy", ""),
    Signal::new("hz", ""),
    Signal::new("Bx", ""),
    Signal::new("By", ""),
    Signal::new("Bz", ""),
];

/// Input signals of the Chapter 2 needle models.
pub(crate) const NEEDLE9_INPUTS: [Signal; 4] = [
    Signal::new("v", "m/s"),
    Signal::new("wx", "rad/s"),
    Signal::new("wy", "rad/s"),
    Signal::new("wz", "rad/s"),
];

/// `Ḃ = ω_B × B + λ B (1 − |B|²)`, shared with the bicycle needle model.
pub(crate) fn field_rate<D: Scalar>(b: &Vector3<D>, omega: &Vector3<D>, gain: f64) -> Vector3<D> {
    omega.cross(b) + normalization(b, gain)
}

impl Plant<9, 4, 1> for MagneticNeedle {
    fn states(&self) -> [Signal; 9] {
        NEEDLE9_STATES
    }
    fn inputs(&self) -> [Signal; 4] {
        NEEDLE9_INPUTS
    }
    fn parameters(&self) -> [Signal; 1] {
        [Signal::new("kappa", "1/m")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 9>,
        u: &SVector<D, 4>,
        p: &SVector<D, 1>,
        _t: f64,
    ) -> Result<SVector<D, 9>, ModelError> {
        let h = get3(x, HEADING);
        let b = get3(x, FIELD);
        let v = u[0];
        let omega = Vector3::new(u[1], u[2], u[3]);
        let kappa = p[0];
        let mut dx = SVector::<D, 9>::zeros();
        set3(&mut dx, POSITION, &(h * v));
        set3(
            &mut dx,
            HEADING,
            &(perpendicular_part(&h, &b) * (kappa * v)
                + normalization(&h, self.normalization_gain)),
        );
        set3(
            &mut dx,
            FIELD,
            &field_rate(&b, &omega, self.normalization_gain),
        );
        Ok(dx)
    }
}
