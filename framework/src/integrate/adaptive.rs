//! Adaptive DOPRI5 and DOP853 on `f64` with error control and an exact end point.
//!
//! Step-size control follows Hairer's `dopri5.f` / `dop853.f` (PI controller for DOPRI5 with
//! β = 0.04, the combined 5th/3rd-order error estimate of DOP853). Output is only ever the state at
//! the requested end point, reached exactly by the last step (no interpolation).

use nalgebra::SVector;
use serde::Serialize;

use super::rk_stages;
use super::tableau;
use crate::{IntegrationError, ModelError, Plant, plant::ensure_finite};

/// Which embedded pair [`integrate_adaptive`] uses.
///
/// # Example
/// ```
/// use steer_framework::AdaptiveMethod;
/// assert_eq!(AdaptiveMethod::Dop853.order(), 8);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum AdaptiveMethod {
    /// Dormand–Prince 5(4), 6 new evaluations per step (FSAL).
    Dopri5,
    /// Dormand–Prince 8(5,3), 12 new evaluations per step (FSAL).
    Dop853,
}

impl AdaptiveMethod {
    /// Order of the propagated solution.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::AdaptiveMethod;
    /// assert_eq!(AdaptiveMethod::Dopri5.order(), 5);
    /// ```
    pub fn order(self) -> usize {
        match self {
            Self::Dopri5 => 5,
            Self::Dop853 => 8,
        }
    }
}

/// Validated settings of [`integrate_adaptive`].
///
/// Defaults: `rtol = 1e-8`, `atol = 1e-10` (in the state's units), first step chosen
/// automatically, no minimum beyond round-off, `max_steps = 100_000`.
///
/// # Example
/// ```
/// use steer_framework::AdaptiveSettings;
/// let s = AdaptiveSettings::new(1e-10, 1e-12)?.with_max_steps(500)?;
/// assert_eq!(s.max_steps(), 500);
/// assert!(AdaptiveSettings::new(-1.0, 1e-12).is_err());
/// # Ok::<(), steer_framework::IntegrationError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AdaptiveSettings {
    rtol: f64,
    atol: f64,
    h_init: Option<f64>,
    h_min: f64,
    max_steps: usize,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-8,
            atol: 1e-10,
            h_init: None,
            h_min: 0.0,
            max_steps: 100_000,
        }
    }
}

fn invalid(name: &'static str, value: f64, why: &'static str) -> IntegrationError {
    IntegrationError::InvalidSetting { name, value, why }
}

impl AdaptiveSettings {
    /// Relative and absolute tolerances; both finite, `rtol > 0`, `atol ≥ 0`.
    ///
    /// # Errors
    /// [`IntegrationError::InvalidSetting`] for an invalid tolerance.
    pub fn new(rtol: f64, atol: f64) -> Result<Self, IntegrationError> {
        if !(rtol.is_finite() && rtol > 0.0) {
            return Err(invalid("rtol", rtol, "must be finite and > 0"));
        }
        if !(atol.is_finite() && atol >= 0.0) {
            return Err(invalid("atol", atol, "must be finite and >= 0"));
        }
        Ok(Self {
            rtol,
            atol,
            ..Self::default()
        })
    }

