//! Shooting solver: damped Newton on the base wrench, continuation for large loads.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::Serialize;
use steer_framework::{Outcome, Reason};

use super::rod::{CatheterParams, RodState};

/// Controls and external loads of one solve (SI units, world frame).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// let i = steer_plants::catheter::CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.0));
/// assert_eq!(i.tip_force, Vector3::zeros());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CatheterInput {
    /// Free length L, m.
    pub length: f64,
    /// Uniform field B, T.
    pub field: Vector3<f64>,
    /// External tip force, N.
    pub tip_force: Vector3<f64>,
    /// External tip moment, N·m.
    pub tip_moment: Vector3<f64>,
    /// Field gradient `∂B/∂p` (T/m; `G[(i, j)] = ∂B_i/∂p_j`, symmetric and traceless for a
    /// source-free field). It adds the force `Gᵀ (R m_b)` at the magnet; a nonzero gradient makes
    /// the base force depend on the tip orientation, so the solver shoots on the full wrench.
    pub field_gradient: Matrix3<f64>,
}

impl CatheterInput {
    /// Length and field, no external tip wrench.
    pub fn new(length: f64, field: Vector3<f64>) -> Self {
        Self {
            length,
            field,
            tip_force: Vector3::zeros(),
            tip_moment: Vector3::zeros(),
            field_gradient: Matrix3::zeros(),
        }
    }

    /// Whether the base force is known in closed form (no field gradient), so shooting on the
    /// base moment alone is exact.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// let mut i = steer_plants::catheter::CatheterInput::new(0.05, Vector3::zeros());
    /// assert!(i.fast_path_applies());
    /// i.field_gradient = Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, -0.2));
    /// assert!(!i.fast_path_applies());
    /// ```
    pub fn fast_path_applies(&self) -> bool {
        self.field_gradient.iter().all(|g| *g == 0.0)
    }

    fn scaled(&self, s: f64) -> Self {
        Self {
            length: self.length,
            field: self.field * s,
            tip_force: self.tip_force * s,
            tip_moment: self.tip_moment * s,
            field_gradient: self.field_gradient * s,
        }
    }
}

/// Solver settings.
///
/// # Example
/// ```
/// let s = steer_plants::catheter::SolveSettings::default();
/// assert_eq!((s.max_iterations, s.full_wrench), (50, false));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolveSettings {
    /// Scaled residual tolerance (default 1e-10).
    pub tolerance: f64,
    /// Newton iteration limit (default 50).
    pub max_iterations: usize,
    /// Shoot on the full base wrench (6 unknowns) even when the base force is known (default off;
    /// a field gradient always uses the full wrench).
    pub full_wrench: bool,
}

impl Default for SolveSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 50,
            full_wrench: false,
        }
    }
}

/// A failed solve.
///
/// # Example
/// ```
/// let e = steer_plants::catheter::CatheterError::InvalidInput("L must be > 0".into());
/// assert!(e.to_string().contains("L must"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CatheterError {
    /// Invalid input (L ≤ 0, non-finite values).
    #[error("invalid catheter input: {0}")]
    InvalidInput(String),
    /// Newton did not converge.
    #[error("no convergence after {iterations} iterations (scaled residual {residual:e})")]
    NoConvergence {
        /// Iterations run.
        iterations: usize,
        /// Last scaled residual.
        residual: f64,
    },
    /// Newton stalled above the tolerance: no step along its direction lowers the residual (the
    /// floor that rounding in the integration sets for this rod and step count).
    #[error(
        "Newton stalled after {iterations} iterations at scaled residual {residual:e}, above the tolerance \
         {tolerance:e}: no step along its direction lowers it; {hint}",
        hint = stall_hint(*residual, *tolerance)
    )]
    Stalled {
        /// Iterations run.
        iterations: usize,
        /// The lowest scaled residual reached.
        residual: f64,
        /// The tolerance asked for.
        tolerance: f64,
    },
    /// The Newton Jacobian of the shooting map was singular.
    #[error("singular shooting Jacobian at iteration {iterations} (scaled residual {residual:e})")]
    SingularJacobian {
        /// Iteration.
        iterations: usize,
        /// Scaled residual there.
        residual: f64,
    },
}

