//! Observed control for a model given from Python: a callable `x⁺ = f(x, u, p, t)` or a traced
//! one ([`Tape`], see `docs/decisions/0019-traced-python-models.md`). The core's Algorithms 1–3
//! (EKF or UKF backend) run with the built-in quadratic tracking of `H [x; u]` toward a reference
//! (constant or per horizon step), a stage cost given by its gradient and Hessian in `[x; u]` (the
//! gradient mode), or a traced stage cost whose derivatives come from dual numbers. A callable's
//! dual numbers are carried by its Jacobians in `x` and `u` (the user's, or central differences),
//! as in [`crate::nonlinear::callables`]; a traced transition is evaluated on the dual numbers themselves.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use steer_controllers::observed::{
    Algorithm, Backend, ControlProblem, GradientDescent, HorizonSettings, Objective,
    ObservedControlError, PseudoMeasurement, QuadraticTracking, StageCost, solve,
};
use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};

use crate::nonlinear::callables::{
    arguments, call_python, failure, first_order, is_plain, matrix_result,
};
use crate::nonlinear::tape::Tape;

/// The transition: a Python function (with its Jacobians, or central differences), or a
/// traced one ([`Tape`]) that runs in Rust on dual numbers.
#[derive(Debug)]
pub(crate) enum Dynamics {
    Python {
        f: Py<PyAny>,
        /// `(A, B)` of `f` at `(x, u)`, or central differences.
        jacobian: Option<Py<PyAny>>,
        params: Vec<f64>,
    },
    Traced {
        tape: Tape,
        params: Vec<f64>,
    },
}

/// `f(x, u, p, t)` called in Python, at the real parts.
fn python_value(
    f: &Py<PyAny>,
    params: &[f64],
    x: &[f64],
    u: &[f64],
    t: f64,
) -> Result<DMatrix<f64>, ModelError> {
    call_python("f", f, (x, u, params), t, (x.len(), 1))
}

/// `(∂f/∂x, ∂f/∂u)` of a Python `f` at `(x, u)`: `jacobian_f`'s, or central differences.
fn python_jacobians(
    f: &Py<PyAny>,
    jacobian: Option<&Py<PyAny>>,
    params: &[f64],
    x: &[f64],
    u: &[f64],
    t: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    let (n, m) = (x.len(), u.len());
    if let Some(j) = jacobian {
        return Python::attach(|py| {
            let out = (|| -> PyResult<(DMatrix<f64>, DMatrix<f64>)> {
                let pair = j.bind(py).call1(arguments(py, (x, u, params), t)?)?;
                let a = matrix_result("jacobian_f's A", &pair.get_item(0)?, (n, n))?;
                let b = matrix_result("jacobian_f's B", &pair.get_item(1)?, (n, m))?;
                Ok((a, b))
            })();
            out.map_err(|e| failure("jacobian_f", t, e))
        });
    }
    let mut chi: Vec<f64> = x.iter().chain(u).copied().collect();
    let mut jac = DMatrix::zeros(n, n + m);
    for j in 0..n + m {
        let step = f64::EPSILON.cbrt() * chi[j].abs().max(1.0);
        let centre = chi[j];
        chi[j] = centre + step;
        let up = python_value(f, params, &chi[..n], &chi[n..], t)?;
        chi[j] = centre - step;
        let down = python_value(f, params, &chi[..n], &chi[n..], t)?;
        chi[j] = centre;
        jac.set_column(j, &((up - down) / (2.0 * step)).column(0));
    }
    Ok((
        jac.columns(0, n).into_owned(),
        jac.columns(n, m).into_owned(),
    ))
}

/// `f` as a core plant: the value at the real parts, the dual parts carried by the Jacobians.
struct Plant<const NX: usize, const NU: usize> {
    dynamics: Arc<Dynamics>,
}

