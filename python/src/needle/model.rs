//! `steer.NeedleModel`: a bundled needle plant and its sensors, by name, on the core's EKF,
//! UKF, RTS smoothers and EM (κ included). The model is the crate's own Rust code: no Python
//! runs inside a step.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use steer_framework::Outcome;
use steer_observers::{EmSettings, EmVariables, Structure};

use crate::conversions::arrays::{
    array, matrix, matrix_out, observed_rows, rows, square, vector, vector_out,
};
use crate::errors::{invalid, steer_error};
use crate::needle::plants::{
    NeedleFit, NeedleProblem, PlantKind, SensorKind, SensorSpec, em, measure, run, simulate,
};

/// A bundled needle plant, `x[k+1] = RK4 step of the plant over dt`, observed by named sensors.
#[pyclass(module = "steer._native", subclass, name = "NeedleModel")]
#[derive(Debug)]
pub(crate) struct NeedleModel {
    problem: NeedleProblem,
    em_log_likelihoods: Vec<f64>,
    em_kappa: Vec<f64>,
    em_outcome: Option<Outcome>,
}

fn structure(what: &str, name: &str) -> PyResult<Structure> {
    match name {
        "full" => Ok(Structure::Full),
        "diagonal" => Ok(Structure::Diagonal),
        "scalar" => Ok(Structure::Scalar),
        "fixed" => Ok(Structure::Fixed),
        other => Err(invalid(
            what,
            format!("`{other}`: full, diagonal, scalar or fixed"),
        )),
    }
}

/// EM's variables: `Q`, `R`, `m0`, `P0` (or pykalman's names) and `kappa`.
fn variables(names: &[String]) -> PyResult<EmVariables> {
    let parameter = |n: &String| n == "kappa" || n == "params";
    let rest: Vec<String> = names.iter().filter(|n| !parameter(n)).cloned().collect();
    let mut vars = crate::linear::gaussian::em_variables(&rest)
        .map_err(|e| invalid("em_vars", format!("{e} (or kappa)")))?;
    vars.parameters = names.iter().any(parameter);
    Ok(vars)
}

impl NeedleModel {
    fn nx(&self) -> usize {
        self.problem.plant.states()
    }

    /// The problem with this call's observations (a dict by sensor name, or an array for a
    /// model with one sensor) and inputs (T − 1 or T rows of `[v, ω]` or `[v, B]`).
    fn with_data(
        &self,
        observations: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
    ) -> PyResult<NeedleProblem> {
        let sensors = &self.problem.sensors;
        let mut given: Vec<(usize, Bound<'_, PyAny>)> = Vec::new();
        if let Ok(dict) = observations.cast::<PyDict>() {
            for (key, value) in dict.iter() {
                let name: String = key
                    .extract()
                    .map_err(|_| invalid("observations", "keys must be sensor names"))?;
                let j = sensors.iter().position(|s| s.name == name).ok_or_else(|| {
                    let known: Vec<&str> = sensors.iter().map(|s| s.name.as_str()).collect();
                    invalid(
                        "observations",
                        format!("no sensor `{name}` in the model ({})", known.join(", ")),
                    )
                })?;
                given.push((j, value));
            }
        } else if sensors.len() == 1 {
            given.push((0, observations.clone()));
        } else {
            return Err(invalid(
                "observations",
                "a model with several sensors takes a dict {sensor name: (T, n_outputs) array}",
            ));
        }
        if given.is_empty() {
            return Err(invalid("observations", "no sensor's data given"));
        }
        let mut observations = vec![Vec::new(); sensors.len()];
        let mut steps = None;
        for (j, value) in given {
            let s = &sensors[j];
            let what = format!("observations[{:?}]", s.name);
            let ys = observed_rows(&what, &value, s.kind.outputs(self.nx()))?;
            if steps.is_some_and(|t| t != ys.len()) {
                return Err(invalid(
                    &what,
                    format!(
                        "{} rows where another sensor has {} (one row per step, NaN where missing)",
                        ys.len(),
                        steps.unwrap_or_default()
                    ),
                ));
            }
            steps = Some(ys.len());
            observations[j] = ys;
        }
        let steps = steps.unwrap_or_default();
        for o in &mut observations {
            o.resize(steps, None);
        }
        let mut problem = self.problem.clone();
        problem.inputs = inputs(u, steps)?;
        problem.observations = observations;
        Ok(problem)
    }

    fn pass<'py>(
        &self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: crate::estimation::Method,
        smooth: bool,
        lag_one: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let problem = self.with_data(observations, u)?;
        let m = run(&problem, method, smooth).map_err(|e| steer_error(&e))?;
        let (t, n) = (problem.inputs.len(), self.nx());
        let mut out = vec![array(py, m.means, &[t, n])?, array(py, m.covs, &[t, n, n])?];
        if lag_one {
            out.push(array(py, m.lag_one, &[t, n, n])?);
        }
        PyTuple::new(py, out)
    }

