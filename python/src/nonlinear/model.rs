//! `steer.Model`: a nonlinear model given by Python callables, filtered by the core's EKF or
//! UKF, smoothed by its RTS smoothers, and identified by its EM (Q, R, m0, P0).

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use steer_observers::inference::SigmaRule;

use crate::conversions::arrays::{
    array, matrix, matrix_out, observed_rows, rows, vector, vector_out,
};
use crate::errors::{invalid, steer_error};
use crate::estimation::Method;
use crate::linear::gaussian::{default_em_vars, em_variables};
use crate::nonlinear::callables::{CallableProblem, Functions, TracedPair, callable_engine};
use crate::nonlinear::parameters::parameter_engine;
use crate::nonlinear::tape::Tape;

/// A discrete-time model `x[k+1] = f(x[k], u[k], p, t[k]) + w`, `y[k] = h(x[k], u[k], p, t[k]) + v`.
#[pyclass(module = "steer._native", subclass, name = "Model")]
#[derive(Debug)]
pub(crate) struct Model {
    f: Py<PyAny>,
    h: Py<PyAny>,
    jacobian_f: Option<Py<PyAny>>,
    jacobian_h: Option<Py<PyAny>>,
    /// `f` and `h` as tapes, with the input width they were traced for.
    traced: Option<(TracedPair, usize)>,
    params: Vec<f64>,
    dt: f64,
    nx: usize,
    ny: usize,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    m0: DVector<f64>,
    p0: DMatrix<f64>,
    em_log_likelihoods: Vec<f64>,
    em_params: Vec<Vec<f64>>,
    em_outcome: Option<steer_framework::Outcome>,
}

pub(crate) fn method(name: &str, alpha: f64, beta: f64, kappa: f64) -> PyResult<Method> {
    match name {
        "ekf" => Ok(Method::Ekf),
        "ukf" => Ok(Method::Ukf(
            SigmaRule::unscented(alpha, beta, kappa).map_err(|e| steer_error(&e))?,
        )),
        other => Err(invalid("method", format!("`{other}`: ekf or ukf"))),
    }
}

impl Model {
    fn problem(
        &self,
        py: Python<'_>,
        observations: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<(Arc<Functions>, CallableProblem)> {
        let obs = observed_rows("observations", observations, self.ny)?;
        let inputs = match u.filter(|u| !u.is_none()) {
            Some(u) => {
                let (shape, _) = crate::conversions::arrays::values("u", u)?;
                let width = match shape.as_slice() {
                    [_, w] => *w,
                    _ => 1,
                };
                let us = rows("u", u, width, obs.len().saturating_sub(1))?;
                if let Some(k) = us.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
                    return Err(invalid("u", format!("row {k} is not finite")));
                }
                us.into_iter().map(DVector::from_vec).collect()
            }
            None => Vec::new(),
        };
        if let Some((_, nu)) = &self.traced {
            let given = inputs.first().map_or(0, |u: &DVector<f64>| u.len());
            if given != *nu {
                return Err(invalid(
                    "u",
                    format!("f and h were traced for {nu} inputs (n_inputs), got {given} per step"),
                ));
            }
        }
        let functions = Functions {
            f: self.f.clone_ref(py),
            h: self.h.clone_ref(py),
            jacobian_f: self.jacobian_f.as_ref().map(|j| j.clone_ref(py)),
            jacobian_h: self.jacobian_h.as_ref().map(|j| j.clone_ref(py)),
            traced: self.traced.as_ref().map(|(pair, _)| pair.clone()),
            params: self.params.clone(),
            inputs,
            dt: self.dt,
            ny: self.ny,
        };
        let problem = CallableProblem {
            q: self.q.clone(),
            r: self.r.clone(),
            m0: self.m0.clone(),
            p0: self.p0.clone(),
            observations: obs,
        };
        Ok((Arc::new(functions), problem))
    }
}

