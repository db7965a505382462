//! The tip-heading needle model of thesis Chapter 3, Eq 3.5.

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};
use steer_framework::plant::ensure_finite;
use steer_framework::{DiscretePlant, ModelError, Plant, Scalar, Signal};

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

/// The tip-heading model ([`TipNeedle`]) stepped exactly over `dt` under a held input: a
/// [`DiscretePlant`] with no integration error and no step-size limit.
///
/// With `|h| = 1` the normalization term vanishes and `ḣ = λ (b̂ − (b̂·h) h)`, `λ = κ v |B|`:
/// the heading turns in the plane of `h` and `b̂` towards `b̂` (away from it for `λ < 0`, which
/// is the same motion towards `−b̂` at rate `|λ|`). Its angle `θ` to `b̂` obeys `θ̇ = −λ sin θ`,
/// so `tan(θ/2)` decays as `e^{−λt}`, and the position integrates in closed form:
/// `∫ sin θ = Δθ / λ` and `∫ cos θ = t + ln(1 + sin²(θ₀/2)(e^{−2λt} − 1)) / λ`
/// (docs/design/exact-tip-needle.md derives both and the forms that keep them accurate as
/// `λ t → 0`).
///
/// The heading must be a unit vector to within 1e-6: the model's normalization term keeps it
/// there. The step uses its direction `h / |h|` and returns a unit heading. A turn `κ |v| |B| dt`
/// below 1e-10 rad is stepped to first order (exact to rounding there, and defined when `λ t`
/// underflows). At the equilibria, a heading exactly along `±B`, the step is the straight line,
/// and so are its Jacobians.
///
/// # Example
/// A gentle turn (0.091 rad), against RK4 with fine steps:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{DiscretePlant, Discretized, Rk4, Substeps};
/// use steer_plants::tip_needle::{ExactTipNeedle, TipNeedle, DEFAULT_KAPPA_PER_TESLA};
/// let x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
/// let u = SVector::from([0.001, 0.0, 0.02, 0.0]); // 1 mm/s, 20 mT across the heading
/// let kappa = SVector::from([DEFAULT_KAPPA_PER_TESLA]);
/// let exact = ExactTipNeedle::default().transition(&x, &u, &kappa, 0.0, 10.0)?;
/// let fine = Discretized::new(TipNeedle::default(), Substeps::new(Rk4, 2000)?)
///     .transition(&x, &u, &kappa, 0.0, 10.0)?;
/// assert!((exact - fine).amax() < 1e-12);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ExactTipNeedle;

/// How far `|h|` may be from 1 for [`ExactTipNeedle`].
const UNIT_HEADING_TOLERANCE: f64 = 1e-6;

impl DiscretePlant<6, 4, 1> for ExactTipNeedle {
    fn states(&self) -> [Signal; 6] {
        TipNeedle::default().states()
    }
    fn inputs(&self) -> [Signal; 4] {
        TipNeedle::default().inputs()
    }
    fn parameters(&self) -> [Signal; 1] {
        TipNeedle::default().parameters()
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 6>,
        u: &SVector<D, 4>,
        p: &SVector<D, 1>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, 6>, ModelError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ModelError::InvalidStep { dt });
        }
        ensure_finite(x, &self.states(), "state", t)?;
        ensure_finite(u, &self.inputs(), "input", t)?;
        ensure_finite(p, &self.parameters(), "parameter", t)?;
        let position = get3(x, 0);
        let raw = get3(x, 3);
        let length = raw.norm();
        if (length.re() - 1.0).abs() > UNIT_HEADING_TOLERANCE {
            return Err(ModelError::Domain {
                what: "heading |h| differs from 1 by more than 1e-6 (the exact step needs a unit heading)",
                t,
            });
        }
        let h = raw / length;
        let v = u[0];
        let field = Vector3::new(u[1], u[2], u[3]);
        let next = match held_turn(&h, v, &field, p[0], dt) {
            Some((along, across)) => {
                let mut out = SVector::<D, 6>::zeros();
                set3(&mut out, 0, &(position + along * v));
                set3(&mut out, 3, &across);
                out
            }
            None => {
                return Err(ModelError::Domain {
                    what: "field strength |B| overflows",
                    t,
                });
            }
        };
        if next.iter().any(|value| !value.re().is_finite()) {
            return Err(ModelError::NonFinite {
                what: "state",
                name: "exact step",
                t,
            });
        }
        Ok(next)
    }
}