    /// First trial step in seconds (default: chosen from the derivative's size).
    ///
    /// # Errors
    /// When `h` is not finite and positive.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::AdaptiveSettings;
    /// assert!(AdaptiveSettings::default().with_initial_step(0.0).is_err());
    /// ```
    pub fn with_initial_step(mut self, h: f64) -> Result<Self, IntegrationError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(invalid("h_init", h, "must be finite and > 0"));
        }
        self.h_init = Some(h);
        Ok(self)
    }

    /// Smallest step in seconds before giving up with [`IntegrationError::StepSizeTooSmall`].
    ///
    /// # Errors
    /// When `h` is negative or not finite.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::AdaptiveSettings;
    /// assert!(AdaptiveSettings::default().with_min_step(1e-12).is_ok());
    /// ```
    pub fn with_min_step(mut self, h: f64) -> Result<Self, IntegrationError> {
        if !(h.is_finite() && h >= 0.0) {
            return Err(invalid("h_min", h, "must be finite and >= 0"));
        }
        self.h_min = h;
        Ok(self)
    }

    /// Step budget (accepted plus rejected) before [`IntegrationError::TooManySteps`].
    ///
    /// # Errors
    /// When `n` is 0.
    pub fn with_max_steps(mut self, n: usize) -> Result<Self, IntegrationError> {
        if n == 0 {
            return Err(invalid("max_steps", 0.0, "must be >= 1"));
        }
        self.max_steps = n;
        Ok(self)
    }

    /// Relative tolerance.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::AdaptiveSettings;
    /// assert_eq!(AdaptiveSettings::default().rtol(), 1e-8);
    /// ```
    pub fn rtol(&self) -> f64 {
        self.rtol
    }

    /// Absolute tolerance.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::AdaptiveSettings;
    /// assert_eq!(AdaptiveSettings::default().atol(), 1e-10);
    /// ```
    pub fn atol(&self) -> f64 {
        self.atol
    }

    /// Step budget.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::AdaptiveSettings;
    /// assert_eq!(AdaptiveSettings::default().max_steps(), 100_000);
    /// ```
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }
}

/// Work done by one [`integrate_adaptive`] call.
///
/// # Example
/// ```
/// use steer_framework::AdaptiveStats;
/// let s = AdaptiveStats::default();
/// assert_eq!(s.accepted + s.rejected, 0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct AdaptiveStats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Derivative evaluations.
    pub evaluations: usize,
}

struct Controller {
    /// Exponent of the error in the step factor.
    expo: f64,
    /// PI memory exponent (0 for DOP853, 0.04 for DOPRI5).
    beta: f64,
    /// Largest shrink factor `1/fac_min`.
    shrink_max: f64,
    /// Largest growth factor.
    grow_max: f64,
}

const SAFETY: f64 = 0.9;

fn controller(method: AdaptiveMethod) -> Controller {
    match method {
        AdaptiveMethod::Dopri5 => Controller {
            expo: 0.2 - 0.04 * 0.75,
            beta: 0.04,
            shrink_max: 5.0,
            grow_max: 10.0,
        },
        AdaptiveMethod::Dop853 => Controller {
            expo: 1.0 / 8.0,
            beta: 0.0,
            shrink_max: 3.0,
            grow_max: 6.0,
        },
    }
}

/// Stages of one embedded step; returns (new state, scaled error norm, f at the new point).
struct Trial<const NX: usize> {
    next: SVector<f64, NX>,
    error: f64,
    f_next: SVector<f64, NX>,
}

fn weighted_sum<const S: usize, const NX: usize>(
    k: &[SVector<f64, NX>; S],
    w: &[f64; S],
) -> SVector<f64, NX> {
    let mut out = SVector::<f64, NX>::zeros();
    for (ki, &wi) in k.iter().zip(w.iter()) {
        if wi != 0.0 {
            out += ki * wi;
        }
    }
    out
}

fn scale<const NX: usize>(
    x: &SVector<f64, NX>,
    next: &SVector<f64, NX>,
    s: &AdaptiveSettings,
) -> SVector<f64, NX> {
    x.zip_map(next, |a, b| s.atol + s.rtol * a.abs().max(b.abs()))
}