#[pymethods]
impl Model {
    /// `Model(f, h, n_states, n_outputs, Q, R, m0, P0, *, params=None, dt=1.0,
    /// jacobian_f=None, jacobian_h=None, n_inputs=0)`: `f(x, u, p, t)` returns the next state,
    /// `h(x, u, p, t)` the predicted measurement, each a 1-D array; the Jacobians, if given,
    /// return `(n_states, n_states)` and `(n_outputs, n_states)` arrays (else central
    /// differences). `f` and `h` may both be traced functions (`steer.trace` with the layout
    /// `x, u, p, t`), whose input width is `n_inputs`.
    #[new]
    #[pyo3(signature = (f, h, n_states, n_outputs, Q, R, m0, P0, *, params=None, dt=1.0,
        jacobian_f=None, jacobian_h=None, n_inputs=0))]
    #[expect(
        non_snake_case,
        clippy::too_many_arguments,
        reason = "the literature's names, as keywords"
    )]
    fn new(
        f: &Bound<'_, PyAny>,
        h: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = crate::conversions::counts::n_states)] n_states: usize,
        #[pyo3(from_py_with = crate::conversions::counts::n_outputs)] n_outputs: usize,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        m0: &Bound<'_, PyAny>,
        P0: &Bound<'_, PyAny>,
        params: Option<&Bound<'_, PyAny>>,
        dt: f64,
        jacobian_f: Option<&Bound<'_, PyAny>>,
        jacobian_h: Option<&Bound<'_, PyAny>>,
        n_inputs: usize,
    ) -> PyResult<Self> {
        callable_engine(n_states).map_err(|e| invalid("n_states", e))?;
        if n_outputs == 0 {
            return Err(invalid("n_outputs", "must be at least 1"));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid("dt", format!("{dt} must be finite and > 0")));
        }
        let tapes = (
            f.cast::<Tape>().ok().map(|t| t.get().clone()),
            h.cast::<Tape>().ok().map(|t| t.get().clone()),
        );
        for (name, g, traced) in [
            ("f", Some(f), tapes.0.is_some()),
            ("h", Some(h), tapes.1.is_some()),
            ("jacobian_f", jacobian_f, false),
            ("jacobian_h", jacobian_h, false),
        ] {
            if !traced && g.is_some_and(|g| !g.is_none() && !g.is_callable()) {
                return Err(invalid(
                    name,
                    "must be callable or a traced function (steer.trace)",
                ));
            }
        }
        let params = match params.filter(|p| !p.is_none()) {
            Some(p) => {
                let (_, data) = crate::conversions::arrays::values("params", p)?;
                if data.iter().any(|v| !v.is_finite()) {
                    return Err(invalid("params", "not finite"));
                }
                data
            }
            None => Vec::new(),
        };
        let traced = match tapes {
            (None, None) if n_inputs == 0 => None,
            (None, None) => {
                return Err(invalid(
                    "n_inputs",
                    "is the input width of traced f and h (trace=True); callables take any u",
                ));
            }
            (Some(tf), Some(th)) => {
                for (name, given) in [("jacobian_f", jacobian_f), ("jacobian_h", jacobian_h)] {
                    if given.is_some_and(|g| !g.is_none()) {
                        return Err(invalid(
                            name,
                            "traced f and h have exact Jacobians: leave it out",
                        ));
                    }
                }
                // the tapes take [x; u; p; t]
                let sizes = [
                    ("x", Some(n_states)),
                    ("u (n_inputs)", Some(n_inputs)),
                    ("p (params)", Some(params.len())),
                    ("t", None),
                ];
                let layout = format!(
                    "x: {n_states}, u: {n_inputs} (n_inputs), p: {} (params), t",
                    params.len()
                );
                let arguments = n_states + n_inputs + params.len() + 1;
                for (what, tape, outputs) in [("f", &tf, n_states), ("h", &th, n_outputs)] {
                    tape.check_signature(what, &layout, arguments, outputs)?;
                    tape.check_layout(what, &sizes)?;
                }
                Some((TracedPair { f: tf, h: th }, n_inputs))
            }
            _ => {
                return Err(invalid(
                    "f, h",
                    "trace both or neither (steer.Model(..., trace=True) traces both)",
                ));
            }
        };
        let optional =
            |g: Option<&Bound<'_, PyAny>>| g.filter(|g| !g.is_none()).map(|g| g.clone().unbind());
        Ok(Self {
            f: f.clone().unbind(),
            h: h.clone().unbind(),
            jacobian_f: optional(jacobian_f),
            jacobian_h: optional(jacobian_h),
            traced,
            params,
            dt,
            nx: n_states,
            ny: n_outputs,
            q: matrix("Q", Q, n_states, n_states)?,
            r: matrix("R", R, n_outputs, n_outputs)?,
            m0: vector("m0", m0, n_states)?,
            p0: matrix("P0", P0, n_states, n_states)?,
            em_log_likelihoods: Vec::new(),
            em_params: Vec::new(),
            em_outcome: None,
        })
    }

    /// Filtered means (T, n) and covariances (T, n, n) by the EKF (`method="ekf"`) or the UKF
    /// (`"ukf"`, scaled sigma points α, β, κ).
    #[pyo3(signature = (X, *, u=None, method="ekf", alpha=1.0, beta=2.0, kappa=0.0))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn filter<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
        method: &str,
        alpha: f64,
        beta: f64,
        kappa: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        self.pass(
            py,
            X,
            u,
            self::method(method, alpha, beta, kappa)?,
            false,
            false,
        )
    }

    /// Smoothed means and covariances (extended or unscented RTS); `lag_one=True` adds
    /// `Cov(x_k, x_{k−1} | all)`.
    #[pyo3(signature = (X, *, u=None, method="ekf", lag_one=false, alpha=1.0, beta=2.0, kappa=0.0))]
    #[expect(
        non_snake_case,
        clippy::too_many_arguments,
        reason = "pykalman's name; options"
    )]
    fn smooth<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
        method: &str,
        lag_one: bool,
        alpha: f64,
        beta: f64,
        kappa: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        self.pass(
            py,
            X,
            u,
            self::method(method, alpha, beta, kappa)?,
            true,
            lag_one,
        )
    }

    /// The log-likelihood of the observations under the EKF's (or UKF's) innovations.
    #[pyo3(signature = (X, *, u=None, method="ekf"))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn loglikelihood(
        &self,
        py: Python<'_>,
        X: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
        method: &str,
    ) -> PyResult<f64> {
        let (functions, problem) = self.problem(py, X, u)?;
        let engine = callable_engine(self.nx).map_err(|e| invalid("model", e))?;
        let m = engine
            .run(
                &functions,
                &problem,
                self::method(method, 1.0, 2.0, 0.0)?,
                false,
            )
            .map_err(|e| steer_error(&e))?;
        Ok(m.log_likelihood)
    }

    /// `n_iter` EM iterations (extended smoother E-step, one pass each) on `em_vars` (Q, R,
    /// m0, P0 or pykalman's names, and `params`; default Q, R, m0 and P0); updates the model
    /// and returns it. With `params`, the parameters' prior covariance is `params_cov` (default
    /// `diag(p²)`, 100 % uncertain).
    #[pyo3(signature = (X, n_iter=10, em_vars=None, *, u=None, params_cov=None))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn em<'py>(
        slf: Bound<'py, Self>,
        X: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = crate::conversions::counts::n_iter)] n_iter: usize,
        em_vars: Option<Vec<String>>,
        u: Option<&Bound<'py, PyAny>>,
        params_cov: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, Self>> {
        let py = slf.py();
        let names = em_vars.unwrap_or_default();
        let with_params = names.iter().any(|n| n == "params");
        let vars = if names.is_empty() {
            default_em_vars()
        } else {
            let rest: Vec<String> = names.into_iter().filter(|n| n != "params").collect();
            em_variables(&rest).map_err(|e| invalid("em_vars", format!("{e} (or params)")))?
        };
        let (fit, params) = {
            let this = slf.borrow();
            let (functions, problem) = this.problem(py, X, u)?;
            if with_params {
                let np = this.params.len();
                let cov = match params_cov.filter(|c| !c.is_none()) {
                    Some(c) => matrix("params_cov", c, np, np)?,
                    None => {
                        if let Some(i) = this.params.iter().position(|p| *p == 0.0) {
                            return Err(invalid(
                                "params_cov",
                                format!(
                                    "params[{i}] = 0 has no default variance (p²): give params_cov"
                                ),
                            ));
                        }
                        DMatrix::from_diagonal(&DVector::from_iterator(
                            np,
                            this.params.iter().map(|p| p * p),
                        ))
                    }
                };
                let engine = parameter_engine(this.nx, np).map_err(|e| invalid("em_vars", e))?;
                let fit = engine
                    .em(&functions, &problem, vars, n_iter, &cov)
                    .map_err(|e| steer_error(&e))?;
                (fit.fit, Some((fit.params, fit.history)))
            } else {
                let engine = callable_engine(this.nx).map_err(|e| invalid("model", e))?;
                let fit = engine
                    .em(&functions, &problem, vars, n_iter)
                    .map_err(|e| steer_error(&e))?;
                (fit, None)
            }
        };
        {
            let mut this = slf.borrow_mut();
            this.q = fit.q;
            this.r = fit.r;
            this.m0 = fit.m0;
            this.p0 = fit.p0;
            this.em_log_likelihoods = fit.log_likelihoods;
            this.em_outcome = Some(fit.outcome);
            match params {
                Some((p, history)) => {
                    this.params = p;
                    this.em_params = history;
                }
                None => this.em_params.clear(),
            }
        }
        Ok(slf)
    }

    /// The parameters `p` handed to `f` and `h`.
    #[getter]
    fn params(&self) -> Vec<f64> {
        self.params.clone()
    }
    /// Sets `p` (as many as before).
    #[setter]
    fn set_params(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.params = vector("params", v, self.params.len())?
            .iter()
            .copied()
            .collect();
        Ok(())
    }
    /// The parameters after each iteration of the last `em` with `params` (else empty).
    #[getter]
    fn em_params(&self) -> Vec<Vec<f64>> {
        self.em_params.clone()
    }

    /// `Q`.
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.q)
    }
    /// Sets `Q`.
    #[setter(Q)]
    fn set_q(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.q = matrix("Q", v, self.nx, self.nx)?;
        Ok(())
    }
    /// `R`.
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.r)
    }
    /// Sets `R`.
    #[setter(R)]
    fn set_r(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.r = matrix("R", v, self.ny, self.ny)?;
        Ok(())
    }
    /// `m0`.
    #[getter]
    fn m0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector_out(py, &self.m0)
    }
    /// Sets `m0`.
    #[setter]
    fn set_m0(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.m0 = vector("m0", v, self.nx)?;
        Ok(())
    }
    /// `P0`.
    #[getter(P0)]
    fn p0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.p0)
    }
    /// Sets `P0`.
    #[setter(P0)]
    fn set_p0(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.p0 = matrix("P0", v, self.nx, self.nx)?;
        Ok(())
    }
    /// The log-likelihood of each iteration of the last `em`.
    #[getter]
    fn em_loglikelihoods(&self) -> Vec<f64> {
        self.em_log_likelihoods.clone()
    }
    /// How the last `em` ended, or None.
    #[getter]
    fn em_outcome(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        match &self.em_outcome {
            Some(o) => crate::conversions::json::serialize(py, o),
            None => Ok(py.None()),
        }
    }
}

impl Model {
    fn pass<'py>(
        &self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
        method: Method,
        smooth: bool,
        lag_one: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (functions, problem) = self.problem(py, observations, u)?;
        let engine = callable_engine(self.nx).map_err(|e| invalid("model", e))?;
        let m = engine
            .run(&functions, &problem, method, smooth)
            .map_err(|e| steer_error(&e))?;
        let (t, n) = (problem.observations.len(), self.nx);
        let mut out = vec![array(py, m.means, &[t, n])?, array(py, m.covs, &[t, n, n])?];
        if lag_one {
            out.push(array(py, m.lag_one, &[t, n, n])?);
        }
        PyTuple::new(py, out)
    }
}
