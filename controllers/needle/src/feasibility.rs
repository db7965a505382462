//! Can the needle follow a path? Curvature against the field's reach under per-axis saturation,
//! and the trailing wire's angle to the tip (docs/decisions/0011-feasible-paths-and-planning.md).
//!
//! **Curvature.** The tip turns at `ḣ = κ v P_h B`, so the path curvature is `κ |P_h B|`, and
//! only the field across the heading steers: the part along `h` is free. A turn with unit
//! normal `n` (⊥ `h`) at curvature `k` needs `B = (k/κ) n + t h` for some `t`, and the per-axis
//! box `|B_i| ≤ B_max` allows it iff `k ≤ κ B_max / g(h, n)` with
//! `g(h, n) = min_t ‖n + t h‖_∞`. Because `‖n‖₂ = 1`, `g ∈ [1/√3, 1]`: the bound is `κ B_max`
//! when the turn is about a coil axis and up to `√3 κ B_max` toward a cube diagonal.
//!
//! **Wire angle.** The thesis's own wire kinematics (Eq 2.2–2.3) relax the wire's heading `h_w`
//! toward the tip's `h_t` over a length `r_w`: `dh_w/dσ = (1/r_w) (I − h_w h_wᵀ) h_t`. On a
//! circle of curvature `k` the tip leads the wire by `asin(k r_w)`; for `k r_w ≥ 1` the wire
//! cannot keep up. The thesis found the model to break near 45° (§3.7.1).

use nalgebra::Vector3;
use serde::Serialize;

use crate::ControlError;
use crate::paths::Path;

/// The needle's and the hardware's limits, and the fraction of each that a path may use.
///
/// # Example
/// ```
/// let l = steer_needle_steering::feasibility::NeedleLimits::thesis();
/// assert!((l.curvature_floor() - 455.0 * 0.043).abs() < 1e-12); // 19.6 1/m: radius 51 mm
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NeedleLimits {
    /// Curvature gain κ, 1/(m·T).
    pub kappa: f64,
    /// Largest field per axis, T.
    pub b_max: f64,
    /// Length over which the wire's heading relaxes toward the tip's, m.
    pub wire_relaxation_length: f64,
    /// Wire-to-tip angle at which the model breaks, rad.
    pub wire_angle_break: f64,
    /// Share of the curvature bound a path may use (1 = the hardware's limit).
    pub curvature_fraction: f64,
    /// Share of the wire-angle break a path may use.
    pub wire_angle_fraction: f64,
}

impl NeedleLimits {
    /// The thesis's hardware: κ = 455 1/(m·T), 43 mT per axis, the wire relaxing over 22 mm
    /// (fitted to the thesis's κ against field strength, docs/decisions/0011), break at 45°; the
    /// whole of both limits (the check `needle track` applies).
    pub fn thesis() -> Self {
        Self {
            kappa: 455.0,
            b_max: 0.043,
            wire_relaxation_length: 0.022,
            wire_angle_break: std::f64::consts::FRAC_PI_4,
            curvature_fraction: 1.0,
            wire_angle_fraction: 1.0,
        }
    }

    /// The same limits with planning margins: `curvature` of the curvature bound and
    /// `wire_angle` of the break angle (the planner defaults to 0.8 and 0.5).
    ///
    /// # Example
    /// ```
    /// let l = steer_needle_steering::feasibility::NeedleLimits::thesis().with_fractions(0.8, 0.5);
    /// assert_eq!((l.curvature_fraction, l.wire_angle_fraction), (0.8, 0.5));
    /// ```
    pub fn with_fractions(self, curvature: f64, wire_angle: f64) -> Self {
        Self {
            curvature_fraction: curvature,
            wire_angle_fraction: wire_angle,
            ..self
        }
    }

