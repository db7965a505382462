//! Jacobians of the tip pose with respect to the controls (B, L) and a tip-force disturbance, by
//! the implicit function theorem at a converged solve (docs/design/catheter-rod.md, case 8). With `r(x, θ) = 0`,
//! ```text
//! dx/dθ = −J_r⁻¹ (G_y δy_θ + ∂r/∂θ|_y),    dy/dθ = Φ dx/dθ + δy_θ
//! ```
//! where `J_r` and `Φ = ∂(p_tip, h_tip)/∂x` come with the solution (its last Newton iteration,
//! secant-updated), `G_y` is the closed-form tip residual's derivative and `δy_θ = ∂y(L)/∂θ|_x`:
//! zero for `B`; `F_ode(y(L))` (plus `Φ_n₀ λg` on the fast path) for `L`; `Φ_n₀` for the tip force
//! on the fast path. Only the `Φ_n₀` directions cost an integration each.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, Vector3};
use serde::Serialize;

use super::solve::{
    CatheterError, CatheterInput, CatheterSolution, Scales, residual, sensitivity_at, tip_outputs,
    tip_residual, unknowns_of,
};
use super::{CatheterParams, RodState};

/// Tip sensitivities: columns are `(B_x, B_y, B_z, L, F_x, F_y, F_z)` (T, m, N); rows are the
/// tip position (m) and the tip heading `R(L)e3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TipJacobian {
    /// `∂p_tip/∂(B, L, F)`, 3 × 7.
    pub position: SMatrix<f64, 3, 7>,
    /// `∂h_tip/∂(B, L, F)`, 3 × 7.
    pub heading: SMatrix<f64, 3, 7>,
}

impl TipJacobian {
    /// `∂p_tip/∂B`, m/T.
    pub fn position_wrt_field(&self) -> Matrix3<f64> {
        self.position.fixed_columns::<3>(0).into_owned()
    }

    /// `∂p_tip/∂L`.
    pub fn position_wrt_length(&self) -> Vector3<f64> {
        self.position.column(3).into_owned()
    }

    /// `∂p_tip/∂F_tip`, m/N.
    pub fn position_wrt_tip_force(&self) -> Matrix3<f64> {
        self.position.fixed_columns::<3>(4).into_owned()
    }
}

/// Tip sensitivities to the controls only: columns `(L, B_x, B_y, B_z)` (m, T), the order of the
/// control vector `u = [L, B]`; rows as in [`TipJacobian`].
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{control_jacobian, solve, CatheterInput, CatheterParams, SolveSettings};
/// let (p, input) = (CatheterParams::unit_rod(), CatheterInput::new(1.0, Vector3::x()));
/// let s = solve(&p, &input, None, &SolveSettings::default())?;
/// let j = control_jacobian(&p, &input, &s)?;
/// // docs/design/catheter-rod.md, case 7: ∂p/∂L = (0.544578610, 0, 0.808445494)
/// assert!((j.position.column(0) - Vector3::new(0.544578610, 0.0, 0.808445494)).norm() < 1e-5);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControlJacobian {
    /// `∂p_tip/∂(L, B)`, 3 × 4.
    pub position: SMatrix<f64, 3, 4>,
    /// `∂h_tip/∂(L, B)`, 3 × 4.
    pub heading: SMatrix<f64, 3, 4>,
}

fn singular() -> CatheterError {
    CatheterError::InvalidInput(
        "singular shooting Jacobian: unstable or degenerate equilibrium".into(),
    )
}

const ZERO: RodState = RodState {
    p: Vector3::new(0.0, 0.0, 0.0),
    r: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    n: Vector3::new(0.0, 0.0, 0.0),
    m: Vector3::new(0.0, 0.0, 0.0),
};

/// The converged end state and the stacked sensitivities, recomputed if the solution carries none
/// (a solve that needed no Newton iteration).
struct Converged {
    x: DVector<f64>,
    sc: Scales,
    end: RodState,
    r0: DVector<f64>,
    lu: nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    phi: DMatrix<f64>,
}