/// What to change after a stall: near the tolerance it is rounding (loosen it, or integrate in
/// fewer steps); far from it the guess is outside Newton's basin (ramp the loads in more steps).
fn stall_hint(residual: f64, tolerance: f64) -> String {
    if residual < 1e3 * tolerance {
        format!(
            "that is the floor rounding in the integration sets: loosen the tolerance to about {:e} \
             or integrate in fewer steps",
            10.0 * residual
        )
    } else {
        "the start is outside Newton's basin: ramp the loads in more continuation steps".to_string()
    }
}

impl CatheterError {
    /// The failure as the [`Outcome`] every iterative method of steer reports: an invalid input
    /// or a singular Jacobian diverged, a non-finite residual diverged, a finite one ran into the
    /// iteration limit.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Outcome, Reason};
    /// use steer_plants::catheter::CatheterError;
    /// let e = CatheterError::NoConvergence { iterations: 50, residual: 1e-3 };
    /// assert_eq!(e.outcome(), Outcome::IterationLimit);
    /// let e = CatheterError::NoConvergence { iterations: 3, residual: f64::NAN };
    /// assert_eq!(e.outcome().reason(), Some(Reason::NonFinite));
    /// ```
    pub fn outcome(&self) -> Outcome {
        match self {
            Self::NoConvergence { residual, .. } if residual.is_finite() => Outcome::IterationLimit,
            Self::Stalled { iterations, .. } => Outcome::diverged(
                Reason::NoProgress,
                self.to_string(),
                Some(*iterations),
                None,
            ),
            Self::NoConvergence { iterations, .. } => {
                Outcome::diverged(Reason::NonFinite, self.to_string(), Some(*iterations), None)
            }
            Self::SingularJacobian { iterations, .. } => Outcome::diverged(
                Reason::NotPositiveDefinite,
                self.to_string(),
                Some(*iterations),
                None,
            ),
            Self::InvalidInput(_) => {
                Outcome::diverged(Reason::ModelFailure, self.to_string(), None, None)
            }
        }
    }
}

/// Sensitivities of the converged shooting map `x ↦ (r, p_tip, h_tip)` (scaled unknowns), kept
/// from the last Newton iteration and brought to the converged point by a secant (Broyden) update,
/// so the implicit-function Jacobians need no re-integration in `x` (docs/decisions/0008).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sensitivity {
    /// `∂r/∂x`.
    pub(crate) jr: DMatrix<f64>,
    /// `∂(p_tip, h_tip)/∂x`, 6 × dim.
    pub(crate) phi: DMatrix<f64>,
}

/// A converged equilibrium.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CatheterSolution {
    /// Base force n(0), N.
    pub base_force: Vector3<f64>,
    /// Base moment m(0), N·m.
    pub base_moment: Vector3<f64>,
    /// p(L), m.
    pub end_position: Vector3<f64>,
    /// R(L).
    pub end_rotation: Matrix3<f64>,
    /// The magnet's far end `p(L) + ℓ_m R(L) e3`, m.
    pub tip_position: Vector3<f64>,
    /// Tip heading `R(L) e3`.
    pub tip_heading: Vector3<f64>,
    /// Positions at every integration node, m.
    pub shape: Vec<Vector3<f64>>,
    /// Internal force n(L) at the end of the rod, N.
    pub end_force: Vector3<f64>,
    /// Internal moment m(L) at the end of the rod, N·m.
    pub end_moment: Vector3<f64>,
    /// Newton iterations of the last solve.
    pub iterations: usize,
    /// Scaled residual.
    pub residual: f64,
    /// Whether the solve shot on the full base wrench (6 unknowns) rather than the base moment.
    pub full_wrench: bool,
    #[serde(skip)]
    pub(crate) sensitivity: Option<Sensitivity>,
}