    /// Checks that every limit is finite and positive and each fraction in `(0, 1]`.
    ///
    /// # Errors
    /// [`ControlError::Settings`] naming the bad value.
    ///
    /// # Example
    /// ```
    /// let mut l = steer_needle_steering::feasibility::NeedleLimits::thesis();
    /// l.b_max = -1.0;
    /// assert!(l.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), ControlError> {
        use crate::checks::positive;
        positive("kappa", self.kappa)?;
        positive("b_max", self.b_max)?;
        positive("wire_relaxation_length", self.wire_relaxation_length)?;
        positive("wire_angle_break", self.wire_angle_break)?;
        for (name, f) in [
            ("curvature_fraction", self.curvature_fraction),
            ("wire_angle_fraction", self.wire_angle_fraction),
        ] {
            if !(f.is_finite() && f > 0.0 && f <= 1.0) {
                return Err(ControlError::Settings {
                    name,
                    why: format!("must lie in (0, 1], got {f}"),
                });
            }
        }
        if self.wire_angle_break >= std::f64::consts::FRAC_PI_2 {
            return Err(ControlError::Settings {
                name: "wire_angle_break",
                why: "must be below 90°".into(),
            });
        }
        Ok(())
    }

    /// The curvature bound in the worst direction (a turn about a coil axis), `κ B_max`, 1/m.
    pub fn curvature_floor(&self) -> f64 {
        self.kappa * self.b_max
    }

    /// The hardware's curvature bound for heading `h` turning toward `normal` (both unit,
    /// orthogonal), 1/m: `κ B_max / min_t ‖n + t h‖_∞` (module docs).
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// let l = steer_needle_steering::feasibility::NeedleLimits::thesis();
    /// let about_axis = l.curvature_bound(&Vector3::z(), &Vector3::x());
    /// let diagonal = l.curvature_bound(&Vector3::z(), &Vector3::new(1.0, 1.0, 0.0).normalize());
    /// assert!((about_axis - l.curvature_floor()).abs() < 1e-12);
    /// assert!((diagonal / about_axis - 2f64.sqrt()).abs() < 1e-12);
    /// ```
    pub fn curvature_bound(&self, h: &Vector3<f64>, normal: &Vector3<f64>) -> f64 {
        self.kappa * self.b_max / least_infinity_norm(normal, h).1
    }

    /// The largest curvature a planner may use in every direction: the smaller of the
    /// curvature fraction of `κ B_max` and the curvature whose steady wire angle is the allowed
    /// fraction of the break, `sin(f_w θ_break)/r_w`; with the binding limit.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::feasibility::{BindingLimit, NeedleLimits};
    /// let (k, why) = NeedleLimits::thesis().with_fractions(0.8, 0.5).planning_curvature();
    /// assert!((k - 0.8 * 455.0 * 0.043).abs() < 1e-12 && why == BindingLimit::Curvature);
    /// ```
    pub fn planning_curvature(&self) -> (f64, BindingLimit) {
        let by_field = self.curvature_fraction * self.curvature_floor();
        let by_wire =
            (self.wire_angle_fraction * self.wire_angle_break).sin() / self.wire_relaxation_length;
        if by_field <= by_wire {
            (by_field, BindingLimit::Curvature)
        } else {
            (by_wire, BindingLimit::WireAngle)
        }
    }
}

/// Which limit binds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BindingLimit {
    /// The field's reach, `κ B_max` under per-axis saturation.
    Curvature,
    /// The wire-to-tip angle.
    WireAngle,
}

impl BindingLimit {
    /// The name used in messages and JSON.
    ///
    /// # Example
    /// ```
    /// assert_eq!(steer_needle_steering::feasibility::BindingLimit::WireAngle.name(), "wire angle");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            Self::Curvature => "curvature",
            Self::WireAngle => "wire angle",
        }
    }
}

/// `(t, min_t ‖n + t h‖_∞)`: the component along `h` that makes the largest axis of `n + t h`
/// smallest. The function is convex and piecewise linear, so its minimum lies at `t = 0` or
/// where two of the `±(n_i + t h_i)` cross; every candidate is evaluated.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::feasibility::least_infinity_norm;
/// // n = (0.8, −0.6, 0), h = (0.6, 0.8, 0): t = −1/7 balances the two axes at 5/7
/// let (t, g) = least_infinity_norm(&Vector3::new(0.8, -0.6, 0.0), &Vector3::new(0.6, 0.8, 0.0));
/// assert!((t + 1.0 / 7.0).abs() < 1e-12 && (g - 5.0 / 7.0).abs() < 1e-12);
/// ```
pub fn least_infinity_norm(n: &Vector3<f64>, h: &Vector3<f64>) -> (f64, f64) {
    let value = |t: f64| (n + h * t).amax();
    let mut best = (0.0, value(0.0));
    for i in 0..3 {
        for j in 0..3 {
            if i == j {
                continue;
            }
            for sign in [1.0, -1.0] {
                // n_i + t h_i = sign (n_j + t h_j)
                let denom = h[i] - sign * h[j];
                if denom.abs() > 1e-15 {
                    let t = (sign * n[j] - n[i]) / denom;
                    let v = value(t);
                    if v < best.1 {
                        best = (t, v);
                    }
                }
            }
        }
    }
    best
}

