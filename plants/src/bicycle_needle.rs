//! The bicycle needle model (BiNM) in the MNM's states and inputs, thesis Eq 2.8.

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};
use steer_framework::{ModelError, Plant, Scalar, Signal};

use crate::magnetic_needle::{
    FIELD, HEADING, NEEDLE9_INPUTS, NEEDLE9_STATES, POSITION, field_rate,
};
use crate::vectors::{get3, normalization, perpendicular_part, set3};

/// Bicycle needle model: the tip moves like the rear wheel of a bicycle whose front wheel points
/// along the field.
///
/// State `x = [p (m), h_t, B]` (9, `h_t` the *tip* heading), input `u = [v (m/s), ω_B (rad/s)]`,
/// parameter `p = [1/ℓ (1/m)]` (inverse wheelbase, placed like κ so that both models are
/// parameterized alike):
/// ```text
/// ṗ   = h_t v
/// ḣ_t = (1/ℓ) v ((h_t × B) × h_t) / (Bᵀh_t) + λ h_t (1 − |h_t|²)
/// Ḃ   = ω_B × B + λ B (1 − |B|²)
/// ```
/// The steering angle φ = ∠(h_t, B) enters as tan φ = sin φ / (Bᵀh_t): the model is singular when
/// the field is perpendicular to the heading. Below [`BicycleNeedle::singularity_tolerance`] the
/// derivative returns [`ModelError::Singular`] instead of a huge or infinite rate.
///
/// # Example
/// Yaw rate `v tan φ / ℓ` at φ = 45°:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Plant;
/// use steer_plants::BicycleNeedle;
/// let s = std::f64::consts::FRAC_1_SQRT_2;
/// let x = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, s, -s, 0.0]);
/// let dx = BicycleNeedle::default().derivative(&x, &SVector::from([0.002, 0.0, 0.0, 0.0]),
///     &SVector::from([5.0]), 0.0)?;
/// let yaw_rate = (dx[3].powi(2) + dx[4].powi(2)).sqrt();
/// assert!((yaw_rate - 0.002 * 1.0 * 5.0).abs() < 1e-15); // tan 45° = 1
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BicycleNeedle {
    /// Gain λ of the unit-norm stabilizing terms, 1/s (default 1).
    pub normalization_gain: f64,
    /// Smallest admissible `|Bᵀh_t|` (= |cos φ|; default 1e-2, φ within 0.57° of 90°).
    pub singularity_tolerance: f64,
}

impl Default for BicycleNeedle {
    fn default() -> Self {
        Self {
            normalization_gain: 1.0,
            singularity_tolerance: 1e-2,
        }
    }
}

impl Plant<9, 4, 1> for BicycleNeedle {
    fn states(&self) -> [Signal; 9] {
        NEEDLE9_STATES
    }
    fn inputs(&self) -> [Signal; 4] {
        NEEDLE9_INPUTS
    }
    fn parameters(&self) -> [Signal; 1] {
        [Signal::new("inv_length", "1/m")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 9>,
        u: &SVector<D, 4>,
        p: &SVector<D, 1>,
        t: f64,
    ) -> Result<SVector<D, 9>, ModelError> {
        let h = get3(x, HEADING);
        let b = get3(x, FIELD);
        let cos_phi = b.dot(&h);
        let value = cos_phi.re();
        if value.is_nan() || value.abs() < self.singularity_tolerance {
            return Err(ModelError::Singular {
                what: "B·h_t",
                value: value.abs(),
                tol: self.singularity_tolerance,
                t,
            });
        }
        let v = u[0];
        let omega = Vector3::new(u[1], u[2], u[3]);
        let inv_length = p[0];
        let mut dx = SVector::<D, 9>::zeros();
        set3(&mut dx, POSITION, &(h * v));
        set3(
            &mut dx,
            HEADING,
            &(perpendicular_part(&h, &b) * (inv_length * v / cos_phi)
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