fn converged(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
) -> Result<Converged, CatheterError> {
    let full = solution.full_wrench;
    let (x, sc) = unknowns_of(params, input, solution);
    let end = solution.end_state();
    let r0 = tip_residual(params, input, &end, full, &sc);
    let sens = match &solution.sensitivity {
        Some(s) => s.clone(),
        None => sensitivity_at(params, input, &x, &r0, &end, full, &sc),
    };
    let (jr, phi) = (sens.jr, sens.phi);
    if jr.iter().chain(phi.iter()).any(|v| !v.is_finite()) {
        return Err(singular());
    }
    Ok(Converged {
        lu: jr.lu(),
        x,
        sc,
        end,
        r0,
        phi,
    })
}

/// The tangents `∂y(L)/∂n₀ · d` of the end state along base-force directions `d` (fast path
/// only: one integration each).
fn base_force_tangents<const K: usize>(
    params: &CatheterParams,
    input: &CatheterInput,
    c: &Converged,
    directions: [Vector3<f64>; K],
) -> [RodState; K] {
    let h = 1e-7 * c.sc.force;
    directions.map(|d| {
        // the base force is not an unknown on the fast path: shift it through the tip force
        let mut shifted = *input;
        shifted.tip_force += d * h;
        let (_, e) = residual(params, &shifted, &c.x, false, &c.sc);
        ZERO.plus(&e.plus(&c.end, -1.0), 1.0 / h)
    })
}

/// One IFT column: the parameter change `dinput` with the end-state tangent `dy` (both per unit of
/// the parameter) gives `∂(p_tip, h_tip)/∂θ`.
fn ift_column(
    params: &CatheterParams,
    input: &CatheterInput,
    c: &Converged,
    full: bool,
    dinput: impl Fn(&mut CatheterInput, f64),
    dy: &RodState,
) -> Result<[f64; 6], CatheterError> {
    // the tip residual and the outputs are closed forms of (y(L), θ): difference them directly
    let h = 1e-7;
    let mut shifted = *input;
    dinput(&mut shifted, h);
    let moved = c.end.plus(dy, h);
    let dr = (tip_residual(params, &shifted, &moved, full, &c.sc) - &c.r0) / h;
    let dx = c.lu.solve(&(-dr)).ok_or_else(singular)?;
    let (y0, y1) = (tip_outputs(params, &c.end), tip_outputs(params, &moved));
    let through_x = &c.phi * dx;
    Ok(std::array::from_fn(|i| through_x[i] + (y1[i] - y0[i]) / h))
}

fn columns(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
    with_force: bool,
) -> Result<SMatrix<f64, 6, 7>, CatheterError> {
    let c = converged(params, input, solution)?;
    let full = solution.full_wrench;
    let zero = ZERO;
    let mut out = SMatrix::<f64, 6, 7>::zeros();
    let set = |out: &mut SMatrix<f64, 6, 7>, j: usize, col: [f64; 6]| {
        out.set_column(j, &nalgebra::Vector6::from_column_slice(&col));
    };
    for j in 0..3 {
        let col = ift_column(params, input, &c, full, |i, h| i.field[j] += h, &zero)?;
        set(&mut out, j, col);
    }
    // ∂y(L)/∂L at a fixed base wrench is F_ode(y(L)) (the equations do not depend on s); on the
    // fast path the base force also grows by λg per unit length
    let mut dy_length = params.derivative(&c.end);
    let lambda_g = params.weight_per_length;
    // fast path: the tangents along the world axes serve the tip force and λg; without the force
    // columns, one integration along λg is enough
    let axes = (!full && with_force).then(|| {
        base_force_tangents(
            params,
            input,
            &c,
            [Vector3::x(), Vector3::y(), Vector3::z()],
        )
    });
    if !full && lambda_g.norm() > 0.0 {
        let t = match &axes {
            Some(ts) => ts
                .iter()
                .enumerate()
                .fold(zero, |acc, (i, ti)| acc.plus(ti, lambda_g[i])),
            None => base_force_tangents(params, input, &c, [lambda_g])[0],
        };
        dy_length = dy_length.plus(&t, 1.0);
    }
    let col = ift_column(params, input, &c, full, |i, h| i.length += h, &dy_length)?;
    set(&mut out, 3, col);
    if with_force {
        for j in 0..3 {
            let dy = axes.as_ref().map_or(zero, |ts| ts[j]);
            let col = ift_column(params, input, &c, full, |i, h| i.tip_force[j] += h, &dy)?;
            set(&mut out, 4 + j, col);
        }
    }
    Ok(out)
}

