//! Current allocation (docs/decisions/0012-emns-actuation.md): the coil currents that make a desired field
//! (and gradient) at a point. The minimum-norm least-squares solution through the SVD, and a
//! constrained one with clarabel: per-coil limits, an optional total-power cone, the field
//! exact or fitted, the gradient zero, free or specified. Out of reach, the limits still hold
//! and the miss is reported.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};
use nalgebra::{DMatrix, DVector, Dyn, OMatrix, U8, Vector3};
use serde::Serialize;

use super::EmnsError;
use super::calibration::Calibration;

/// What the gradient must be.
///
/// # Example
/// ```
/// use steer_emns::GradientRequest;
/// assert_eq!(GradientRequest::parse("zero"), Ok(GradientRequest::Zero));
/// assert!(GradientRequest::parse("1,2,3").is_err()); // five entries needed
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GradientRequest {
    /// Any gradient (three equations: the field only).
    Free,
    /// No gradient (no force on the magnet).
    Zero,
    /// These five entries, T/m, `[dBx/dx, dBx/dy, dBx/dz, dBy/dy, dBy/dz]`.
    Specified([f64; 5]),
}

impl GradientRequest {
    /// `free`, `zero` or five comma-separated numbers (T/m).
    ///
    /// # Errors
    /// A message for anything else.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "free" => Ok(Self::Free),
            "zero" => Ok(Self::Zero),
            _ => {
                let v: Vec<f64> = text
                    .split(',')
                    .map(|s| s.trim().parse::<f64>().map_err(|e| format!("{s:?}: {e}")))
                    .collect::<Result<_, _>>()?;
                match <[f64; 5]>::try_from(v.as_slice()) {
                    Ok(g) if g.iter().all(|x| x.is_finite()) => Ok(Self::Specified(g)),
                    _ => Err(format!(
                        "expected free, zero or five finite numbers, got {text:?}"
                    )),
                }
            }
        }
    }

    fn target(&self) -> Option<[f64; 5]> {
        match self {
            Self::Free => None,
            Self::Zero => Some([0.0; 5]),
            Self::Specified(g) => Some(*g),
        }
    }
}

/// The limits of the coils and amplifiers.
///
/// # Example
/// ```
/// let l = steer_emns::CoilLimits::uniform(8, 20.0);
/// assert_eq!(l.max_current_a.len(), 8);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoilLimits {
    /// Largest |I_k| per coil, A.
    pub max_current_a: Vec<f64>,
    /// Largest total power `Σ R_k I_k²`, W, with the coils' resistances (Ω), if limited.
    pub max_power: Option<(f64, Vec<f64>)>,
}

impl CoilLimits {
    /// The same current limit on `coils` coils, no power limit.
    pub fn uniform(coils: usize, max_current_a: f64) -> Self {
        Self {
            max_current_a: vec![max_current_a; coils],
            max_power: None,
        }
    }

    fn validate(&self, coils: usize) -> Result<(), EmnsError> {
        let bad = |why: String| EmnsError::Allocation(why);
        if self.max_current_a.len() != coils {
            return Err(bad(format!(
                "{} current limits for {coils} coils",
                self.max_current_a.len()
            )));
        }
        if let Some(v) = self
            .max_current_a
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0))
        {
            return Err(bad(format!(
                "current limit {v} A must be finite and positive"
            )));
        }
        if let Some((p, r)) = &self.max_power {
            if !(p.is_finite() && *p > 0.0) {
                return Err(bad(format!(
                    "power limit {p} W must be finite and positive"
                )));
            }
            if r.len() != coils || r.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(bad(format!(
                    "need {coils} finite positive resistances, got {r:?}"
                )));
            }
        }
        Ok(())
    }
}

/// How an allocation ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum AllocationStatus {
    /// The request is met (to the solver's tolerance) within every limit.
    Exact,
    /// The request is out of reach: the currents are the best least-squares fit within the
    /// limits; `miss_t` says by how much.
    OutOfReach,
    /// The solver failed; its status is given and no currents are applied.
    SolverFailed {
        /// clarabel's status.
        solver_status: String,
    },
}