pub(crate) fn tip_wrench(
    params: &CatheterParams,
    input: &CatheterInput,
    end: &RodState,
) -> (Vector3<f64>, Vector3<f64>) {
    let m_w = end.r * params.dipole;
    let a = end.r * Vector3::z() * (params.magnet_length / 2.0);
    let magnet_force = params.magnet_weight + input.field_gradient.transpose() * m_w;
    let force = magnet_force + input.tip_force;
    let moment = m_w.cross(&input.field) + a.cross(&magnet_force) + input.tip_moment;
    (force, moment)
}

impl CatheterSolution {
    /// The state `(p, R, n, m)` at the end of the rod.
    pub(crate) fn end_state(&self) -> RodState {
        RodState {
            p: self.end_position,
            r: self.end_rotation,
            n: self.end_force,
            m: self.end_moment,
        }
    }
}

/// The scaled unknowns of a converged solution and their scales.
pub(crate) fn unknowns_of(
    params: &CatheterParams,
    input: &CatheterInput,
    s: &CatheterSolution,
) -> (DVector<f64>, Scales) {
    let sc = scales(params, input);
    (
        scaled_unknowns(&s.base_force, &s.base_moment, s.full_wrench, &sc),
        sc,
    )
}

/// The shooting unknowns for a base wrench: `(n₀, m₀)` scaled, or `m₀` alone on the fast path
/// (the inverse of `unknowns`).
fn scaled_unknowns(n0: &Vector3<f64>, m0: &Vector3<f64>, full: bool, sc: &Scales) -> DVector<f64> {
    let m = m0 / sc.moment;
    if full {
        let n = n0 / sc.force;
        DVector::from_column_slice(&[n[0], n[1], n[2], m[0], m[1], m[2]])
    } else {
        DVector::from_column_slice(m.as_slice())
    }
}

/// Forward-difference columns `∂r/∂x_j` of the scaled residual at `x`, with the end state and
/// step of each perturbed integration (Newton, the IFT Jacobians and the stability indicator all
/// start from these).
fn residual_columns(
    params: &CatheterParams,
    input: &CatheterInput,
    x: &DVector<f64>,
    r0: &DVector<f64>,
    full: bool,
    sc: &Scales,
) -> (DMatrix<f64>, Vec<(RodState, f64)>) {
    let mut jac = DMatrix::zeros(r0.len(), x.len());
    let mut ends = Vec::with_capacity(x.len());
    for j in 0..x.len() {
        let h = 1e-7 * x[j].abs().max(1.0);
        let mut xp = x.clone();
        xp[j] += h;
        let (rp, end) = residual(params, input, &xp, full, sc);
        jac.set_column(j, &((rp - r0) / h));
        ends.push((end, h));
    }
    (jac, ends)
}

/// Known base force on the fast path: `n(0) = F_tip + λ g L`.
pub(crate) fn base_force(params: &CatheterParams, input: &CatheterInput) -> Vector3<f64> {
    params.magnet_weight + input.tip_force + params.weight_per_length * input.length
}

pub(crate) struct Scales {
    pub(crate) force: f64,
    pub(crate) moment: f64,
}

fn scales(params: &CatheterParams, input: &CatheterInput) -> Scales {
    Scales {
        force: params.ei / (input.length * input.length),
        moment: params.ei / input.length,
    }
}

pub(crate) fn residual(
    params: &CatheterParams,
    input: &CatheterInput,
    x: &DVector<f64>,
    full: bool,
    sc: &Scales,
) -> (DVector<f64>, RodState) {
    residual_recording(params, input, x, full, sc, None)
}

/// [`residual`], recording the node positions into `shape` (cleared first) when given.
fn residual_recording(
    params: &CatheterParams,
    input: &CatheterInput,
    x: &DVector<f64>,
    full: bool,
    sc: &Scales,
    shape: Option<&mut Vec<Vector3<f64>>>,
) -> (DVector<f64>, RodState) {
    let (n0, m0) = unknowns(params, input, x, full, sc);
    let mut shape = shape;
    if let Some(s) = shape.as_mut() {
        s.clear();
    }
    let end = params.integrate(&n0, &m0, input.length, shape);
    (tip_residual(params, input, &end, full, sc), end)
}