    fn apply(&mut self, fit: NeedleFit) {
        self.problem.q = fit.q;
        for (s, r) in self.problem.sensors.iter_mut().zip(fit.r) {
            s.r = r;
        }
        self.problem.kappa = fit.kappa;
        self.problem.m0 = fit.m0;
        self.problem.p0 = fit.p0;
        self.em_log_likelihoods = fit.log_likelihoods;
        self.em_kappa = fit.kappa_history;
        self.em_outcome = Some(fit.outcome);
    }
}

/// At least `min` rows of 4 finite inputs.
fn input_rows(u: &Bound<'_, PyAny>, min: usize) -> PyResult<Vec<[f64; 4]>> {
    rows("u", u, 4, min)?
        .iter()
        .enumerate()
        .map(|(k, row)| match row.as_slice() {
            [a, b, c, d] if row.iter().all(|v| v.is_finite()) => Ok([*a, *b, *c, *d]),
            _ => Err(invalid("u", format!("row {k} is not finite"))),
        })
        .collect()
}

/// T − 1 or T rows of inputs for T steps, padded to T with the last row (a step's input
/// drives the step after it, so the last one is never used by a filter).
fn inputs(u: &Bound<'_, PyAny>, steps: usize) -> PyResult<Vec<[f64; 4]>> {
    let mut out = input_rows(u, steps.saturating_sub(1))?;
    if out.len() > steps {
        return Err(invalid(
            "u",
            format!("{} rows for {steps} steps (T − 1 or T rows)", out.len()),
        ));
    }
    let last = out.last().copied().unwrap_or_default();
    out.resize(steps, last);
    Ok(out)
}