/// Where a path comes closest to, or goes beyond, one limit.
///
/// # Example
/// A quarter circle of 40 mm radius: curvature 25 1/m against the thesis's κ B_max ≈ 19.6 1/m:
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::feasibility::{check_path, BindingLimit, NeedleLimits};
/// use steer_needle_steering::paths::Circle;
/// let tight = Circle::new(Vector3::new(-0.04, 0.0, 0.0), 0.04, Vector3::x(), Vector3::z(), 1.5)?;
/// let c = check_path(&tight, &NeedleLimits::thesis())?.curvature;
/// assert_eq!(c.limit, BindingLimit::Curvature);
/// assert!((c.value - 25.0).abs() < 1e-6 && (c.ratio - c.value / c.allowed).abs() < 1e-12);
/// assert!(c.to_string().starts_with("curvature 25.00 1/m"));
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LimitUse {
    /// Which limit.
    pub limit: BindingLimit,
    /// Largest value over the allowed value (> 1: violated).
    pub ratio: f64,
    /// Arc length there, m.
    pub sigma_m: f64,
    /// Path point there, m.
    pub position_m: [f64; 3],
    /// The path's value there: curvature in 1/m or the wire angle in degrees.
    pub value: f64,
    /// The allowed value there, same unit.
    pub allowed: f64,
}

impl LimitUse {
    /// Records the point `(sigma, position)` when `value/allowed` is the worst ratio so far.
    fn keep_worse(&mut self, sigma: f64, position_m: [f64; 3], value: f64, allowed: f64) {
        let ratio = value / allowed;
        if ratio > self.ratio {
            *self = Self {
                ratio,
                sigma_m: sigma,
                position_m,
                value,
                allowed,
                ..*self
            };
        }
    }
}

impl std::fmt::Display for LimitUse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = match self.limit {
            BindingLimit::Curvature => "1/m",
            BindingLimit::WireAngle => "°",
        };
        write!(
            f,
            "{} {:.2} {unit} at σ = {:.1} mm (x, y, z = {:.1}, {:.1}, {:.1} mm) against {:.2} {unit} allowed ({:.0} % of it)",
            self.limit.name(),
            self.value,
            self.sigma_m * 1e3,
            self.position_m[0] * 1e3,
            self.position_m[1] * 1e3,
            self.position_m[2] * 1e3,
            self.allowed,
            self.ratio * 100.0
        )
    }
}

/// The outcome of [`check_path`]: the worst use of each limit along the path.
///
/// # Example
/// A gentle arc of 100 mm radius (10 1/m) keeps both limits:
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::feasibility::{check_path, NeedleLimits, CHECK_STEP};
/// use steer_needle_steering::paths::Circle;
/// let gentle = Circle::new(Vector3::new(-0.1, 0.0, 0.0), 0.1, Vector3::x(), Vector3::z(), 0.5)?;
/// let f = check_path(&gentle, &NeedleLimits::thesis())?;
/// assert!(f.feasible && f.curvature.ratio < 1.0 && f.wire_angle.ratio < 1.0);
/// assert!(f.violation().is_none() && f.require().is_ok() && f.step_m == CHECK_STEP);
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Feasibility {
    /// Whether both limits hold everywhere (to 1e-6 relative).
    pub feasible: bool,
    /// The worst curvature.
    pub curvature: LimitUse,
    /// The worst wire angle.
    pub wire_angle: LimitUse,
    /// Arc-length step of the check, m.
    pub step_m: f64,
    /// The limits checked.
    pub limits: NeedleLimits,
}

impl Feasibility {
    /// The worse violated limit, if any.
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_needle_steering::feasibility::{check_path, BindingLimit, NeedleLimits};
    /// use steer_needle_steering::paths::Circle;
    /// let tight = Circle::new(Vector3::new(-0.04, 0.0, 0.0), 0.04, Vector3::x(), Vector3::z(), 1.5)?;
    /// let worst = check_path(&tight, &NeedleLimits::thesis())?.violation();
    /// assert_eq!(worst.map(|v| v.limit), Some(BindingLimit::Curvature));
    /// # Ok::<(), steer_needle_steering::ControlError>(())
    /// ```
    pub fn violation(&self) -> Option<LimitUse> {
        let worst = if self.curvature.ratio >= self.wire_angle.ratio {
            self.curvature
        } else {
            self.wire_angle
        };
        (!self.feasible).then_some(worst)
    }