/// The result of an allocation.
///
/// # Example
/// 10 mT at the OctoMag's centre with zero gradient, within 8 A per coil:
/// ```
/// use nalgebra::Vector3;
/// use steer_emns::{allocate, AllocationSettings, Calibration, CoilLimits, FieldFit, GradientRequest};
/// let c = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
/// let settings = AllocationSettings { limits: CoilLimits::uniform(8, 8.0), fit: FieldFit::Exact };
/// let a = allocate(&c, &Vector3::new(0.0, 0.01, 0.0), &GradientRequest::Zero, &Vector3::zeros(), &settings)?;
/// assert_eq!((a.currents_a.len(), a.rank), (8, 8)); // field and five gradient rows
/// assert!((a.achieved_field_t[1] - 0.01).abs() < 1e-6 && a.miss_t < 1e-6);
/// assert!(a.achieved_gradient5_t_per_m.iter().all(|g| g.abs() < 1e-6) && a.gradient_miss_t_per_m < 1e-6);
/// assert!(a.currents_a.iter().all(|i| i.abs() <= 8.0 + 1e-9));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Allocation {
    /// Currents, A, in coil order.
    pub currents_a: Vec<f64>,
    /// The field they make at the point, T (without the offset).
    pub achieved_field_t: [f64; 3],
    /// Their gradient's five entries, T/m.
    pub achieved_gradient5_t_per_m: [f64; 5],
    /// `|achieved − asked|` of the field, T.
    pub miss_t: f64,
    /// `|achieved − asked|` of the gradient entries asked for, T/m (0 when free).
    pub gradient_miss_t_per_m: f64,
    /// Total power `Σ R_k I_k²`, W, when resistances are known.
    pub power_w: Option<f64>,
    /// How it ended.
    pub status: AllocationStatus,
    /// Which method and, for clarabel, its status and iterations.
    pub solver: String,
    /// Rank of the rows used (3 for the field, 8 with a gradient) of the actuation matrix.
    pub rank: usize,
}

/// The rows of the problem: the field, and the gradient unless it is free.
fn rows(
    actuation: &OMatrix<f64, U8, Dyn>,
    field: &Vector3<f64>,
    gradient: &GradientRequest,
) -> (DMatrix<f64>, DVector<f64>) {
    let k = actuation.ncols();
    match gradient.target() {
        None => (
            DMatrix::from_fn(3, k, |i, j| actuation[(i, j)]),
            DVector::from_column_slice(field.as_slice()),
        ),
        Some(g) => {
            let mut b = DVector::zeros(8);
            b.rows_mut(0, 3).copy_from(field);
            for (i, v) in g.iter().enumerate() {
                b[3 + i] = *v;
            }
            (DMatrix::from_fn(8, k, |i, j| actuation[(i, j)]), b)
        }
    }
}

/// Relative singular-value cut-off of the pseudo-inverse.
const RANK_TOLERANCE: f64 = 1e-10;

/// The minimum-norm least-squares currents `I = A⁺ b` for the field (and gradient) asked at `p`,
/// with the rank of `A`; no limits. Full row rank goes through a QR of `Aᵀ`, anything else
/// through the SVD.
///
/// # Errors
/// [`EmnsError::NonFinite`] for a non-finite request.
///
/// # Example
/// ```
/// # use nalgebra::Vector3;
/// # use steer_emns::{Calibration, GradientRequest, minimum_norm};
/// let c = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
/// let a = minimum_norm(&c, &Vector3::new(0.0, 0.0, 0.02), &GradientRequest::Zero, &Vector3::zeros())?;
/// assert_eq!(a.rank, 8);
/// assert!(a.miss_t < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn minimum_norm(
    calibration: &Calibration,
    field: &Vector3<f64>,
    gradient: &GradientRequest,
    p: &Vector3<f64>,
) -> Result<Allocation, EmnsError> {
    check_request(field, gradient, p)?;
    let actuation = calibration.actuation(p);
    let (a, b) = rows(&actuation, field, gradient);
    let (currents, rank, method) = match min_norm_qr(&a, &b) {
        Some(x) => (
            x,
            a.nrows(),
            "minimum-norm least squares (QR of Aᵀ, full row rank)",
        ),
        None => {
            let svd = a.clone().svd(true, true);
            let top = svd.singular_values.max();
            let rank = svd
                .singular_values
                .iter()
                .filter(|s| **s > RANK_TOLERANCE * top)
                .count();
            let x = svd
                .pseudo_inverse(RANK_TOLERANCE * top)
                .map_err(|e| EmnsError::Allocation(e.to_string()))?
                * &b;
            (x, rank, "minimum-norm least squares (SVD, rank deficient)")
        }
    };
    Ok(report(
        &actuation,
        field,
        gradient,
        currents.as_slice(),
        None,
        AllocationStatus::Exact,
        method.into(),
        rank,
    )
    .with_reach(&b, &a))
}