impl<const NX: usize, const NU: usize> DiscretePlant<NX, NU> for Plant<NX, NU> {
    fn states(&self) -> [Signal; NX] {
        [Signal::new("x", ""); NX]
    }
    fn inputs(&self) -> [Signal; NU] {
        [Signal::new("u", ""); NU]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        _p: &SVector<D, 0>,
        t: f64,
        _dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        match self.dynamics.as_ref() {
            Dynamics::Traced { tape, params } => {
                let inputs: Vec<D> = x
                    .iter()
                    .chain(u.iter())
                    .copied()
                    .chain(params.iter().map(|&p| D::from(p)))
                    .chain(std::iter::once(D::from(t)))
                    .collect();
                let mut out = SVector::<D, NX>::zeros();
                tape.evaluate_finite(&inputs, t, out.as_mut_slice())?;
                Ok(out)
            }
            Dynamics::Python {
                f,
                jacobian,
                params,
            } => {
                let xr: Vec<f64> = x.iter().map(|v| v.re()).collect();
                let ur: Vec<f64> = u.iter().map(|v| v.re()).collect();
                let value = python_value(f, params, &xr, &ur, t)?;
                if is_plain::<D>() {
                    return Ok(first_order(&value, &[]));
                }
                let (a, b) = python_jacobians(f, jacobian.as_ref(), params, &xr, &ur, t)?;
                Ok(first_order(
                    &value,
                    &[(&a, x.as_slice()), (&b, u.as_slice())],
                ))
            }
        }
    }
}

/// The objective: quadratic tracking (no Python in it), a stage cost's gradient and Hessian
/// from Python, or a traced stage cost (its gradient and Hessian by hyper-dual numbers), both
/// with the gradient mode's variance α.
pub(crate) enum Cost {
    Quadratic(QuadraticTracking),
    Derivatives { f: Py<PyAny>, alpha: f64 },
    Stage { tape: Tape, alpha: f64 },
}

/// A traced stage cost `ℓ(x, u, k, t)` as the core's [`StageCost`].
struct TracedStage<'a>(&'a Tape);

impl<const NX: usize, const NU: usize> StageCost<NX, NU> for TracedStage<'_> {
    fn cost<D: Scalar>(
        &self,
        k: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
    ) -> Result<D, ModelError> {
        let inputs: Vec<D> = x
            .iter()
            .chain(u.iter())
            .copied()
            .chain([D::from(k as f64), D::from(t)])
            .collect();
        let mut out = [D::zero()];
        self.0.evaluate_finite(&inputs, t, &mut out)?;
        Ok(out[0])
    }
}

impl std::fmt::Debug for Cost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Quadratic(q) => q.fmt(f),
            Self::Derivatives { alpha, .. } => write!(f, "Derivatives {{ alpha: {alpha} }}"),
            Self::Stage { tape, alpha } => write!(f, "Stage {{ tape: {tape:?}, alpha: {alpha} }}"),
        }
    }
}

/// A shared [`Cost`] (the problem owns its objective; the Python object owns the cost).
#[derive(Debug, Clone)]
struct SharedCost(Arc<Cost>);

impl<const NX: usize, const NU: usize> Objective<NX, NU> for SharedCost {
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Result<PseudoMeasurement, ModelError> {
        match self.0.as_ref() {
            Cost::Quadratic(q) => Objective::<NX, NU>::measure(q, k, t, x, u),
            Cost::Stage { tape, alpha } => Objective::<NX, NU>::measure(
                &GradientDescent {
                    cost: TracedStage(tape),
                    alpha: *alpha,
                },
                k,
                t,
                x,
                u,
            ),
            Cost::Derivatives { f, alpha } => {
                let n = NX + NU;
                Python::attach(|py| {
                    let out = (|| -> PyResult<PseudoMeasurement> {
                        let args = PyTuple::new(
                            py,
                            [
                                crate::conversions::arrays::array(
                                    py,
                                    x.iter().copied().collect(),
                                    &[NX],
                                )?,
                                crate::conversions::arrays::array(
                                    py,
                                    u.iter().copied().collect(),
                                    &[NU],
                                )?,
                                k.into_pyobject(py)?.into_any(),
                                t.into_pyobject(py)?.into_any(),
                            ],
                        )?;
                        let pair = f.bind(py).call1(args)?;
                        let g = matrix_result(
                            "cost_derivatives' gradient",
                            &pair.get_item(0)?,
                            (n, 1),
                        )?;
                        let h =
                            matrix_result("cost_derivatives' Hessian", &pair.get_item(1)?, (n, n))?;
                        Ok(PseudoMeasurement {
                            residual: -g.column(0).into_owned(),
                            sensitivity: h,
                            covariance: DMatrix::identity(n, n) * *alpha,
                        })
                    })();
                    out.map_err(|e| failure("cost_derivatives", t, e))
                })
            }
        }
    }
}

/// How a problem is solved.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Solver {
    pub dt: f64,
    pub algorithm: Algorithm,
    pub backend: Backend,
}