/// Turns below this many radians are stepped to first order.
const SMALL_TURN: f64 = 1e-10;

/// The unit heading `h` held under `v`, `field` and `kappa` for `dt`: `(∫₀^dt h, h(dt))`, or
/// `None` when `|field|` overflows.
fn held_turn<D: Scalar>(
    h: &Vector3<D>,
    v: D,
    field: &Vector3<D>,
    kappa: D,
    dt: f64,
) -> Option<(Vector3<D>, Vector3<D>)> {
    // |B| scaled by its largest component, so that it neither overflows nor loses digits when
    // subnormal
    let scale = field.iter().fold(0.0f64, |m, b| m.max(b.re().abs()));
    if !scale.is_finite() {
        return None;
    }
    let turn_estimate = (kappa.re() * v.re()).abs() * scale * 3f64.sqrt() * dt;
    if scale == 0.0 || turn_estimate < SMALL_TURN {
        // ḣ = κ v (B − (B·h) h) to first order: exact to O(turn²) in h and O(dt·turn²) in p
        let w = (field - h * h.dot(field)) * (kappa * v * D::from(dt));
        return Some(((h + w * D::from(0.5)) * D::from(dt), h + w));
    }
    let scaled = field / D::from(scale);
    let scaled_norm = scaled.norm();
    let strength = scaled_norm * D::from(scale);
    if !strength.re().is_finite() {
        return None;
    }
    let rate = kappa * v * strength;
    // turning away from b̂ at rate λ < 0 is turning towards −b̂ at |λ|
    let direction = scaled / scaled_norm;
    let (axis, rate) = if rate.re() > 0.0 {
        (direction, rate)
    } else {
        (-direction, -rate)
    };
    let c0 = h.dot(&axis);
    let across = h - axis * c0;
    let s0 = across.norm();
    if s0.re() == 0.0 {
        // along ±b̂: an equilibrium
        return Some((h * D::from(dt), *h));
    }
    let e = across / s0;
    let lt = rate * D::from(dt);
    let two = D::from(2.0);
    // E = e^{−λt}, g = 1 − E; T = tan(θ₀/2) = s₀/(1 + c₀) = (1 − c₀)/s₀, each form where it
    // does not cancel; tan(Δθ/2) = T g / (1 + T² E)
    let g = -(-lt).exp_m1();
    // 1 − g is E to rounding while E > ½; below, E from its own exponential keeps its digits
    let decay = if g.re() < 0.5 {
        D::one() - g
    } else {
        (-lt).exp()
    };
    let tan_half = if c0.re() >= 0.0 {
        s0 / (D::one() + c0)
    } else {
        (D::one() - c0) / s0
    };
    let tan_half_turn = if tan_half.re() > 1.0 {
        g / (tan_half.recip() + tan_half * decay)
    } else {
        tan_half * g / (D::one() + tan_half * tan_half * decay)
    };
    let turn = tan_half_turn.atan() * two;
    // ∫ cos θ = t + ln(1 − sin²(θ₀/2) g (2 − g)) / λ = t + ln(cos²(θ₀/2) + sin²(θ₀/2) E²) / λ;
    // sin²(θ₀/2) and cos²(θ₀/2), each without cancellation on either side of θ₀ = π/2
    let (sin2_half, cos2_half) = if c0.re() >= 0.0 {
        let sin2 = s0 * s0 / ((D::one() + c0) * two);
        (sin2, (D::one() + c0) * D::from(0.5))
    } else {
        let cos2 = s0 * s0 / ((D::one() - c0) * two);
        ((D::one() - c0) * D::from(0.5), cos2)
    };
    let shrink = sin2_half * g * (two - g);
    let log_ratio = if shrink.re() <= 0.5 {
        (-shrink).ln_1p()
    } else {
        (cos2_half + sin2_half * decay * decay).ln()
    };
    let along = D::from(dt) + log_ratio / rate;
    let sideways = turn / rate;
    // the turn's sine and cosine from τ = tan(Δθ/2)
    let tau2 = tan_half_turn * tan_half_turn;
    let (sin_turn, cos_turn) = (
        tan_half_turn * two / (D::one() + tau2),
        (D::one() - tau2) / (D::one() + tau2),
    );
    let cos_end = c0 * cos_turn + s0 * sin_turn;
    let sin_end = s0 * cos_turn - c0 * sin_turn;
    Some((axis * along + e * sideways, axis * cos_end + e * sin_end))
}