#[expect(
    clippy::too_many_arguments,
    reason = "private kernel mirrors the step's inputs"
)]
fn trial<P, const NX: usize, const NU: usize, const NP: usize>(
    method: AdaptiveMethod,
    plant: &P,
    x: &SVector<f64, NX>,
    f0: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    h: f64,
    settings: &AdaptiveSettings,
) -> Result<Trial<NX>, ModelError>
where
    P: Plant<NX, NU, NP>,
{
    let n = NX.max(1) as f64;
    match method {
        AdaptiveMethod::Dopri5 => {
            // stages 1–6; stage 7 is f(t + h, next), the FSAL value (its weight in b is 0)
            let tab = &tableau::DOPRI5;
            let mut k = rk_stages(tab, plant, x, Some(*f0), 6, u, p, t, h)?;
            let next = x + weighted_sum(&k, &tab.b) * h;
            let f_next = plant.derivative(&next, u, p, t + h)?;
            k[6] = f_next;
            let sk = scale(x, &next, settings);
            let e = (weighted_sum(&k, &tableau::DOPRI5_ERROR) * h).component_div(&sk);
            Ok(Trial {
                next,
                error: (e.dot(&e) / n).sqrt(),
                f_next,
            })
        }
        AdaptiveMethod::Dop853 => {
            let tab = &tableau::DOP853;
            let k = rk_stages(tab, plant, x, Some(*f0), 12, u, p, t, h)?;
            let incr = weighted_sum(&k, &tab.b);
            let next = x + incr * h;
            let f_next = plant.derivative(&next, u, p, t + h)?;
            let sk = scale(x, &next, settings);
            let e5 = weighted_sum(&k, &tableau::DOP853_ERROR5).component_div(&sk);
            let e3 = (incr - weighted_sum(&k, &tableau::DOP853_ERROR3)).component_div(&sk);
            let (err5, err3) = (e5.dot(&e5), e3.dot(&e3));
            let mut deno = err5 + 0.01 * err3;
            if deno <= 0.0 {
                deno = 1.0;
            }
            Ok(Trial {
                next,
                error: h.abs() * err5 * (1.0 / (n * deno)).sqrt(),
                f_next,
            })
        }
    }
}

/// Hairer's starting-step heuristic.
#[expect(
    clippy::too_many_arguments,
    reason = "private kernel mirrors the step's inputs"
)]
fn initial_step<P, const NX: usize, const NU: usize, const NP: usize>(
    plant: &P,
    x: &SVector<f64, NX>,
    f0: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    span: f64,
    order: usize,
    s: &AdaptiveSettings,
) -> Result<f64, ModelError>
where
    P: Plant<NX, NU, NP>,
{
    let n = NX.max(1) as f64;
    let sk = x.map(|v| s.atol + s.rtol * v.abs());
    let dnf = (f0.component_div(&sk).norm_squared() / n).sqrt();
    let dny = (x.component_div(&sk).norm_squared() / n).sqrt();
    // Hairer compares the squared norms with 1e-10
    let mut h = if dnf <= 1e-5 || dny <= 1e-5 {
        1e-6
    } else {
        0.01 * dny / dnf
    };
    h = h.min(span);
    let x1 = x + f0 * h;
    let f1 = plant.derivative(&x1, u, p, t + h)?;
    let der2 = ((f1 - f0).component_div(&sk).norm_squared() / n).sqrt() / h;
    let der12 = der2.max(dnf);
    let h1 = if der12 <= 1e-15 {
        (h * 1e-3).max(1e-6)
    } else {
        (0.01 / der12).powf(1.0 / order as f64)
    };
    Ok((100.0 * h).min(h1).min(span))
}