/// `x = Q R⁻ᵀ b` from `Aᵀ = Q R`: the minimum-norm solution of `A x = b` when `A` (m × K,
/// m ≤ K) has full row rank (every `|R_ii|` above the tolerance); `None` otherwise.
fn min_norm_qr(a: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    let (m, k) = a.shape();
    if m > k {
        return None;
    }
    let qr = a.transpose().qr();
    let r = qr.r();
    let top = r.diagonal().amax();
    if top <= 0.0 || r.diagonal().iter().any(|d| d.abs() <= RANK_TOLERANCE * top) {
        return None;
    }
    let y = r.transpose().solve_lower_triangular(b)?;
    Some(qr.q() * y)
}

fn check_request(
    field: &Vector3<f64>,
    gradient: &GradientRequest,
    p: &Vector3<f64>,
) -> Result<(), EmnsError> {
    for (what, v) in [("field", field), ("point", p)] {
        if let Some(&value) = v.iter().find(|x| !x.is_finite()) {
            return Err(EmnsError::NonFinite { what, value });
        }
    }
    if let Some(g) = gradient.target()
        && let Some(&value) = g.iter().find(|x| !x.is_finite())
    {
        return Err(EmnsError::NonFinite {
            what: "gradient",
            value,
        });
    }
    Ok(())
}

fn report(
    actuation: &OMatrix<f64, U8, Dyn>,
    field: &Vector3<f64>,
    gradient: &GradientRequest,
    currents: &[f64],
    resistances: Option<&[f64]>,
    status: AllocationStatus,
    solver: String,
    rank: usize,
) -> Allocation {
    let i = DVector::from_column_slice(currents);
    let achieved = actuation * &i;
    let achieved_field = Vector3::new(achieved[0], achieved[1], achieved[2]);
    let achieved_gradient = [
        achieved[3],
        achieved[4],
        achieved[5],
        achieved[6],
        achieved[7],
    ];
    let gradient_miss = gradient.target().map_or(0.0, |g| {
        g.iter()
            .zip(&achieved_gradient)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    });
    Allocation {
        currents_a: currents.to_vec(),
        achieved_field_t: [achieved_field[0], achieved_field[1], achieved_field[2]],
        achieved_gradient5_t_per_m: achieved_gradient,
        miss_t: (achieved_field - field).norm(),
        gradient_miss_t_per_m: gradient_miss,
        power_w: resistances.map(|r| r.iter().zip(currents).map(|(r, i)| r * i * i).sum()),
        status,
        solver,
        rank,
    }
}

impl Allocation {
    /// Marks a least-squares solution that does not meet the request as out of reach.
    fn with_reach(mut self, b: &DVector<f64>, a: &DMatrix<f64>) -> Self {
        let residual = (a * DVector::from_column_slice(&self.currents_a) - b).norm();
        if residual > 1e-9 * b.norm().max(1e-12) {
            self.status = AllocationStatus::OutOfReach;
        }
        self
    }
}

/// How the field enters the constrained problem.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FieldFit {
    /// The field (and gradient) as equalities; out of reach falls back to the best fit.
    Exact,
    /// Minimize `w ‖A I − b‖² + ‖I‖²` (rows scaled to unit norm) within the limits.
    WeightedLeastSquares {
        /// The weight `w` of the fit against the currents' norm.
        weight: f64,
    },
}

/// Settings of [`allocate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AllocationSettings {
    /// The limits.
    pub limits: CoilLimits,
    /// Exact or fitted.
    pub fit: FieldFit,
}