    /// `Err` with the worse violation when the path is infeasible.
    ///
    /// # Errors
    /// [`ControlError::InfeasiblePath`] saying which limit, where and by how much.
    pub fn require(&self) -> Result<(), ControlError> {
        match self.violation() {
            Some(v) => Err(ControlError::InfeasiblePath(Box::new(v))),
            None => Ok(()),
        }
    }
}

/// Arc-length step of [`check_path`], m (0.5 mm: curvature of splines varies over millimetres).
pub const CHECK_STEP: f64 = 5e-4;

/// Checks `path` against `limits` every [`CHECK_STEP`] of arc length (and at its end): the
/// curvature against [`NeedleLimits::curvature_bound`] in its own direction, and the wire angle
/// from the relaxation model (the wire starts along the path's first heading, RK4 in σ).
///
/// # Errors
/// [`ControlError::Settings`] for invalid limits.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_needle_steering::feasibility::{check_path, NeedleLimits};
/// use steer_needle_steering::paths::Circle;
/// let limits = NeedleLimits::thesis();
/// // a quarter circle at 40 mm radius turning about the y axis: 25 1/m > κ B_max = 19.6 1/m
/// let tight = Circle::new(Vector3::new(-0.04, 0.0, 0.0), 0.04, Vector3::x(), Vector3::z(), 1.5)?;
/// let f = check_path(&tight, &limits)?;
/// assert!(!f.feasible && f.curvature.ratio > 1.27 && f.require().is_err());
/// # Ok::<(), steer_needle_steering::ControlError>(())
/// ```
pub fn check_path(path: &dyn Path, limits: &NeedleLimits) -> Result<Feasibility, ControlError> {
    limits.validate()?;
    let length = path.length();
    if !(length.is_finite() && length > 0.0) {
        return Err(ControlError::Input {
            what: "path",
            why: format!("length must be finite and positive, got {length}"),
        });
    }
    let steps = (length / CHECK_STEP).ceil().max(1.0) as usize;
    let ds = length / steps as f64;
    let start = path.at(0.0);
    let mut wire = start.h;
    let empty = |limit, allowed| LimitUse {
        limit,
        ratio: 0.0,
        sigma_m: 0.0,
        position_m: [start.p[0], start.p[1], start.p[2]],
        value: 0.0,
        allowed,
    };
    let angle_allowed = (limits.wire_angle_fraction * limits.wire_angle_break).to_degrees();
    let mut curvature = empty(
        BindingLimit::Curvature,
        limits.curvature_fraction * limits.curvature_floor(),
    );
    let mut wire_angle = empty(BindingLimit::WireAngle, angle_allowed);
    let relax = |w: &Vector3<f64>, tip: &Vector3<f64>| {
        (tip - w * w.dot(tip)) / limits.wire_relaxation_length
    };
    for k in 0..=steps {
        let sigma = (k as f64 * ds).min(length);
        let pt = path.at(sigma);
        if pt.p.iter().chain(pt.h.iter()).any(|v| !v.is_finite()) {
            return Err(ControlError::Input {
                what: "path",
                why: format!("non-finite point at σ = {sigma} m"),
            });
        }
        let position_m = [pt.p[0], pt.p[1], pt.p[2]];
        let k_norm = pt.curvature.norm();
        if k_norm > 0.0 {
            let allowed =
                limits.curvature_fraction * limits.curvature_bound(&pt.h, &(pt.curvature / k_norm));
            curvature.keep_worse(sigma, position_m, k_norm, allowed);
        }
        if k > 0 {
            // RK4 over [σ − ds, σ] with the tip heading at the ends and the middle
            let (h0, h1) = (path.at(sigma - ds).h, pt.h);
            let hm = path.at(sigma - 0.5 * ds).h;
            let k1 = relax(&wire, &h0);
            let k2 = relax(&(wire + k1 * (0.5 * ds)), &hm);
            let k3 = relax(&(wire + k2 * (0.5 * ds)), &hm);
            let k4 = relax(&(wire + k3 * ds), &h1);
            wire += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (ds / 6.0);
            wire = wire.try_normalize(1e-12).unwrap_or(h1);
        }
        let angle = wire.dot(&pt.h).clamp(-1.0, 1.0).acos().to_degrees();
        wire_angle.keep_worse(sigma, position_m, angle, angle_allowed);
    }
    let tolerance = 1.0 + 1e-6;
    Ok(Feasibility {
        feasible: curvature.ratio <= tolerance && wire_angle.ratio <= tolerance,
        curvature,
        wire_angle,
        step_m: ds,
        limits: *limits,
    })
}