/// The scaled tip residual `(n(L) − F_tip, m(L) − τ_tip)` (or its moment half on the fast path)
/// of an end state: closed form, no integration.
pub(crate) fn tip_residual(
    params: &CatheterParams,
    input: &CatheterInput,
    end: &RodState,
    full: bool,
    sc: &Scales,
) -> DVector<f64> {
    let (f, mt) = tip_wrench(params, input, end);
    let rm = (end.m - mt) / sc.moment;
    if full {
        let rf = (end.n - f) / sc.force;
        DVector::from_column_slice(&[rf[0], rf[1], rf[2], rm[0], rm[1], rm[2]])
    } else {
        DVector::from_column_slice(rm.as_slice())
    }
}

/// The outputs `(p_tip, h_tip)` of an end state, stacked (m, unit vector).
pub(crate) fn tip_outputs(params: &CatheterParams, end: &RodState) -> [f64; 6] {
    let h = end.r * Vector3::z();
    let p = end.p + h * params.magnet_length;
    [p[0], p[1], p[2], h[0], h[1], h[2]]
}

/// `[∂r/∂x; ∂(p_tip, h_tip)/∂x]` by forward differences at `x` (residual `r`, end state `end`):
/// one integration per unknown.
pub(crate) fn sensitivity_at(
    params: &CatheterParams,
    input: &CatheterInput,
    x: &DVector<f64>,
    r: &DVector<f64>,
    end: &RodState,
    full: bool,
    sc: &Scales,
) -> Sensitivity {
    let (jr, ends) = residual_columns(params, input, x, r, full, sc);
    let y0 = tip_outputs(params, end);
    let phi = DMatrix::from_fn(6, ends.len(), |i, j| {
        let (e, h) = &ends[j];
        (tip_outputs(params, e)[i] - y0[i]) / h
    });
    Sensitivity { jr, phi }
}

fn unknowns(
    params: &CatheterParams,
    input: &CatheterInput,
    x: &DVector<f64>,
    full: bool,
    sc: &Scales,
) -> (Vector3<f64>, Vector3<f64>) {
    if full {
        (
            Vector3::new(x[0], x[1], x[2]) * sc.force,
            Vector3::new(x[3], x[4], x[5]) * sc.moment,
        )
    } else {
        (
            base_force(params, input),
            Vector3::new(x[0], x[1], x[2]) * sc.moment,
        )
    }
}

/// Shortest and longest free length the scaled solve handles, m.
pub const LENGTH_RANGE_M: [f64; 2] = [1e-6, 1e3];

/// Range of the stiffnesses (EI, GJ in N m²; GA, EA in N) the scaled solve handles: outside it
/// the scaling overflows or underflows.
pub const STIFFNESS_RANGE: [f64; 2] = [1e-15, 1e12];

/// Most integration steps along the rod, Newton iterations and continuation ramp steps: a bound
/// on the work one solve may take.
pub const MAX_STEPS: usize = 100_000;