/// A solved horizon at run-time sizes.
#[derive(Debug, Clone)]
pub(crate) struct HorizonSolution {
    pub u: Vec<f64>,
    pub steps: usize,
    pub outcome: steer_framework::Outcome,
    pub rho: Option<f64>,
    pub tau: Option<f64>,
    pub control_variance: Option<f64>,
    pub plan: Vec<f64>,
}

/// The initial state, the last control and the horizon of one solve.
#[derive(Debug, Clone)]
pub(crate) struct Start {
    pub x0: Vec<f64>,
    pub u_last: Vec<f64>,
    pub t0: f64,
    pub horizon: HorizonSettings,
}

/// The solve for one pair of sizes.
pub(crate) trait ControlEngine {
    fn solve(
        &self,
        dynamics: &Arc<Dynamics>,
        cost: &Arc<Cost>,
        rate_weight: &DMatrix<f64>,
        solver: Solver,
        start: &Start,
    ) -> Result<HorizonSolution, ObservedControlError>;
}

struct Sized<const NX: usize, const NU: usize>;

/// The most states and inputs observed control from Python takes.
pub(crate) const MAX_CONTROL_SIZES: (usize, usize) = (8, 3);

/// The implementation for `nx` states and `nu` inputs.
///
/// # Errors
/// A message for sizes outside [`MAX_CONTROL_SIZES`].
pub(crate) fn control_engine(nx: usize, nu: usize) -> Result<Box<dyn ControlEngine>, String> {
    macro_rules! sizes {
        ($($n:literal),*) => {
            match (nx, nu) {
                $(
                    ($n, 1) => Ok(Box::new(Sized::<$n, 1>)),
                    ($n, 2) => Ok(Box::new(Sized::<$n, 2>)),
                    ($n, 3) => Ok(Box::new(Sized::<$n, 3>)),
                )*
                _ => Err(format!(
                    "{nx} states and {nu} inputs: observed control from Python takes 1 to {} states and 1 to {} inputs",
                    MAX_CONTROL_SIZES.0, MAX_CONTROL_SIZES.1
                )),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8)
}

impl<const NX: usize, const NU: usize> ControlEngine for Sized<NX, NU> {
    fn solve(
        &self,
        dynamics: &Arc<Dynamics>,
        cost: &Arc<Cost>,
        rate_weight: &DMatrix<f64>,
        solver: Solver,
        start: &Start,
    ) -> Result<HorizonSolution, ObservedControlError> {
        let problem = ControlProblem::new(
            Plant::<NX, NU> {
                dynamics: Arc::clone(dynamics),
            },
            SVector::zeros(),
            solver.dt,
            SharedCost(Arc::clone(cost)),
            SMatrix::<f64, NU, NU>::from_iterator(rate_weight.iter().copied()),
        )?
        .with_solver(solver.algorithm, solver.backend)?;
        let s = solve(
            &problem,
            &SVector::from_iterator(start.x0.iter().copied()),
            &SVector::from_iterator(start.u_last.iter().copied()),
            start.t0,
            &[],
            &start.horizon,
        )?;
        Ok(HorizonSolution {
            u: s.u.iter().copied().collect(),
            steps: s.steps,
            outcome: s.outcome,
            rho: s.rho,
            tau: s.tau,
            control_variance: s.control_variance,
            plan: s.plan.iter().flat_map(|u| u.iter().copied()).collect(),
        })
    }
}

/// The reference `z(k, t)` of quadratic tracking.
pub(crate) type Reference = Box<dyn Fn(usize, f64) -> DVector<f64> + Send + Sync>;

/// A reference for quadratic tracking: constant, or one row per horizon step (the last row
/// after the end).
pub(crate) fn reference_fn(reference: &Bound<'_, PyAny>, rows: usize) -> PyResult<Reference> {
    let (shape, data) = crate::conversions::arrays::values("reference", reference)?;
    match shape.as_slice() {
        [n] if *n == rows => {
            let z = DVector::from_vec(data);
            Ok(Box::new(move |_, _| z.clone()))
        }
        [k, n] if *n == rows && *k > 0 => {
            let table: Vec<DVector<f64>> = data.chunks(rows).map(DVector::from_row_slice).collect();
            Ok(Box::new(move |k, _| {
                table
                    .get(k)
                    .or(table.last())
                    .cloned()
                    .unwrap_or_else(|| DVector::zeros(rows))
            }))
        }
        _ => Err(crate::errors::invalid(
            "reference",
            format!("shape {shape:?}, expected ({rows},) or (K, {rows})"),
        )),
    }
}
