//! Stability of a converged equilibrium by the generalized Jacobi (conjugate-point) condition for
//! a clamped–free rod under conservative loads (dead weight and tip force, the uniform-field
//! magnetic torque with potential `−(R m_b)·B`): the equilibrium is stable when no conjugate point
//! lies in `[0, L)`.
//!
//! For a free end the Jacobi fields start at the tip: perturb the tip orientation `R(L)` by small
//! rotations `δθ_j`, take the tip wrench the boundary condition gives for the perturbed pose (so
//! the load stiffness of the magnet is included), and integrate the rod equations back to the
//! base. The rotation variations `Y(s) = [δθ_1(s) δθ_2(s) δθ_3(s)]` start at `Y(L) = I`; a point
//! where `Y(s)` becomes singular is conjugate to the free end (a rod clamped there would have a
//! neutral mode). Tip translations decouple (the loads do not depend on position), so the
//! rotational block decides. Between the integration nodes a singularity shows as a sign change of
//! `det Y` (a simple zero) or, when two fields vanish together (the straight rod of an isotropic
//! section, where `det Y = (1 − β(L − s)/L)²` only touches zero), as a real eigenvalue of `Y` that
//! has crossed to ≤ 0; both are checked at every node.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use super::solve::{CatheterError, CatheterInput, CatheterSolution, tip_wrench};
use super::{CatheterParams, RodState};

/// The conjugate-point test's outcome.
///
/// # Example
/// The straight unit rod with a field of β = 0.5 along it is stable; β = 1.5 against it is not:
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{solve, stability, CatheterInput, CatheterParams, SolveSettings};
/// let p = CatheterParams::unit_rod();
/// let check = |b: Vector3<f64>| -> Result<_, steer_plants::catheter::CatheterError> {
///     let input = CatheterInput::new(1.0, b);
///     stability(&p, &input, &solve(&p, &input, None, &SolveSettings::default())?)
/// };
/// let along = check(Vector3::new(0.0, 0.0, 0.5))?;
/// assert!(along.stable && along.conjugate_point.is_none() && along.margin > 0.0);
/// let against = check(Vector3::new(0.0, 0.0, -1.5))?;
/// assert!(!against.stable && against.conjugate_point.is_some() && against.margin < along.margin);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stability {
    /// No conjugate point in `[0, L)`.
    pub stable: bool,
    /// The conjugate point nearest the tip, as arc length from the base (m), if any.
    pub conjugate_point: Option<f64>,
    /// `min det Y(s)` over the nodes (1 at the tip; ≤ 0 when unstable).
    pub margin: f64,
}

