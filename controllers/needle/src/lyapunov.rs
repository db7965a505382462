//! The Lyapunov-redesign needle steering law (thesis Chapter 3; the derivation,
//! reconstructed because the thesis's appendix is missing, is in docs/decisions/0007).
//!
//! Plant: the tip-heading needle `ṗ = h v`, `ḣ = κ v P_h B` (`P_h = I − hhᵀ`). Errors
//! `e_p = p_d − p`, `e_h = h_d − h`; Lyapunov function
//! `V = ½(αβ²‖e_p‖² + 2β e_pᵀe_h + ‖e_h‖²)` (positive definite iff α > 1, β ≠ 0). With
//! `a = β(αβe_p + e_h)`, `b = βe_p + e_h`, `s = hᵀa`, `c = P_h b`,
//! `N = v_d h_dᵀa + (hᵀḣ_d)(hᵀb)`, the field law
//! `B = (1/(κv)) P_h(ḣ_d + (γ_B + ξ) b)` gives `V̇ = N − v s − (γ_B + ξ)‖c‖²`, and the cases pick
//! `v` and `ξ` so that `V̇ = −γ_v s² − γ_B ‖c‖²`.

use nalgebra::Vector3;
use serde::Serialize;

use crate::ControlError;
use crate::checks::positive;

/// Which form of the law to use.
///
/// # Example
/// ```
/// use steer_needle_steering::LyapunovLaw;
/// assert_eq!(LyapunovLaw::default(), LyapunovLaw::Blended);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LyapunovLaw {
    /// The thesis's Cases 1–4 as written: `v = γ_v s + N/s` in Case 1 (fragile as `s → 0`).
    Literal,
    /// Blended Cases 1/2 (docs/decisions/0007): `D = N − v₀s + γ_v s²`,
    /// `v = v₀ + D s/(s² + ‖c‖²)`, `ξ = D/(s² + ‖c‖²)`, with `v₀ = v_d` (or `γ_p‖e_p‖ sgn(hᵀe_p)`
    /// when `v_d = 0`). Same `V̇` wherever `s² + ‖c‖² > 0`, but `v` stays near `v_d`.
    #[default]
    Blended,
}

/// The case the law used at a step.
///
/// # Example
/// ```
/// use steer_needle_steering::LyapunovCase;
/// assert_eq!(LyapunovCase::Case1.index(), 1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum LyapunovCase {
    /// `s ≠ 0`.
    Case1,
    /// `s = 0`, `c ≠ 0`.
    Case2,
    /// `s = 0`, `c = 0` (off the equilibrium).
    Case3,
    /// `‖e_p‖` within the position tolerance.
    Case4,
}

impl LyapunovCase {
    /// 1 … 4.
    pub fn index(self) -> usize {
        match self {
            Self::Case1 => 1,
            Self::Case2 => 2,
            Self::Case3 => 3,
            Self::Case4 => 4,
        }
    }
}

/// Actuator limits: insertion speed in `[v_min, v_max]` (m/s) and each field axis within
/// `±b_max` (T). When an axis exceeds the limit, the field first gains the component along the
/// heading (which does not steer) that makes its largest axis smallest, and is then scaled as a
/// whole vector (its steering direction kept); it is always computed with the saturated speed.
///
/// # Example
/// ```
/// let s = steer_needle_steering::SteeringLimits::thesis();
/// assert_eq!((s.v_max, s.b_max), (5.6e-3, 0.043));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SteeringLimits {
    /// Smallest speed, m/s (> 0 keeps `B ∝ 1/v` finite).
    pub v_min: f64,
    /// Largest speed, m/s.
    pub v_max: f64,
    /// Largest field per axis, T.
    pub b_max: f64,
}

/// The old name of [`SteeringLimits`] (three unrelated types were called `Saturation`).
#[deprecated(note = "renamed `SteeringLimits`")]
pub type Saturation = SteeringLimits;

impl SteeringLimits {
    /// The thesis's hardware limits: `v ∈ [1 µm/s, 5.6 mm/s]`, `|B_i| ≤ 43 mT`.
    pub fn thesis() -> Self {
        Self {
            v_min: 1e-6,
            v_max: 5.6e-3,
            b_max: 0.043,
        }
    }
}