#[pymethods]
impl NeedleModel {
    /// `NeedleModel(plant, sensors, Q, m0, P0, *, kappa, dt, process_noise="per_second",
    /// normalization_gain=1.0)`: `plant` is `"magnetic"`, `"bicycle"` or `"tip"`; `sensors` a
    /// dict `{name: (kind, R)}` with kind `"position"`, `"position_xy"`, `"field"`,
    /// `"tip_camera"` or `"full_state"`.
    #[new]
    #[pyo3(signature = (plant, sensors, Q, m0, P0, *, kappa, dt, process_noise="per_second",
        normalization_gain=1.0))]
    #[expect(
        non_snake_case,
        clippy::too_many_arguments,
        reason = "the literature's names, as keywords"
    )]
    fn new(
        plant: &str,
        sensors: &Bound<'_, PyDict>,
        Q: &Bound<'_, PyAny>,
        m0: &Bound<'_, PyAny>,
        P0: &Bound<'_, PyAny>,
        kappa: f64,
        dt: f64,
        process_noise: &str,
        normalization_gain: f64,
    ) -> PyResult<Self> {
        let kind = PlantKind::parse(plant).map_err(|e| invalid("plant", e))?;
        let nx = kind.states();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid("dt", format!("{dt} s must be finite and > 0")));
        }
        if !kappa.is_finite() {
            return Err(invalid("kappa", format!("{kappa} is not finite")));
        }
        if !(normalization_gain.is_finite() && normalization_gain >= 0.0) {
            return Err(invalid(
                "normalization_gain",
                format!("{normalization_gain} 1/s must be finite and ≥ 0"),
            ));
        }
        let per_second = match process_noise {
            "per_second" => true,
            "per_step" => false,
            other => {
                return Err(invalid(
                    "process_noise",
                    format!("`{other}`: per_second (Q·dt per step) or per_step"),
                ));
            }
        };
        let mut specs = Vec::new();
        for (key, value) in sensors.iter() {
            let name: String = key
                .extract()
                .map_err(|_| invalid("sensors", "keys must be names (str)"))?;
            let (what, r): (String, Bound<'_, PyAny>) = value.extract().map_err(|_| {
                invalid(
                    "sensors",
                    format!("`{name}`: expected a (kind, R) pair, e.g. (\"position_xy\", R)"),
                )
            })?;
            let sensor_kind = SensorKind::parse(&what, kind)
                .map_err(|e| invalid(&format!("sensors[{name:?}]"), e))?;
            let ny = sensor_kind.outputs(nx);
            let r = matrix(&format!("sensors[{name:?}] R"), &r, ny, ny)?;
            specs.push(SensorSpec {
                name,
                kind: sensor_kind,
                r,
            });
        }
        if specs.is_empty() {
            return Err(invalid("sensors", "at least one sensor"));
        }
        Ok(Self {
            problem: NeedleProblem {
                plant: kind,
                normalization_gain,
                kappa,
                q: matrix("Q", Q, nx, nx)?,
                per_second,
                dt,
                sensors: specs,
                m0: vector("m0", m0, nx)?,
                p0: matrix("P0", P0, nx, nx)?,
                inputs: Vec::new(),
                observations: Vec::new(),
            },
            em_log_likelihoods: Vec::new(),
            em_kappa: Vec::new(),
            em_outcome: None,
        })
    }

    /// Filtered means (T, n) and covariances (T, n, n) by the EKF (`method="ekf"`) or the UKF
    /// (`"ukf"`, scaled sigma points α, β, κ_σ).
    #[pyo3(signature = (observations, u, *, method="ekf", alpha=1.0, beta=2.0, kappa_sigma=0.0))]
    fn filter<'py>(
        &self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: &str,
        alpha: f64,
        beta: f64,
        kappa_sigma: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let method = crate::nonlinear::model::method(method, alpha, beta, kappa_sigma)?;
        self.pass(py, observations, u, method, false, false)
    }

    /// Smoothed means and covariances (extended or unscented RTS); `lag_one=True` adds
    /// `Cov(x_k, x_{k−1} | all)`.
    #[pyo3(signature = (observations, u, *, method="ekf", lag_one=false, alpha=1.0, beta=2.0,
        kappa_sigma=0.0))]
    #[expect(clippy::too_many_arguments, reason = "options")]
    fn smooth<'py>(
        &self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: &str,
        lag_one: bool,
        alpha: f64,
        beta: f64,
        kappa_sigma: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let method = crate::nonlinear::model::method(method, alpha, beta, kappa_sigma)?;
        self.pass(py, observations, u, method, true, lag_one)
    }

    /// The log-likelihood of the observations under the filter's innovations.
    #[pyo3(signature = (observations, u, *, method="ekf"))]
    fn loglikelihood(
        &self,
        observations: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        method: &str,
    ) -> PyResult<f64> {
        let problem = self.with_data(observations, u)?;
        let method = crate::nonlinear::model::method(method, 1.0, 2.0, 0.0)?;
        let m = run(&problem, method, false).map_err(|e| steer_error(&e))?;
        Ok(m.log_likelihood)
    }

    /// EM (the thesis's Algorithm 1) of `em_vars` (default `Q`, `R`, `kappa` and `m0`; also
    /// `P0`), at most `n_iter` iterations, converged when the largest relative change is below
    /// `tolerance`. κ's prior variance is `kappa_variance` (default κ², 100 % uncertain).
    /// Updates the model and returns it.
    #[pyo3(signature = (observations, u, n_iter=100, em_vars=None, *, tolerance=1e-3,
        kappa_variance=None, q_structure="full", r_structure="full"))]
    #[expect(clippy::too_many_arguments, reason = "EM's options")]
    fn em<'py>(
        slf: Bound<'py, Self>,
        observations: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = crate::conversions::counts::n_iter)] n_iter: usize,
        em_vars: Option<Vec<String>>,
        tolerance: f64,
        kappa_variance: Option<f64>,
        q_structure: &str,
        r_structure: &str,
    ) -> PyResult<Bound<'py, Self>> {
        let estimate = match em_vars {
            Some(names) => variables(&names)?,
            None => EmVariables::default(),
        };
        let settings = EmSettings {
            max_iterations: n_iter,
            tolerance,
            q_structure: structure("q_structure", q_structure)?,
            r_structure: structure("r_structure", r_structure)?,
            estimate,
            ..EmSettings::default()
        };
        let fit = {
            let this = slf.borrow();
            let problem = this.with_data(observations, u)?;
            let variance = kappa_variance.unwrap_or(problem.kappa * problem.kappa);
            if !(variance.is_finite() && variance > 0.0) {
                return Err(invalid(
                    "kappa_variance",
                    format!("{variance} must be finite and > 0 (κ = 0 needs kappa_variance=)"),
                ));
            }
            em(&problem, &settings, variance).map_err(|e| steer_error(&e))?
        };
        slf.borrow_mut().apply(fit);
        Ok(slf)
    }

    /// The noiseless trajectory from `x0` under the T rows of `u`: T + 1 states, `(T + 1, n)`.
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        x0: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let x0 = vector("x0", x0, self.nx())?;
        let us = input_rows(u, 1)?;
        let mut problem = self.problem.clone();
        problem.inputs = us;
        let last = problem.inputs.last().copied().unwrap_or_default();
        problem.inputs.push(last);
        let states = simulate(&problem, &x0).map_err(|e| steer_error(&e))?;
        array(py, states, &[problem.inputs.len(), self.nx()])
    }

    /// Each sensor's noiseless output at each row of `states` `(T, n)`: a dict of `(T, n_y)`.
    fn measure<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let xs = rows("states", states, self.nx(), 1)?;
        if let Some(k) = xs.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
            return Err(invalid("states", format!("row {k} is not finite")));
        }
        let flat: Vec<f64> = xs.concat();
        let ys = measure(&self.problem, &flat).map_err(|e| steer_error(&e))?;
        let out = PyDict::new(py);
        for (s, y) in self.problem.sensors.iter().zip(ys) {
            let ny = s.kind.outputs(self.nx());
            out.set_item(&s.name, array(py, y, &[xs.len(), ny])?)?;
        }
        Ok(out)
    }

    /// The plant's name.
    #[getter]
    fn plant(&self) -> &'static str {
        match self.problem.plant {
            PlantKind::Magnetic => "magnetic",
            PlantKind::Bicycle => "bicycle",
            PlantKind::Tip => "tip",
        }
    }
    /// The state names with their units, `"px [m]"`, ….
    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.problem
            .plant
            .signals(self.problem.normalization_gain)
            .0
    }
    /// The input names with their units.
    #[getter]
    fn input_names(&self) -> Vec<String> {
        self.problem
            .plant
            .signals(self.problem.normalization_gain)
            .1
    }
    /// The parameter's name and unit (`"kappa [1/m]"`, …).
    #[getter]
    fn parameter_name(&self) -> String {
        self.problem
            .plant
            .signals(self.problem.normalization_gain)
            .2
    }
    /// The sensors' names, in order.
    #[getter]
    fn sensor_names(&self) -> Vec<String> {
        self.problem
            .sensors
            .iter()
            .map(|s| s.name.clone())
            .collect()
    }
    /// The time step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.problem.dt
    }
    /// The plant's parameter (κ, or 1/ℓ for the bicycle).
    #[getter]
    fn kappa(&self) -> f64 {
        self.problem.kappa
    }
    /// Sets κ.
    #[setter]
    fn set_kappa(&mut self, v: f64) -> PyResult<()> {
        if !v.is_finite() {
            return Err(invalid("kappa", format!("{v} is not finite")));
        }
        self.problem.kappa = v;
        Ok(())
    }
    /// `Q` (per second or per step, as constructed).
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.problem.q)
    }
    /// Sets `Q`.
    #[setter(Q)]
    fn set_q(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.nx();
        self.problem.q = matrix("Q", v, n, n)?;
        Ok(())
    }
    /// Every sensor's `R`, by name.
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        for s in &self.problem.sensors {
            out.set_item(&s.name, matrix_out(py, &s.r)?)?;
        }
        Ok(out)
    }
    /// Sets one sensor's `R`.
    fn set_r(&mut self, sensor: &str, r: &Bound<'_, PyAny>) -> PyResult<()> {
        let nx = self.nx();
        let s = self
            .problem
            .sensors
            .iter_mut()
            .find(|s| s.name == sensor)
            .ok_or_else(|| invalid("sensor", format!("no sensor `{sensor}` in the model")))?;
        let ny = s.kind.outputs(nx);
        let m = square("R", r)?;
        if m.nrows() != ny {
            return Err(invalid(
                "R",
                format!("{0}×{0} for a sensor of {ny} outputs", m.nrows()),
            ));
        }
        s.r = m;
        Ok(())
    }
    /// `m0`.
    #[getter]
    fn m0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector_out(py, &self.problem.m0)
    }
    /// Sets `m0`.
    #[setter]
    fn set_m0(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.problem.m0 = vector("m0", v, self.nx())?;
        Ok(())
    }
    /// `P0`.
    #[getter(P0)]
    fn p0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.problem.p0)
    }
    /// Sets `P0`.
    #[setter(P0)]
    fn set_p0(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.nx();
        self.problem.p0 = matrix("P0", v, n, n)?;
        Ok(())
    }
    /// The log-likelihood of each iteration of the last `em`.
    #[getter]
    fn em_loglikelihoods(&self) -> Vec<f64> {
        self.em_log_likelihoods.clone()
    }
    /// κ after each iteration of the last `em`.
    #[getter]
    fn em_kappa(&self) -> Vec<f64> {
        self.em_kappa.clone()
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