/// The currents for the field (and gradient) asked at `p`, within the coil limits, by clarabel.
/// With [`FieldFit::Exact`] the smallest currents (or the least power when resistances are
/// given) that meet the request; when no such currents exist within the limits, the best
/// least-squares fit within them, marked [`AllocationStatus::OutOfReach`] with its miss. The
/// interior-point solution is then polished on its active set (coils at their limit fixed,
/// the rest by an exact constrained least-squares solve) when that keeps every limit.
///
/// # Errors
/// [`EmnsError::NonFinite`] or [`EmnsError::Allocation`] for an invalid request or limits.
///
/// # Example
/// ```
/// # use nalgebra::Vector3;
/// use steer_emns::{allocate, AllocationSettings, AllocationStatus, Calibration, CoilLimits, FieldFit, GradientRequest};
/// let c = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
/// let settings = AllocationSettings { limits: CoilLimits::uniform(8, 8.0), fit: FieldFit::Exact };
/// let ok = allocate(&c, &Vector3::new(0.0, 0.01, 0.0), &GradientRequest::Zero, &Vector3::zeros(), &settings)?;
/// assert_eq!(ok.status, AllocationStatus::Exact);
/// let far = allocate(&c, &Vector3::new(0.0, 0.5, 0.0), &GradientRequest::Free, &Vector3::zeros(), &settings)?;
/// assert_eq!(far.status, AllocationStatus::OutOfReach); // 0.5 T is out of reach at 8 A
/// assert!(far.currents_a.iter().all(|i| i.abs() <= 8.0 + 1e-9) && far.miss_t > 0.1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn allocate(
    calibration: &Calibration,
    field: &Vector3<f64>,
    gradient: &GradientRequest,
    p: &Vector3<f64>,
    settings: &AllocationSettings,
) -> Result<Allocation, EmnsError> {
    check_request(field, gradient, p)?;
    let k = calibration.coils.len();
    settings.limits.validate(k)?;
    if let FieldFit::WeightedLeastSquares { weight } = settings.fit
        && !(weight.is_finite() && weight > 0.0)
    {
        return Err(EmnsError::Allocation(format!(
            "the fit weight {weight} must be finite and positive"
        )));
    }
    let actuation = calibration.actuation(p);
    let (a, b) = rows(&actuation, field, gradient);
    let rank = a.clone().svd(false, false).rank(RANK_TOLERANCE * a.norm());
    // scale each row to unit norm: the equations are then comparable and well conditioned
    let mut a_s = a.clone();
    let mut b_s = b.clone();
    for i in 0..a.nrows() {
        let n = a.row(i).norm();
        if n > 0.0 {
            a_s.row_mut(i).scale_mut(1.0 / n);
            b_s[i] /= n;
        }
    }
    let resistances = settings
        .limits
        .max_power
        .as_ref()
        .map(|(_, r)| r.as_slice());
    let give_up = |status| failed(&actuation, field, gradient, resistances, status, rank);
    let (solution, solver) = match settings.fit {
        FieldFit::Exact => match solve(&a_s, &b_s, &settings.limits, None) {
            Ok(x) => (x, "clarabel: field as equalities".to_string()),
            Err(status) if is_infeasible(&status) => {
                let x = solve(&a_s, &b_s, &settings.limits, Some(1e6)).map_err(|s| {
                    EmnsError::Allocation(format!("the best-fit problem failed: {s:?}"))
                });
                match x {
                    Ok(x) => (x, format!("clarabel: out of reach ({status:?}), best fit")),
                    Err(e) => return Err(e),
                }
            }
            Err(status) => return Ok(give_up(status)),
        },
        FieldFit::WeightedLeastSquares { weight } => {
            match solve(&a_s, &b_s, &settings.limits, Some(weight)) {
                Ok(x) => (x, "clarabel: weighted least squares".to_string()),
                Err(status) => return Ok(give_up(status)),
            }
        }
    };
    let currents = polish(&a_s, &b_s, &settings.limits, solution, settings.fit);
    let out = report(
        &actuation,
        field,
        gradient,
        currents.as_slice(),
        resistances,
        AllocationStatus::Exact,
        solver,
        rank,
    );
    Ok(out.with_reach(&b, &a))
}

fn failed(
    actuation: &OMatrix<f64, U8, Dyn>,
    field: &Vector3<f64>,
    gradient: &GradientRequest,
    resistances: Option<&[f64]>,
    status: SolverStatus,
    rank: usize,
) -> Allocation {
    let zeros = vec![0.0; actuation.ncols()];
    report(
        actuation,
        field,
        gradient,
        &zeros,
        resistances,
        AllocationStatus::SolverFailed {
            solver_status: format!("{status:?}"),
        },
        format!("clarabel: {status:?}"),
        rank,
    )
}

fn is_infeasible(status: &SolverStatus) -> bool {
    matches!(
        status,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    )
}