/// Settings of [`LyapunovController`]; validated by [`LyapunovController::new`].
///
/// Gains follow docs/decisions/0007: `β = β̃/ℓ`, `γ_v = const_v ℓ²/T`, `γ_B = const_B/T`, with an
/// explicit length scale `ℓ` and the trajectory's total time `T`.
///
/// # Example
/// ```
/// let s = steer_needle_steering::LyapunovSettings::for_duration(100.0);
/// assert_eq!((s.alpha, s.beta_tilde, s.length_scale), (3.0, 4.0, 0.01));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LyapunovSettings {
    /// α > 1 (thesis 3).
    pub alpha: f64,
    /// β̃ ≠ 0, dimensionless (thesis β = 4 in its length unit).
    pub beta_tilde: f64,
    /// Length scale ℓ, m (default 10 mm; docs/decisions/0007).
    pub length_scale: f64,
    /// const_v (thesis simulation 0.5).
    pub const_v: f64,
    /// const_B (thesis simulation 1.0; experiments 0.3).
    pub const_b: f64,
    /// Total time T of the trajectory, s.
    pub total_time: f64,
    /// γ_p, 1/s (thesis 1 Hz).
    pub gamma_p: f64,
    /// Case 1 applies while `|s|/β` exceeds this (thesis 1e-4).
    pub s_tolerance: f64,
    /// Case 2 (rather than 3) applies while `‖c‖` exceeds this.
    pub c_tolerance: f64,
    /// Case 4 applies while `‖e_p‖` is below this, m (thesis 0.001 mm).
    pub position_tolerance: f64,
    /// Which law.
    pub law: LyapunovLaw,
    /// Apply the thesis's Eq 3.4 guard on the discrete change of V.
    pub guard: bool,
    /// Actuator limits, if any.
    pub saturation: Option<SteeringLimits>,
}

impl LyapunovSettings {
    /// The thesis's simulation settings for a trajectory of `total_time` seconds.
    pub fn for_duration(total_time: f64) -> Self {
        Self {
            alpha: 3.0,
            beta_tilde: 4.0,
            length_scale: 0.01,
            const_v: 0.5,
            const_b: 1.0,
            total_time,
            gamma_p: 1.0,
            s_tolerance: 1e-4,
            c_tolerance: 1e-6,
            position_tolerance: 1e-6,
            law: LyapunovLaw::Blended,
            guard: true,
            saturation: None,
        }
    }
}

/// The desired motion at one instant: position, unit heading and heading rate along the path
/// followed at speed `v_d`.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// let r = steer_needle_steering::Reference { p: Vector3::zeros(), h: Vector3::z(), h_rate: Vector3::zeros(), v: 1e-3 };
/// assert_eq!(r.v, 1e-3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reference {
    /// `p_d`, m.
    pub p: Vector3<f64>,
    /// `h_d` (unit).
    pub h: Vector3<f64>,
    /// `ḣ_d`, 1/s (perpendicular to `h_d`).
    pub h_rate: Vector3<f64>,
    /// `v_d`, m/s.
    pub v: f64,
}

/// One evaluation of the law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControlOutput {
    /// Insertion speed, m/s.
    pub v: f64,
    /// Field vector, T (perpendicular to the heading unless saturation added a component along it).
    pub field: Vector3<f64>,
    /// The case used.
    pub case: LyapunovCase,
    /// `V` at the current state.
    pub lyapunov: f64,
    /// `V̇` predicted for the commanded (v, B) with the model's κ.
    pub lyapunov_rate: f64,
    /// Whether a saturation limit changed the command.
    pub saturated: bool,
    /// Whether the Eq 3.4 guard changed `v`.
    pub guarded: bool,
}

/// The Lyapunov-redesign controller (see the module docs).
///
/// # Example
/// A target 5 mm ahead along the heading: the needle inserts faster than `v_d` and needs no field.
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::{LyapunovController, LyapunovSettings, Reference};
/// let ctl = LyapunovController::new(LyapunovSettings::for_duration(100.0))?;
/// let r = Reference { p: Vector3::new(0.0, 0.0, 5e-3), h: Vector3::z(), h_rate: Vector3::zeros(), v: 1e-3 };
/// let out = ctl.control(&Vector3::zeros(), &Vector3::z(), &r, 455.0, 0.2)?;
/// assert!(out.v > 1e-3 && out.field.norm() < 1e-12);
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LyapunovController {
    settings: LyapunovSettings,
    beta: f64,
    gamma_v: f64,
    gamma_b: f64,
}

fn finite3(what: &'static str, v: &Vector3<f64>) -> Result<(), ControlError> {
    crate::checks::finite(what, v.as_slice())
}

fn sgn(x: f64) -> f64 {
    if x >= 0.0 { 1.0 } else { -1.0 }
}