/// The tip Jacobian at a converged `solution` of `input`: with respect to `B`, `L` and the tip
/// force. No re-solve; the tip-force columns cost one integration per axis on the fast path.
///
/// # Errors
/// [`CatheterError::InvalidInput`] for a singular shooting Jacobian (an unstable or degenerate
/// equilibrium).
///
/// # Example
/// docs/design/catheter-rod.md, case 7 (unit rod, tip magnet, B = (1, 0, 0)):
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{solve, tip_jacobian, CatheterInput, CatheterParams, SolveSettings};
/// let (p, input) = (CatheterParams::unit_rod(), CatheterInput::new(1.0, Vector3::x()));
/// let s = solve(&p, &input, None, &SolveSettings::default())?;
/// let j = tip_jacobian(&p, &input, &s)?;
/// assert!((j.position_wrt_field().column(0) - Vector3::new(0.191554506, 0.0, -0.102967818)).norm() < 1e-5);
/// assert!((j.position_wrt_length() - Vector3::new(0.544578610, 0.0, 0.808445494)).norm() < 1e-5);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn tip_jacobian(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
) -> Result<TipJacobian, CatheterError> {
    let all = columns(params, input, solution, true)?;
    if all.iter().any(|v| !v.is_finite()) {
        return Err(CatheterError::NoConvergence {
            iterations: solution.iterations,
            residual: f64::NAN,
        });
    }
    Ok(TipJacobian {
        position: all.fixed_rows::<3>(0).into_owned(),
        heading: all.fixed_rows::<3>(3).into_owned(),
    })
}

/// The tip Jacobian with respect to the controls `u = [L, B]` only (see [`ControlJacobian`]): no
/// integration without gravity or on the full path, one with gravity on the fast path.
///
/// # Errors
/// As [`tip_jacobian`].
///
/// # Example
/// The columns `(L, B)` of the full tip Jacobian, without the force columns:
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{control_jacobian, solve, tip_jacobian, CatheterInput, CatheterParams, SolveSettings};
/// let (p, input) = (CatheterParams::unit_rod(), CatheterInput::new(1.0, Vector3::x()));
/// let s = solve(&p, &input, None, &SolveSettings::default())?;
/// let (j, full) = (control_jacobian(&p, &input, &s)?, tip_jacobian(&p, &input, &s)?);
/// assert!((j.position.column(0) - full.position_wrt_length()).norm() < 1e-12);
/// assert!((j.position.fixed_columns::<3>(1) - full.position_wrt_field()).norm() < 1e-12);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn control_jacobian(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
) -> Result<ControlJacobian, CatheterError> {
    let all = columns(params, input, solution, false)?;
    if all.iter().any(|v| !v.is_finite()) {
        return Err(CatheterError::NoConvergence {
            iterations: solution.iterations,
            residual: f64::NAN,
        });
    }
    let pick = |rows: usize| {
        SMatrix::<f64, 3, 4>::from_fn(|i, j| all[(rows + i, if j == 0 { 3 } else { j - 1 })])
    };
    Ok(ControlJacobian {
        position: pick(0),
        heading: pick(3),
    })
}