/// A dense matrix as clarabel's CSC (upper triangle only when `upper`).
fn csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = Vec::with_capacity(cols + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..cols {
        for i in 0..rows {
            if upper && i > j {
                break;
            }
            let v = m[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// Solves `min ½ xᵀ W x` (W = 2·diag(R) or 2·I) s.t. `A x = b` when `fit` is `None`, or
/// `min ½ w ‖A x − b‖² + ½ xᵀ W x / 2` when `Some(w)`, with the limits; the status on failure.
fn solve(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    limits: &CoilLimits,
    fit: Option<f64>,
) -> Result<DVector<f64>, SolverStatus> {
    let k = a.ncols();
    let weights = match &limits.max_power {
        Some((_, r)) => DVector::from_column_slice(r),
        None => DVector::repeat(k, 1.0),
    };
    // normalize the currents by their limits: x = I / I_max
    let scale = DVector::from_column_slice(&limits.max_current_a);
    let a_x = DMatrix::from_fn(a.nrows(), k, |i, j| a[(i, j)] * scale[j]);
    let reg = DMatrix::from_diagonal(&weights.component_mul(&scale).component_mul(&scale));
    let reg = &reg / reg.max();
    let (p, q) = match fit {
        None => (reg.clone() * 2.0, DVector::zeros(k)),
        Some(w) => (
            a_x.transpose() * &a_x * w + reg.clone() * 1e-9,
            -(a_x.transpose() * b) * w,
        ),
    };
    let mut rows_a: Vec<DMatrix<f64>> = Vec::new();
    let mut rows_b: Vec<f64> = Vec::new();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if fit.is_none() {
        rows_a.push(a_x.clone());
        rows_b.extend(b.iter());
        cones.push(ZeroConeT(a.nrows()));
    }
    // |x_k| ≤ 1
    let eye = DMatrix::<f64>::identity(k, k);
    rows_a.push(eye.clone());
    rows_a.push(-eye);
    rows_b.extend(std::iter::repeat_n(1.0, 2 * k));
    cones.push(NonnegativeConeT(2 * k));
    if let Some((p_max, r)) = &limits.max_power {
        // ‖√R ∘ I_max ∘ x‖ ≤ √P_max: s = [√P_max; √R_k I_max,k x_k]
        let mut soc = DMatrix::zeros(k + 1, k);
        for j in 0..k {
            soc[(j + 1, j)] = -(r[j].sqrt() * scale[j]);
        }
        rows_a.push(soc);
        rows_b.push(p_max.sqrt());
        rows_b.extend(std::iter::repeat_n(0.0, k));
        cones.push(SecondOrderConeT(k + 1));
    }
    let total: usize = rows_a.iter().map(DMatrix::nrows).sum();
    let mut big = DMatrix::zeros(total, k);
    let mut at = 0;
    for block in &rows_a {
        big.rows_mut(at, block.nrows()).copy_from(block);
        at += block.nrows();
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_feas(1e-10)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .build()
        .map_err(|_| SolverStatus::NumericalError)?;
    let mut solver = DefaultSolver::new(
        &csc(&p, true),
        q.as_slice(),
        &csc(&big, false),
        &rows_b,
        &cones,
        settings,
    )
    .map_err(|_| SolverStatus::NumericalError)?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(DVector::from_iterator(
            k,
            solver
                .solution
                .x
                .iter()
                .zip(scale.iter())
                .map(|(x, s)| x * s),
        )),
        other => Err(other),
    }
}

/// Polishes an interior-point solution on its active set: coils within 1e-6 of their limit stay
/// there, the others solve the equality-constrained minimum-norm problem exactly (or, for a fit,
/// the least-squares one). Kept only if every limit still holds; the power cone disables it.
fn polish(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    limits: &CoilLimits,
    x: DVector<f64>,
    fit: FieldFit,
) -> DVector<f64> {
    if limits.max_power.is_some() || !matches!(fit, FieldFit::Exact) {
        return x;
    }
    let k = x.len();
    let at_limit: Vec<bool> = (0..k)
        .map(|j| x[j].abs() >= limits.max_current_a[j] * (1.0 - 1e-6))
        .collect();
    let free: Vec<usize> = (0..k).filter(|j| !at_limit[*j]).collect();
    if free.is_empty() {
        return x;
    }
    let mut rhs = b.clone();
    for j in (0..k).filter(|j| at_limit[*j]) {
        let fixed = limits.max_current_a[j] * x[j].signum();
        rhs -= a.column(j) * fixed;
    }
    let a_f = DMatrix::from_fn(a.nrows(), free.len(), |i, j| a[(i, free[j])]);
    let tolerance = RANK_TOLERANCE * a_f.norm();
    let Ok(pinv) = a_f.pseudo_inverse(tolerance) else {
        return x;
    };
    let x_f = pinv * rhs;
    let mut polished = x.clone();
    for (n, &j) in free.iter().enumerate() {
        polished[j] = x_f[n];
    }
    for j in (0..k).filter(|j| at_limit[*j]) {
        polished[j] = limits.max_current_a[j] * x[j].signum();
    }
    let within = (0..k).all(|j| polished[j].abs() <= limits.max_current_a[j] * (1.0 + 1e-12));
    let meets = (a * &polished - b).norm() <= (a * &x - b).norm().max(1e-15);
    if within && meets { polished } else { x }
}