impl LyapunovController {
    /// Validates the settings: α > 1, β̃ ≠ 0, positive gains, length scale and time, sane limits.
    ///
    /// # Errors
    /// [`ControlError::Settings`] naming the setting.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::{LyapunovController, LyapunovSettings};
    /// let bad = LyapunovSettings { alpha: 1.0, ..LyapunovSettings::for_duration(10.0) };
    /// assert!(LyapunovController::new(bad).is_err());
    /// ```
    pub fn new(settings: LyapunovSettings) -> Result<Self, ControlError> {
        if !(settings.alpha.is_finite() && settings.alpha > 1.0) {
            return Err(ControlError::Settings {
                name: "alpha",
                why: format!(
                    "must be > 1 for V to be positive definite, got {}",
                    settings.alpha
                ),
            });
        }
        if !(settings.beta_tilde.is_finite() && settings.beta_tilde != 0.0) {
            return Err(ControlError::Settings {
                name: "beta",
                why: format!("must be finite and ≠ 0, got {}", settings.beta_tilde),
            });
        }
        positive("length_scale", settings.length_scale)?;
        positive("const_v", settings.const_v)?;
        positive("const_b", settings.const_b)?;
        positive("total_time", settings.total_time)?;
        positive("gamma_p", settings.gamma_p)?;
        positive("s_tolerance", settings.s_tolerance)?;
        positive("c_tolerance", settings.c_tolerance)?;
        positive("position_tolerance", settings.position_tolerance)?;
        if let Some(s) = settings.saturation {
            positive("v_min", s.v_min)?;
            positive("b_max", s.b_max)?;
            if !(s.v_max.is_finite() && s.v_max > s.v_min) {
                return Err(ControlError::Settings {
                    name: "v_max",
                    why: format!("must exceed v_min = {}, got {}", s.v_min, s.v_max),
                });
            }
        }
        let l = settings.length_scale;
        Ok(Self {
            settings,
            beta: settings.beta_tilde / l,
            gamma_v: settings.const_v * l * l / settings.total_time,
            gamma_b: settings.const_b / settings.total_time,
        })
    }

    /// The settings.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::{LyapunovController, LyapunovSettings};
    /// let c = LyapunovController::new(LyapunovSettings::for_duration(100.0))?;
    /// assert_eq!(c.settings().total_time, 100.0);
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    pub fn settings(&self) -> &LyapunovSettings {
        &self.settings
    }

    /// `(β [1/m], γ_v [m²/s], γ_B [1/s])`.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::{LyapunovController, LyapunovSettings};
    /// let c = LyapunovController::new(LyapunovSettings::for_duration(100.0))?;
    /// let (beta, gv, gb) = c.gains();
    /// assert!((beta - 400.0).abs() < 1e-9 && (gv - 0.5e-6).abs() < 1e-18 && (gb - 0.01).abs() < 1e-15);
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    pub fn gains(&self) -> (f64, f64, f64) {
        (self.beta, self.gamma_v, self.gamma_b)
    }

    /// The position weight `β = β̃ / ℓ` (1/m) of the Lyapunov function.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::{LyapunovController, LyapunovSettings};
    /// let s = LyapunovSettings::for_duration(100.0);
    /// let c = LyapunovController::new(s)?;
    /// assert!((c.beta() * s.length_scale - s.beta_tilde).abs() < 1e-12);
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// `V(e_p, e_h)`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_needle_steering::{LyapunovController, LyapunovSettings};
    /// let c = LyapunovController::new(LyapunovSettings::for_duration(100.0))?;
    /// // e_h only: V = ½‖e_h‖²
    /// assert!((c.lyapunov(&Vector3::zeros(), &Vector3::new(0.0, 0.2, 0.0)) - 0.02).abs() < 1e-15);
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    pub fn lyapunov(&self, e_p: &Vector3<f64>, e_h: &Vector3<f64>) -> f64 {
        let (a, b) = (self.settings.alpha, self.beta);
        0.5 * (a * b * b * e_p.norm_squared() + 2.0 * b * e_p.dot(e_h) + e_h.norm_squared())
    }