/// Integrates `ẋ = f(x, u, p, t)` from `t0` to exactly `t1 > t0` with `u` held constant.
///
/// Returns the state at `t1` and the work done. Intended for truth simulation; for Jacobians use a
/// fixed-step [`crate::Integrator`].
///
/// # Errors
/// [`IntegrationError::InvalidSetting`] for a bad time span or initial state,
/// [`IntegrationError::Model`] for a model failure (including non-finite derivatives),
/// [`IntegrationError::StepSizeTooSmall`] or [`IntegrationError::TooManySteps`] when the error
/// control cannot reach `t1`.
///
/// # Example
/// The harmonic oscillator `y'' = −y`, `y(0) = (1, 0)`, to `t = 2`:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{integrate_adaptive, AdaptiveMethod, AdaptiveSettings};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Oscillator;
/// # impl Plant<2, 0> for Oscillator {
/// #     fn states(&self) -> [Signal; 2] { [Signal::new("y", ""), Signal::new("dy", "")] }
/// #     fn inputs(&self) -> [Signal; 0] { [] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 2>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 2>, ModelError> { Ok(SVector::from([x[1], -x[0]])) }
/// # }
/// let s = AdaptiveSettings::new(1e-10, 1e-10)?;
/// let (y, stats) = integrate_adaptive(AdaptiveMethod::Dop853, &Oscillator, &SVector::from([1.0, 0.0]),
///     &SVector::zeros(), &SVector::zeros(), 0.0, 2.0, &s)?;
/// assert!((y[0] - 2.0f64.cos()).abs() < 1e-9);
/// assert!(stats.accepted > 0);
/// # Ok::<(), steer_framework::IntegrationError>(())
/// ```
pub fn integrate_adaptive<P, const NX: usize, const NU: usize, const NP: usize>(
    method: AdaptiveMethod,
    plant: &P,
    x0: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t0: f64,
    t1: f64,
    settings: &AdaptiveSettings,
) -> Result<(SVector<f64, NX>, AdaptiveStats), IntegrationError>
where
    P: Plant<NX, NU, NP>,
{
    if !(t0.is_finite() && t1.is_finite()) {
        return Err(invalid("t1", t1, "time span must be finite"));
    }
    let span = t1 - t0;
    if span < 0.0 {
        return Err(invalid("t1", t1, "must not precede t0"));
    }
    ensure_finite(x0, &plant.states(), "state", t0)?;
    ensure_finite(u, &plant.inputs(), "input", t0)?;
    ensure_finite(p, &plant.parameters(), "parameter", t0)?;
    let mut stats = AdaptiveStats::default();
    if span == 0.0 {
        return Ok((*x0, stats));
    }
    let ctrl = controller(method);
    let mut x = *x0;
    let mut t = t0;
    let mut f = plant.derivative(&x, u, p, t)?;
    ensure_finite(&f, &plant.states(), "derivative", t)?;
    stats.evaluations += 1;
    let mut h = match settings.h_init {
        Some(h) => h.min(span),
        None => {
            stats.evaluations += 1;
            initial_step(plant, &x, &f, u, p, t, span, method.order(), settings)?
        }
    };
    let mut fac_old: f64 = 1e-4;
    let mut last_rejected = false;
    let evals_per_step = match method {
        AdaptiveMethod::Dopri5 => 6,
        AdaptiveMethod::Dop853 => 12,
    };
    let round_off = 10.0 * f64::EPSILON;
    loop {
        if stats.accepted + stats.rejected >= settings.max_steps {
            return Err(IntegrationError::TooManySteps {
                t,
                steps: stats.accepted + stats.rejected,
            });
        }
        let remaining = t1 - t;
        let last = h * 1.01 >= remaining;
        if last {
            h = remaining;
        }
        if !last && (h < settings.h_min || h <= round_off * t.abs().max(1.0)) {
            return Err(IntegrationError::StepSizeTooSmall { t, h });
        }
        let step = trial(method, plant, &x, &f, u, p, t, h, settings)?;
        stats.evaluations += evals_per_step;
        let err = if step.error.is_finite() {
            step.error
        } else {
            f64::INFINITY
        };
        let fac11 = err.powf(ctrl.expo);
        let fac =
            (fac11 / fac_old.powf(ctrl.beta) / SAFETY).clamp(1.0 / ctrl.grow_max, ctrl.shrink_max);
        if err <= 1.0 && step.next.iter().all(|v| v.is_finite()) {
            fac_old = err.max(1e-4);
            stats.accepted += 1;
            x = step.next;
            f = step.f_next;
            if last {
                return Ok((x, stats));
            }
            t += h;
            let mut h_new = h / fac;
            if last_rejected {
                h_new = h_new.min(h);
            }
            last_rejected = false;
            h = h_new;
        } else {
            stats.rejected += 1;
            last_rejected = true;
            let shrink = if err.is_finite() {
                (fac11 / SAFETY).min(ctrl.shrink_max)
            } else {
                ctrl.shrink_max
            };
            h /= shrink.max(1.0);
        }
    }
}