fn validate(params: &CatheterParams, input: &CatheterInput) -> Result<(), CatheterError> {
    let bad = |why: String| Err(CatheterError::InvalidInput(why));
    let [l_min, l_max] = LENGTH_RANGE_M;
    if !(input.length.is_finite() && (l_min..=l_max).contains(&input.length)) {
        return bad(format!(
            "free length L = {:?} m must lie in [{l_min:?}, {l_max:?}] m",
            input.length
        ));
    }
    for (name, v) in [
        ("field", &input.field),
        ("tip force", &input.tip_force),
        ("tip moment", &input.tip_moment),
    ] {
        if v.iter().any(|c| !c.is_finite()) {
            return bad(format!("{name} {:?} is not finite", v.as_slice()));
        }
    }
    if input.field_gradient.iter().any(|c| !c.is_finite()) {
        return bad("the field gradient is not finite".into());
    }
    let [k_min, k_max] = STIFFNESS_RANGE;
    for (name, v) in [
        ("EI", params.ei),
        ("GJ", params.gj),
        ("GA", params.ga),
        ("EA", params.ea),
    ] {
        if !(v.is_finite() && (k_min..=k_max).contains(&v)) {
            return bad(format!(
                "stiffness {name} = {v:?} must lie in [{k_min:?}, {k_max:?}] (N m² or N)"
            ));
        }
    }
    for (name, v) in [
        ("weight per length", &params.weight_per_length),
        ("dipole", &params.dipole),
        ("magnet weight", &params.magnet_weight),
        ("base position", &params.base_position),
    ] {
        if v.iter().any(|c| !c.is_finite()) {
            return bad(format!("{name} {:?} is not finite", v.as_slice()));
        }
    }
    if !(params.magnet_length.is_finite()
        && params.magnet_length >= 0.0
        && params.magnet_length <= input.length)
    {
        return bad(format!(
            "magnet length {:?} m must lie in [0, L = {:?} m]",
            params.magnet_length, input.length
        ));
    }
    let r = params.base_rotation.matrix();
    let orthonormal = r.iter().all(|v| v.is_finite())
        && (r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-9
        && (r.determinant() - 1.0).abs() < 1e-9;
    if !orthonormal {
        return bad("the base rotation is not orthonormal with determinant 1".into());
    }
    if !(1..=MAX_STEPS).contains(&params.steps) {
        return bad(format!(
            "{} integration steps: between 1 and {MAX_STEPS}",
            params.steps
        ));
    }
    Ok(())
}

impl SolveSettings {
    /// Checks the tolerance and the iteration limit.
    ///
    /// # Errors
    /// [`CatheterError::InvalidInput`] naming the setting.
    ///
    /// # Example
    /// ```
    /// use steer_plants::catheter::SolveSettings;
    /// assert!(SolveSettings { tolerance: f64::NAN, ..SolveSettings::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), CatheterError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(CatheterError::InvalidInput(format!(
                "solver tolerance {:?} must be finite and > 0",
                self.tolerance
            )));
        }
        if !(1..=MAX_STEPS).contains(&self.max_iterations) {
            return Err(CatheterError::InvalidInput(format!(
                "{} Newton iterations: between 1 and {MAX_STEPS}",
                self.max_iterations
            )));
        }
        Ok(())
    }
}