/// The conjugate-point test at a converged `solution` of `input` (one backward integration per
/// tip rotation axis, plus one unperturbed).
///
/// # Errors
/// [`CatheterError::InvalidInput`] when the backward integration is not finite.
///
/// # Example
/// The straight unit rod held against a field of β = 1.5 (β = μ|B|L/EI): the Jacobi field of a
/// tip tilt is `δθ(s) = δθ (1 − β (L − s)/L)`, which vanishes at `s = L (1 − 1/β) = 1/3`.
/// ```
/// use nalgebra::Vector3;
/// use steer_plants::catheter::{solve, stability, CatheterInput, CatheterParams, SolveSettings};
/// let (p, input) = (CatheterParams::unit_rod(), CatheterInput::new(1.0, Vector3::new(0.0, 0.0, -1.5)));
/// let s = solve(&p, &input, None, &SolveSettings::default())?;
/// let st = stability(&p, &input, &s)?;
/// assert!(!st.stable && (st.conjugate_point.unwrap_or(0.0) - 1.0 / 3.0).abs() <= 0.01);
/// # Ok::<(), steer_plants::catheter::CatheterError>(())
/// ```
pub fn stability(
    params: &CatheterParams,
    input: &CatheterInput,
    solution: &CatheterSolution,
) -> Result<Stability, CatheterError> {
    let tip = |r: Matrix3<f64>| {
        let mut y = RodState {
            r,
            ..solution.end_state()
        };
        let (n, m) = tip_wrench(params, input, &y);
        y.n = n;
        y.m = m;
        y
    };
    let rotations = |start: RodState| {
        let mut out = Vec::with_capacity(params.steps + 1);
        params.integrate_from(start, -input.length, |y| out.push(y.r));
        out
    };
    let base = rotations(tip(solution.end_rotation));
    let eps = 1e-6;
    let perturbed: Vec<Vec<Matrix3<f64>>> = (0..3)
        .map(|j| {
            let tilt = Rotation3::from_scaled_axis(Vector3::ith(j, eps));
            rotations(tip(tilt.matrix() * solution.end_rotation))
        })
        .collect();
    let (mut margin, mut conjugate_point) = (f64::INFINITY, None);
    let ds = input.length / params.steps.max(1) as f64;
    for (i, r) in base.iter().enumerate() {
        let y = Matrix3::from_fn(|row, col| {
            // δθ_col(s) = vee(R'(s) R(s)ᵀ) / ε, from the skew part
            let d = perturbed[col][i] * r.transpose();
            let w = Vector3::new(
                d[(2, 1)] - d[(1, 2)],
                d[(0, 2)] - d[(2, 0)],
                d[(1, 0)] - d[(0, 1)],
            );
            w[row] / (2.0 * eps)
        });
        let det = y.determinant();
        if !det.is_finite() {
            return Err(CatheterError::InvalidInput(
                "non-finite Jacobi field in the stability test".into(),
            ));
        }
        margin = margin.min(det);
        // a real eigenvalue ≤ 0 has passed through zero (eigenvalues start at 1 and move
        // continuously; a complex pair cannot reach the real axis at zero without meeting there)
        let crossed = has_nonpositive_real_eigenvalue(&y);
        if (det <= 0.0 || crossed) && conjugate_point.is_none() {
            conjugate_point = Some((input.length - i as f64 * ds).max(0.0));
        }
    }
    Ok(Stability {
        stable: conjugate_point.is_none(),
        conjugate_point,
        margin,
    })
}

/// Whether the 3 × 3 matrix has a real eigenvalue ≤ 0, from its characteristic polynomial
/// `p(λ) = λ³ − a λ² + b λ − c` (closed form; nalgebra's iterative Schur form can take minutes on
/// a nearly scalar matrix): `p(−∞) = −∞`, so such a root exists exactly when `p` reaches 0 on
/// `(−∞, 0]`, i.e. at `λ = 0` (`c ≤ 0`) or at a local maximum `λ* ≤ 0`.
fn has_nonpositive_real_eigenvalue(y: &Matrix3<f64>) -> bool {
    let a = y.trace();
    let b = y[(0, 0)] * y[(1, 1)] - y[(0, 1)] * y[(1, 0)] + y[(0, 0)] * y[(2, 2)]
        - y[(0, 2)] * y[(2, 0)]
        + y[(1, 1)] * y[(2, 2)]
        - y[(1, 2)] * y[(2, 1)];
    let c = y.determinant();
    if c <= 0.0 {
        return true;
    }
    let disc = a * a - 3.0 * b;
    if disc < 0.0 {
        return false; // p is monotone
    }
    // the local maximum of p is at the smaller critical point
    let critical = (a - disc.sqrt()) / 3.0;
    let p = |l: f64| ((l - a) * l + b) * l - c;
    // a double root (the symmetric case) touches zero: allow its rounding
    critical <= 0.0 && p(critical) >= -1e-12 * (1.0 + a.abs() + b.abs() + c.abs())
}

/// Whether the equilibrium is stable (see [`stability`]).
///
/// # Errors
/// As [`stability`].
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
    stability(params, input, solution).map(|s| s.stable)
}