    /// The control `(v, B)` for the estimated tip position `p` and heading `h` (normalized here),
    /// the reference, the model's κ (1/(m·T)) and the control period `dt` (for the Eq 3.4 guard).
    ///
    /// # Errors
    /// [`ControlError::Input`] for non-finite inputs, a zero heading, or κ ≤ 0;
    /// [`ControlError::NonFinite`] when the law itself produces a non-finite command (never
    /// replaced silently by another command).
    pub fn control(
        &self,
        p: &Vector3<f64>,
        h: &Vector3<f64>,
        reference: &Reference,
        kappa: f64,
        dt: f64,
    ) -> Result<ControlOutput, ControlError> {
        finite3("position", p)?;
        finite3("heading", h)?;
        finite3("reference position", &reference.p)?;
        finite3("reference heading", &reference.h)?;
        finite3("reference heading rate", &reference.h_rate)?;
        if !(kappa.is_finite() && kappa > 0.0) {
            return Err(ControlError::Input {
                what: "kappa",
                why: format!("must be > 0, got {kappa}"),
            });
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::Input {
                what: "dt",
                why: format!("must be > 0, got {dt}"),
            });
        }
        if !reference.v.is_finite() {
            return Err(ControlError::Input {
                what: "reference speed",
                why: "not finite".into(),
            });
        }
        let hn = h.norm();
        if hn < 1e-9 {
            return Err(ControlError::Input {
                what: "heading",
                why: "zero vector".into(),
            });
        }
        let h = h / hn;
        let st = &self.settings;
        let (alpha, beta, gv, gb, gp) =
            (st.alpha, self.beta, self.gamma_v, self.gamma_b, st.gamma_p);
        let (hd, hd_rate, vd) = (reference.h, reference.h_rate, reference.v);
        let e_p = reference.p - p;
        let e_h = hd - h;
        let a = (e_p * (alpha * beta) + e_h) * beta;
        let b = e_p * beta + e_h;
        let project = |w: &Vector3<f64>| w - h * h.dot(w);
        let s = h.dot(&a);
        let c = project(&b);
        let c2 = c.norm_squared();
        let n = vd * hd.dot(&a) + h.dot(&hd_rate) * h.dot(&b);
        let lyap = self.lyapunov(&e_p, &e_h);
        let along = sgn(h.dot(&e_p));
        let v0 = if vd != 0.0 {
            vd
        } else {
            gp * e_p.norm() * along
        };
        let case = if e_p.norm() <= st.position_tolerance {
            LyapunovCase::Case4
        } else if s.abs() / beta.abs() > st.s_tolerance {
            LyapunovCase::Case1
        } else if c.norm() > st.c_tolerance {
            LyapunovCase::Case2
        } else {
            LyapunovCase::Case3
        };
        let (mut v, xi) = match (case, st.law) {
            (LyapunovCase::Case4, _) => (vd + gp * e_p.norm() * along, 0.0),
            (LyapunovCase::Case3, _) => (gp * e_p.norm() * along, 0.0),
            (LyapunovCase::Case1, LyapunovLaw::Literal) => (gv * s + n / s, 0.0),
            (LyapunovCase::Case2, LyapunovLaw::Literal) => {
                let v = if vd != 0.0 {
                    vd * along
                } else {
                    gp * e_p.norm() * along
                };
                (v, (n - v * s + gv * s * s) / c2)
            }
            (_, LyapunovLaw::Blended) => {
                let d = n - v0 * s + gv * s * s;
                let w = s * s + c2;
                (v0 + d * s / w, d / w)
            }
        };
        let mut saturated = false;
        if let Some(sat) = st.saturation {
            let clipped = v.clamp(sat.v_min, sat.v_max);
            if clipped.to_bits() != v.to_bits() {
                saturated = true;
                v = clipped;
            }
        } else if v.abs() < 1e-12 {
            // B ∝ 1/v: keep it finite without changing the sign of motion
            v = 1e-12 * sgn(v);
        }
        let field_for = |v: f64| project(&(hd_rate + b * (gb + xi))) / (kappa * v);
        let mut field = field_for(v);
        let rate =
            |v: f64, field: &Vector3<f64>| n + c.dot(&hd_rate) - v * s - kappa * v * c.dot(field);
        let mut guarded = false;
        if st.guard && lyap + rate(v, &field) * dt < 0.0 {
            // Eq 3.4: keep B, choose v so that V̇ = −V/Δt
            let denom = s + kappa * c.dot(&field);
            if denom.abs() > 1e-12 * (s.abs() + 1.0) {
                let vc = (vd * hd.dot(&a) + b.dot(&hd_rate) + lyap / dt) / denom;
                if vc.is_finite() {
                    v = match st.saturation {
                        Some(sat) => vc.clamp(sat.v_min, sat.v_max),
                        None => vc,
                    };
                    guarded = true;
                }
            }
        }
        if let Some(sat) = st.saturation
            && field.amax() > sat.b_max
        {
            // the field along h does not steer: add the part that makes the largest axis
            // smallest, then scale what still exceeds (the bound of feasibility.rs)
            let (t, worst) = crate::feasibility::least_infinity_norm(&field, &h);
            field += h * t;
            if worst > sat.b_max {
                field *= sat.b_max / worst;
            }
            saturated = true;
        }
        if !(v.is_finite() && field.iter().all(|x| x.is_finite())) {
            return Err(ControlError::NonFinite {
                case: case.index(),
                v,
                field: [field[0], field[1], field[2]],
            });
        }
        let lyapunov_rate = rate(v, &field);
        // a finite command from extreme inputs can still overflow the reported V and V̇
        if !(lyap.is_finite() && lyapunov_rate.is_finite()) {
            return Err(ControlError::Input {
                what: "state and reference",
                why: format!(
                    "the Lyapunov function V = {lyap} or its rate V̇ = {lyapunov_rate} overflows \
                     (speed {v} m/s): the errors or the reference speed are beyond the law's range"
                ),
            });
        }
        Ok(ControlOutput {
            v,
            field,
            case,
            lyapunov: lyap,
            lyapunov_rate,
            saturated,
            guarded,
        })
    }
}
