//! Jacobians of the tip pose with respect to the controls (B, L) and a tip-force disturbance, by
//! the implicit function theorem at a converged solve (cosserat.md §7.5): with `r(x, θ) = 0`,
//! `dx/dθ = −J_r⁻¹ ∂r/∂θ` and `dy/dθ = ∂y/∂x dx/dθ + ∂y/∂θ`. The partial derivatives are forward
//! differences of single integrations at the converged base wrench (no re-solves).

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, Vector3};
use serde::Serialize;

use super::CatheterParams;
use super::solve::{
    CatheterError, CatheterInput, CatheterSolution, SolveSettings, residual, residual_columns,
    unknowns_of,
};

/// Tip sensitivities: columns are `(B_x, B_y, B_z, L, F_x, F_y, F_z)` (T, m, N); rows are the
/// tip position (m) and the tip heading `R(L)e3`.
///
/// # Example
/// See [`tip_jacobian`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TipJacobian {
    /// `∂p_tip/∂(B, L, F)`, 3 × 7.
    pub position: SMatrix<f64, 3, 7>,
    /// `∂h_tip/∂(B, L, F)`, 3 × 7.
    pub heading: SMatrix<f64, 3, 7>,
}

impl TipJacobian {
    /// `∂p_tip/∂B`, m/T.
    ///
    /// # Example
    /// See [`tip_jacobian`].
    pub fn position_wrt_field(&self) -> Matrix3<f64> {
        self.position.fixed_columns::<3>(0).into_owned()
    }

    /// `∂p_tip/∂L`.
    ///
    /// # Example
    /// See [`tip_jacobian`].
    pub fn position_wrt_length(&self) -> Vector3<f64> {
        self.position.column(3).into_owned()
    }

    /// `∂p_tip/∂F_tip`, m/N.
    ///
    /// # Example
    /// See [`tip_jacobian`].
    pub fn position_wrt_tip_force(&self) -> Matrix3<f64> {
        self.position.fixed_columns::<3>(4).into_owned()
    }
}

fn perturbed(input: &CatheterInput, j: usize, h: f64) -> CatheterInput {
    let mut i = *input;
    match j {
        0..=2 => i.field[j] += h,
        3 => i.length += h,
        _ => i.tip_force[j - 4] += h,
    }
    i
}

/// The tip Jacobian at a converged `solution` of `input`.
///
/// # Errors
/// [`CatheterError::InvalidInput`] for a singular shooting Jacobian (an unstable or degenerate
/// equilibrium).
///
/// # Example
/// cosserat.md §7.7 test 7 (unit rod, tip magnet, B = (1, 0, 0)):
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{solve, tip_jacobian, CatheterInput, CatheterParams, SolveSettings};
/// let (p, input) = (CatheterParams::unit_rod(), CatheterInput::new(1.0, Vector3::x()));
/// let s = solve(&p, &input, None, &SolveSettings::default())?;
/// let j = tip_jacobian(&p, &input, &s, &SolveSettings::default())?;
/// assert!((j.position_wrt_field().column(0) - Vector3::new(0.191554506, 0.0, -0.102967818)).norm() < 1e-5);
/// assert!((j.position_wrt_length() - Vector3::new(0.544578610, 0.0, 0.808445494)).norm() < 1e-5);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn tip_jacobian(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
    settings: &SolveSettings,
) -> Result<TipJacobian, CatheterError> {
    let full = settings.full_wrench;
    let (x, sc) = unknowns_of(params, input, solution, full);
    let dim = x.len();
    let eval = |x: &DVector<f64>, inp: &CatheterInput| residual(params, inp, x, full, &sc);
    let (r0, y0) = eval(&x, input);
    let out = |y: &super::RodState| {
        let h = y.r * Vector3::z();
        (y.p + h * params.magnet_length, h)
    };
    let (p0, h0) = out(&y0);
    // ∂r/∂x and ∂y/∂x
    let (jr, ends) = residual_columns(params, input, &x, &r0, full, &sc);
    let mut dp_dx = DMatrix::zeros(3, dim);
    let mut dh_dx = DMatrix::zeros(3, dim);
    for (i, &(y, h)) in ends.iter().enumerate() {
        let (p, hd) = out(&y);
        dp_dx.set_column(i, &DVector::from_column_slice(((p - p0) / h).as_slice()));
        dh_dx.set_column(i, &DVector::from_column_slice(((hd - h0) / h).as_slice()));
    }
    let lu = jr.lu();
    let mut jac = TipJacobian {
        position: SMatrix::zeros(),
        heading: SMatrix::zeros(),
    };
    // perturbation sizes: field ~ the torque scale EI/(L μ), length ~ L, force ~ EI/L²
    let field_scale = params.ei / (input.length * params.dipole.norm().max(f64::MIN_POSITIVE));
    let force_scale = params.ei / (input.length * input.length);
    for j in 0..7 {
        let h = 1e-7
            * match j {
                0..=2 => field_scale.max(input.field.amax()),
                3 => input.length,
                _ => force_scale.max(input.tip_force.amax()),
            };
        let pert = perturbed(input, j, h);
        let (r, y) = eval(&x, &pert);
        let dr = (r - &r0) / h;
        let dx = lu.solve(&(-dr)).ok_or_else(|| {
            CatheterError::InvalidInput(
                "singular shooting Jacobian: unstable or degenerate equilibrium".into(),
            )
        })?;
        let (p, hd) = out(&y);
        let dp = (p - p0) / h + Vector3::from_column_slice((&dp_dx * &dx).as_slice());
        let dhd = (hd - h0) / h + Vector3::from_column_slice((&dh_dx * &dx).as_slice());
        jac.position.set_column(j, &dp);
        jac.heading.set_column(j, &dhd);
    }
    Ok(jac)
}

/// A stability indicator of a converged equilibrium: the eigenvalues of the shooting Jacobian
/// `∂(m(L) − τ_tip)/∂m(0)` (base force fixed) start at `I` for the unloaded rod and one of them
/// crosses zero where a branch bifurcates; the equilibrium is reported stable while every
/// eigenvalue keeps a positive real part. This is a heuristic (the index of the equilibrium), not
/// the full conjugate-point test: it flags the straight rod against a field above the buckling load
/// and accepts the bent branches reached by continuation (tested in `plants/tests/catheter.rs`).
///
/// # Errors
/// None in practice; returns `Err` only if the Jacobian is not finite.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{is_stable, solve, CatheterInput, CatheterParams, SolveSettings};
/// // straight rod, field antiparallel to the dipole with β = 1.5 > 1: an unstable equilibrium
/// let (p, input) = (CatheterParams::unit_rod(), CatheterInput::new(1.0, Vector3::new(0.0, 0.0, -1.5)));
/// let s = solve(&p, &input, None, &SolveSettings::default())?;
/// assert!(s.end_position.x.abs() < 1e-12 && !is_stable(&p, &input, &s)?);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn is_stable(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
) -> Result<bool, CatheterError> {
    let (x, sc) = unknowns_of(params, input, solution, false);
    let (r0, _) = residual(params, input, &x, false, &sc);
    let (jr, _) = residual_columns(params, input, &x, &r0, false, &sc);
    let jr = nalgebra::Matrix3::from_fn(|i, j| jr[(i, j)]);
    if jr.iter().any(|v| !v.is_finite()) {
        return Err(CatheterError::InvalidInput(
            "non-finite shooting Jacobian".into(),
        ));
    }
    let eig = jr.complex_eigenvalues();
    Ok(eig.iter().all(|l| l.re > 0.0))
}