/// Solves the equilibrium by damped Newton from `guess` (a previous solution: warm start) or from
/// the rigid-rod estimate of the base moment.
///
/// # Errors
/// [`CatheterError::InvalidInput`] for L ≤ 0 or non-finite inputs; [`CatheterError::NoConvergence`].
///
/// # Example
/// A pure tip moment bends the unit rod into an arc: p(L) = (1 − cos 1, 0, sin 1).
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{solve, CatheterInput, CatheterParams, SolveSettings};
/// let input = CatheterInput { tip_moment: Vector3::new(0.0, 1.0, 0.0), ..CatheterInput::new(1.0, Vector3::zeros()) };
/// let s = solve(&CatheterParams::unit_rod(), &input, None, &SolveSettings::default())?;
/// assert!((s.end_position - Vector3::new(1.0 - 1f64.cos(), 0.0, 1f64.sin())).norm() < 1e-8);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn solve(
    params: &CatheterParams,
    input: &CatheterInput,
    guess: Option<&CatheterSolution>,
    settings: &SolveSettings,
) -> Result<CatheterSolution, CatheterError> {
    validate(params, input)?;
    settings.validate()?;
    let full = settings.full_wrench || !input.fast_path_applies();
    let sc = scales(params, input);
    let mut x = match guess {
        Some(g) => scaled_unknowns(&g.base_force, &g.base_moment, full, &sc),
        None => {
            // rigid straight rod: m0 = τ_tip(R0) + L e × F_tip + L²/2 e × λg
            let e = params.base_rotation * Vector3::z();
            let straight = RodState {
                p: params.base_position + e * input.length,
                r: *params.base_rotation.matrix(),
                n: Vector3::zeros(),
                m: Vector3::zeros(),
            };
            let (f, mt) = tip_wrench(params, input, &straight);
            let m0 = mt
                + e.cross(&f) * input.length
                + e.cross(&params.weight_per_length) * (input.length * input.length / 2.0);
            let n0 = if full {
                f + params.weight_per_length * input.length
            } else {
                base_force(params, input)
            };
            scaled_unknowns(&n0, &m0, full, &sc)
        }
    };
    let mut shape = Vec::with_capacity(params.steps + 1);
    let mut trial_shape = Vec::with_capacity(params.steps + 1);
    let (mut r, mut end) = residual_recording(params, input, &x, full, &sc, Some(&mut shape));
    let mut norm = r.norm();
    let mut iterations = 0;
    let mut sensitivity: Option<Sensitivity> = None;
    // written so that a NaN residual enters the loop and is reported
    while norm.is_nan() || norm > settings.tolerance {
        if iterations >= settings.max_iterations || !norm.is_finite() {
            return Err(CatheterError::NoConvergence {
                iterations,
                residual: norm,
            });
        }
        iterations += 1;
        let mut sens = sensitivity_at(params, input, &x, &r, &end, full, &sc);
        let step = sens
            .jr
            .clone()
            .lu()
            .solve(&r)
            .ok_or(CatheterError::SingularJacobian {
                iterations,
                residual: norm,
            })?;
        let mut alpha = 1.0;
        loop {
            let trial = &x - &step * alpha;
            let (rt, et) =
                residual_recording(params, input, &trial, full, &sc, Some(&mut trial_shape));
            let nt = rt.norm();
            // false for a NaN trial too
            let lower = nt < norm;
            if alpha < 1e-4 && !lower {
                // no step along Newton's direction lowers the residual: the rounding floor
                return Err(CatheterError::Stalled {
                    iterations,
                    residual: norm,
                    tolerance: settings.tolerance,
                });
            }
            if lower {
                broyden_update(params, &mut sens, &(&trial - &x), &(&rt - &r), &end, &et);
                x = trial;
                r = rt;
                end = et;
                norm = nt;
                std::mem::swap(&mut shape, &mut trial_shape);
                break;
            }
            alpha *= 0.5;
        }
        sensitivity = Some(sens);
    }
    let (n0, m0) = unknowns(params, input, &x, full, &sc);
    // the accepted iterate's integration is the solution's: no extra pass
    let end_state = end;
    let heading = end_state.r * Vector3::z();
    let finite = |v: &[f64]| v.iter().all(|c| c.is_finite());
    if !(finite(n0.as_slice())
        && finite(m0.as_slice())
        && finite(end_state.p.as_slice())
        && finite(end_state.r.as_slice())
        && finite(end_state.n.as_slice())
        && finite(end_state.m.as_slice())
        && shape.iter().all(|p| finite(p.as_slice())))
    {
        // a converged residual over non-finite states: nothing to report as a solution
        return Err(CatheterError::NoConvergence {
            iterations,
            residual: f64::NAN,
        });
    }
    Ok(CatheterSolution {
        base_force: n0,
        base_moment: m0,
        end_position: end_state.p,
        end_rotation: end_state.r,
        tip_position: end_state.p + heading * params.magnet_length,
        tip_heading: heading,
        shape,
        end_force: end_state.n,
        end_moment: end_state.m,
        iterations,
        residual: norm,
        full_wrench: full,
        sensitivity,
    })
}

