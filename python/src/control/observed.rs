//! `steer.ObservedControl`: observed control (model-predictive control solved by a Kalman
//! filter that treats the targets as measurements) of a model given by a Python callable.

use std::sync::Arc;

use nalgebra::DMatrix;
use pyo3::prelude::*;
use steer_controllers::observed::{Algorithm, Backend, HorizonSettings, QuadraticTracking};

use crate::control::solve::{Cost, Dynamics, Solver, Start, control_engine, reference_fn};
use crate::conversions::arrays::{array, matrix};
use crate::errors::{invalid, steer_error};
use crate::nonlinear::tape::Tape;

/// Observed control of `x[k+1] = f(x[k], u[k], p, t)`.
#[pyclass(module = "steer._native", subclass, name = "ObservedControl")]
#[derive(Debug)]
pub(crate) struct ObservedControl {
    dynamics: Arc<Dynamics>,
    cost: Arc<Cost>,
    rate_weight: DMatrix<f64>,
    solver: Solver,
    nx: usize,
    nu: usize,
}

/// The gradient mode's variance α, checked.
fn check_alpha(alpha: f64) -> PyResult<()> {
    if alpha.is_finite() && alpha > 0.0 {
        Ok(())
    } else {
        Err(invalid("alpha", format!("{alpha} must be finite and > 0")))
    }
}

/// An optional argument that was given (not absent, not None).
fn given<'py>(o: Option<&Bound<'py, PyAny>>) -> Option<Bound<'py, PyAny>> {
    o.filter(|o| !o.is_none()).cloned()
}

