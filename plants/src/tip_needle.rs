//! The tip-heading needle model of thesis Chapter 3, Eq 3.5.

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};
use steer_framework::{ModelError, Plant, Scalar, Signal};

use crate::vectors::{get3, normalization, perpendicular_part, set3};

/// Default curvature gain κ = 455 1/(m·T): least-squares fit through the origin of the thesis's
/// Table 2.2 κ means against field strength (thesis Table 2.2).
pub const DEFAULT_KAPPA_PER_TESLA: f64 = 455.0;

/// Tip-heading needle model: `x = [p (m), h]` (6) with `p` the distal end of the tip magnet and
/// `h` its heading; `u = [v (m/s), B (T)]` (4) with `B` the field *vector*; parameter
/// `p = [κ (1/(m·T))]`, default [`DEFAULT_KAPPA_PER_TESLA`].
///
/// ```text
/// ṗ = h v
/// ḣ = κ v (h × B) × h + λ h (1 − |h|²)
/// ```
/// Only the part of `B` perpendicular to `h` steers: the path curvature is `κ |P_h B|`.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::Plant;
/// use steer_plants::{TipNeedle, tip_needle::DEFAULT_KAPPA_PER_TESLA};
/// let x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
/// let u = SVector::from([0.001, 0.0, 0.02, 0.0]); // 1 mm/s, 20 mT across the heading
/// let dx = TipNeedle::default().derivative(&x, &u, &SVector::from([DEFAULT_KAPPA_PER_TESLA]), 0.0)?;
/// assert!((dx[4] / 0.001 - 455.0 * 0.02).abs() < 1e-12); // curvature κ|B| = 9.1 1/m
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TipNeedle {
    /// Gain λ of the unit-norm stabilizing term, 1/s (default 1).
    pub normalization_gain: f64,
}

impl Default for TipNeedle {
    fn default() -> Self {
        Self {
            normalization_gain: 1.0,
        }
    }
}

impl Plant<6, 4, 1> for TipNeedle {
    fn states(&self) -> [Signal; 6] {
        [
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("pz", "m"),
            Signal::new("hx", ""),
            Signal::new("hy", ""),
            Signal::new("hz", ""),
        ]
    }
    fn inputs(&self) -> [Signal; 4] {
        [
            Signal::new("v", "m/s"),
            Signal::new("Bx", "T"),
            Signal::new("By", "T"),
            Signal::new("Bz", "T"),
        ]
    }
    fn parameters(&self) -> [Signal; 1] {
        [Signal::new("kappa", "1/(m*T)")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 6>,
        u: &SVector<D, 4>,
        p: &SVector<D, 1>,
        _t: f64,
    ) -> Result<SVector<D, 6>, ModelError> {
        let h = get3(x, 3);
        let v = u[0];
        let b = Vector3::new(u[1], u[2], u[3]);
        let kappa = p[0];
        let mut dx = SVector::<D, 6>::zeros();
        set3(&mut dx, 0, &(h * v));
        set3(
            &mut dx,
            3,
            &(perpendicular_part(&h, &b) * (kappa * v)
                + normalization(&h, self.normalization_gain)),
        );
        Ok(dx)
    }
}