/// The secant (Broyden) update of the stacked Jacobian along the accepted Newton step `dx`,
/// which moves it from the iterate where it was differenced to the new one.
fn broyden_update(
    params: &CatheterParams,
    sens: &mut Sensitivity,
    dx: &DVector<f64>,
    dr: &DVector<f64>,
    from: &RodState,
    to: &RodState,
) {
    let dd = dx.norm_squared();
    if dd == 0.0 || !dd.is_finite() {
        return;
    }
    let (y0, y1) = (tip_outputs(params, from), tip_outputs(params, to));
    let dy = DVector::from_fn(6, |i, _| y1[i] - y0[i]);
    let er = dr - &sens.jr * dx;
    let ey = dy - &sens.phi * dx;
    sens.jr += &er * dx.transpose() / dd;
    sens.phi += &ey * dx.transpose() / dd;
}

/// Ramps the field and the external tip loads from zero in `ramp_steps` solves, each warm-started
/// from the previous one (for cold starts and large loads). When that fails on a rod with weight,
/// it ramps the weight with them (a long heavy rod leaves Newton's basin under gravity alone).
///
/// # Errors
/// As [`solve`], at the first ramp step that fails (of the ramp without gravity).
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{solve_with_continuation, CatheterInput, CatheterParams, SolveSettings};
/// // tip magnet in B = 3 at 170° from the rod: the stable branch, θ = 2.1622 (docs/design/catheter-rod.md, case 3)
/// let psi = 170f64.to_radians();
/// let input = CatheterInput::new(1.0, Vector3::new(psi.sin(), 0.0, psi.cos()) * 3.0);
/// let s = solve_with_continuation(&CatheterParams::unit_rod(), &input, 20, &SolveSettings::default())?;
/// assert!((s.end_position - Vector3::new(0.720343563, 0.0, 0.383941744)).norm() < 1e-6);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn solve_with_continuation(
    params: &CatheterParams,
    input: &CatheterInput,
    ramp_steps: usize,
    settings: &SolveSettings,
) -> Result<CatheterSolution, CatheterError> {
    if ramp_steps > MAX_STEPS {
        return Err(CatheterError::InvalidInput(format!(
            "{ramp_steps} continuation steps: at most {MAX_STEPS}"
        )));
    }
    let n = ramp_steps.max(1);
    let gravity = params.weight_per_length.norm() > 0.0 || params.magnet_weight.norm() > 0.0;
    match ramp(params, input, n, settings, false) {
        Ok(s) => Ok(s),
        // a heavy long rod leaves Newton's basin under its own weight: ramp gravity too
        // when both fail, the one that came closer says more
        Err(first) if gravity => ramp(params, input, n, settings, true).map_err(|second| {
            if residual_of(&second) < residual_of(&first) {
                second
            } else {
                first
            }
        }),
        Err(e) => Err(e),
    }
}

/// The residual a failure reached (infinite when it has none).
fn residual_of(e: &CatheterError) -> f64 {
    match e {
        CatheterError::NoConvergence { residual, .. }
        | CatheterError::Stalled { residual, .. }
        | CatheterError::SingularJacobian { residual, .. }
            if residual.is_finite() =>
        {
            *residual
        }
        _ => f64::INFINITY,
    }
}

/// `n` solves from zero load to `input`, each warm-started from the last; with
/// `with_gravity` the rod's and the magnet's weight ramp with the loads.
fn ramp(
    params: &CatheterParams,
    input: &CatheterInput,
    n: usize,
    settings: &SolveSettings,
    with_gravity: bool,
) -> Result<CatheterSolution, CatheterError> {
    let mut previous: Option<CatheterSolution> = None;
    for k in 1..=n {
        let s = k as f64 / n as f64;
        let scaled = if with_gravity {
            CatheterParams {
                weight_per_length: params.weight_per_length * s,
                magnet_weight: params.magnet_weight * s,
                ..*params
            }
        } else {
            *params
        };
        let sol = solve(&scaled, &input.scaled(s), previous.as_ref(), settings)?;
        previous = Some(sol);
    }
    previous.ok_or(CatheterError::NoConvergence {
        iterations: 0,
        residual: f64::NAN,
    })
}