#[pymethods]
impl ObservedControl {
    /// `ObservedControl(f, n_states, n_inputs, dt, rate_weight, *, params=None,
    /// jacobian_f=None, selection=None, weight=None, reference=None, cost_derivatives=None,
    /// stage_cost=None, alpha=1e3, algorithm="efficient", backend="ekf")`.
    ///
    /// `f` is a Python callable, or a traced one (a `Tape` of `f(x, u, p, t)`, which runs in
    /// Rust with exact Jacobians). The cost is quadratic tracking,
    /// `Σ_k ‖z_k − H [x_k; u_k]‖²_W` (`selection` H, `weight` W, `reference` z constant or one
    /// row per step), or a stage cost in the gradient mode (variance `alpha`), given by
    /// `cost_derivatives(x, u, k, t) -> (gradient, Hessian)` in `[x; u]` or as a traced
    /// `stage_cost` (a `Tape` of `ℓ(x, u, k, t)`; its derivatives by hyper-dual numbers).
    /// `rate_weight` R̃ weighs `u_k − u_{k−1}`. `jacobian_f(x, u, p, t)` returns `(A, B)`;
    /// without it steer takes central differences of a Python `f`.
    #[new]
    #[pyo3(signature = (f, n_states, n_inputs, dt, rate_weight, *, params=None, jacobian_f=None,
        selection=None, weight=None, reference=None, cost_derivatives=None, stage_cost=None,
        alpha=1e3, algorithm="efficient", backend="ekf"))]
    #[expect(
        clippy::too_many_arguments,
        reason = "the problem's parts, as keywords"
    )]
    fn new(
        f: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = crate::conversions::counts::n_states)] n_states: usize,
        #[pyo3(from_py_with = crate::conversions::counts::n_inputs)] n_inputs: usize,
        dt: f64,
        rate_weight: &Bound<'_, PyAny>,
        params: Option<&Bound<'_, PyAny>>,
        jacobian_f: Option<&Bound<'_, PyAny>>,
        selection: Option<&Bound<'_, PyAny>>,
        weight: Option<&Bound<'_, PyAny>>,
        reference: Option<&Bound<'_, PyAny>>,
        cost_derivatives: Option<&Bound<'_, PyAny>>,
        stage_cost: Option<&Bound<'_, PyAny>>,
        alpha: f64,
        algorithm: &str,
        backend: &str,
    ) -> PyResult<Self> {
        control_engine(n_states, n_inputs).map_err(|e| invalid("sizes", e))?;
        let traced_f = f.cast::<Tape>().ok().map(|t| t.get().clone());
        if traced_f.is_none() && !f.is_callable() {
            return Err(invalid(
                "f",
                "must be callable or a traced function (steer.trace)",
            ));
        }
        let eta = n_states + n_inputs;
        let stage = match given(stage_cost) {
            Some(s) => Some(
                s.cast::<Tape>()
                    .map_err(|_| {
                        invalid(
                            "stage_cost",
                            "must be traced (ObservedControl traces a callable stage_cost)",
                        )
                    })?
                    .get()
                    .clone(),
            ),
            None => None,
        };
        let cost = match (given(cost_derivatives), stage, given(weight)) {
            (None, Some(tape), None) => {
                tape.check_signature("stage_cost", "x, u, k, t", eta + 2, 1)?;
                check_alpha(alpha)?;
                Cost::Stage { tape, alpha }
            }
            (Some(c), None, None) => {
                if !c.is_callable() {
                    return Err(invalid("cost_derivatives", "must be callable"));
                }
                check_alpha(alpha)?;
                Cost::Derivatives {
                    f: c.unbind(),
                    alpha,
                }
            }
            (None, None, Some(w)) => {
                let h = match given(selection) {
                    Some(h) => {
                        let (shape, _) = crate::conversions::arrays::values("selection", &h)?;
                        let rows = shape.first().copied().unwrap_or(1);
                        matrix("selection", &h, rows, eta)?
                    }
                    None => DMatrix::identity(eta, eta),
                };
                let rows = h.nrows();
                let w = matrix("weight", &w, rows, rows)?;
                let z = match given(reference) {
                    Some(r) => reference_fn(&r, rows)?,
                    None => {
                        return Err(invalid("reference", "quadratic tracking needs a reference"));
                    }
                };
                Cost::Quadratic(QuadraticTracking::new(h, w, z).map_err(|e| steer_error(&e))?)
            }
            (None, None, None) => {
                return Err(invalid(
                    "cost",
                    "give weight, selection and reference (quadratic tracking), cost_derivatives or stage_cost",
                ));
            }
            _ => {
                return Err(invalid(
                    "cost",
                    "give one of weight (quadratic tracking), cost_derivatives or stage_cost",
                ));
            }
        };
        let algorithm = match algorithm {
            "naive" => Algorithm::Naive,
            "forward_only" => Algorithm::ForwardOnly,
            "efficient" => Algorithm::Efficient,
            other => {
                return Err(invalid(
                    "algorithm",
                    format!("`{other}`: naive, forward_only or efficient"),
                ));
            }
        };
        let backend = match backend {
            "ekf" => Backend::Ekf,
            "ukf" => Backend::unscented(),
            other => return Err(invalid("backend", format!("`{other}`: ekf or ukf"))),
        };
        let params = match given(params) {
            Some(p) => crate::conversions::arrays::values("params", &p)?.1,
            None => Vec::new(),
        };
        if params.iter().any(|v| !v.is_finite()) {
            return Err(invalid("params", "not finite"));
        }
        let dynamics = match traced_f {
            Some(tape) => {
                if given(jacobian_f).is_some() {
                    return Err(invalid(
                        "jacobian_f",
                        "a traced f has exact Jacobians: leave jacobian_f out",
                    ));
                }
                tape.check_signature("f", "x, u, p, t", eta + params.len() + 1, n_states)?;
                Dynamics::Traced { tape, params }
            }
            None => Dynamics::Python {
                f: f.clone().unbind(),
                jacobian: given(jacobian_f).map(Bound::unbind),
                params,
            },
        };
        Ok(Self {
            dynamics: Arc::new(dynamics),
            cost: Arc::new(cost),
            rate_weight: matrix("rate_weight", rate_weight, n_inputs, n_inputs)?,
            solver: Solver {
                dt,
                algorithm,
                backend,
            },
            nx: n_states,
            nu: n_inputs,
        })
    }

    /// Solves the horizon of `horizon` steps from `x0` with the last applied control `u_last`
    /// at time `t0`: a dict with the first control `u`, `steps`, `outcome`, `rho`, `tau`,
    /// `control_variance` and the planned controls `plan` (steps + 1, n_inputs).
    #[pyo3(signature = (x0, u_last, horizon=100, t0=0.0))]
    fn solve(
        &self,
        py: Python<'_>,
        x0: &Bound<'_, PyAny>,
        u_last: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = crate::conversions::counts::horizon)] horizon: usize,
        t0: f64,
    ) -> PyResult<Py<PyAny>> {
        let start = Start {
            x0: crate::conversions::arrays::vector("x0", x0, self.nx)?
                .iter()
                .copied()
                .collect(),
            u_last: crate::conversions::arrays::vector("u_last", u_last, self.nu)?
                .iter()
                .copied()
                .collect(),
            t0,
            horizon: HorizonSettings::fixed(horizon),
        };
        let engine = control_engine(self.nx, self.nu).map_err(|e| invalid("sizes", e))?;
        let s = engine
            .solve(
                &self.dynamics,
                &self.cost,
                &self.rate_weight,
                self.solver,
                &start,
            )
            .map_err(|e| steer_error(&e))?;
        let dict = pyo3::types::PyDict::new(py);
        let nu = self.nu;
        let plan_rows = s.plan.len() / nu.max(1);
        dict.set_item("u", array(py, s.u, &[nu])?)?;
        dict.set_item("steps", s.steps)?;
        dict.set_item(
            "outcome",
            crate::conversions::json::serialize(py, &s.outcome)?,
        )?;
        dict.set_item("rho", s.rho)?;
        dict.set_item("tau", s.tau)?;
        dict.set_item("control_variance", s.control_variance)?;
        dict.set_item("plan", array(py, s.plan, &[plan_rows, nu])?)?;
        Ok(dict.into_any().unbind())
    }
}
