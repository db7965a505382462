//! `LinearGaussian`: pykalman's `KalmanFilter` on the steer core (filter, smooth with lag-one
//! covariances, log-likelihood, EM, sample), with its conventions: `y₀` updates the prior, a row
//! with a NaN (or a masked value, handled in the Python layer) is a missing observation.

use nalgebra::{DMatrix, DVector};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use steer_observers::EmVariables;

use crate::conversions::arrays::{
    array, matrix, matrix_out, observed_rows, rows, square, vector, vector_out,
};
use crate::errors::{invalid, steer_error};
use crate::linear::sizes::{LinearProblem, engine};

/// The most values (states and observations) `sample` draws in one call.
const MAX_SAMPLED_VALUES: usize = 100_000_000;

/// A constant offset, or one per time step.
#[derive(Debug, Clone)]
enum Offset {
    Constant(DVector<f64>),
    PerStep(Vec<DVector<f64>>),
}

impl Offset {
    fn read(name: &str, obj: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<Self> {
        let Some(obj) = obj.filter(|o| !o.is_none()) else {
            return Ok(Self::Constant(DVector::zeros(n)));
        };
        let (shape, _) = crate::conversions::arrays::values(name, obj)?;
        if shape.len() == 2 {
            let per_step = rows(name, obj, n, 1)?;
            if let Some((k, _)) = per_step
                .iter()
                .enumerate()
                .find(|(_, r)| r.iter().any(|v| !v.is_finite()))
            {
                return Err(invalid(name, format!("row {k} is not finite")));
            }
            Ok(Self::PerStep(
                per_step.into_iter().map(DVector::from_vec).collect(),
            ))
        } else {
            Ok(Self::Constant(vector(name, obj, n)?))
        }
    }

    /// The offset at step `k` (pykalman: the last row holds after the end).
    fn at(&self, k: usize, name: &str, needed: usize) -> PyResult<DVector<f64>> {
        match self {
            Self::Constant(v) => Ok(v.clone()),
            Self::PerStep(rows) if rows.len() >= needed => Ok(rows[k].clone()),
            Self::PerStep(rows) => Err(invalid(
                name,
                format!("{} rows for {needed} steps", rows.len()),
            )),
        }
    }

    fn to_python<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self {
            Self::Constant(v) => vector_out(py, v),
            Self::PerStep(rows) => {
                let n = rows.first().map_or(0, DVector::len);
                array(
                    py,
                    rows.iter().flat_map(|r| r.iter().copied()).collect(),
                    &[rows.len(), n],
                )
            }
        }
    }
}

/// A linear-Gaussian state-space model, `x_{k+1} = A x_k + B u_k + b_k + w_k`,
/// `y_k = H x_k + d_k + v_k`, `w ~ N(0, Q)`, `v ~ N(0, R)`, `x_0 ~ N(m0, P0)` before `y_0`.
#[pyclass(module = "steer._native", subclass, name = "LinearGaussian")]
#[derive(Debug, Clone)]
pub(crate) struct LinearGaussian {
    a: DMatrix<f64>,
    h: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    m0: DVector<f64>,
    p0: DMatrix<f64>,
    b: Option<DMatrix<f64>>,
    transition_offset: Offset,
    observation_offset: Offset,
    em_vars: EmVariables,
    em_log_likelihoods: Vec<f64>,
    em_outcome: Option<steer_framework::Outcome>,
}

/// pykalman's names of the quantities EM estimates here, and the short ones.
pub(crate) fn em_variables(names: &[String]) -> PyResult<EmVariables> {
    let mut vars = EmVariables::none();
    for name in names {
        match name.as_str() {
            "transition_covariance" | "Q" => vars.process_noise = true,
            "observation_covariance" | "R" => vars.measurement_noise = true,
            "initial_state_mean" | "m0" => vars.initial_mean = true,
            "initial_state_covariance" | "P0" => vars.initial_covariance = true,
            "all" => {
                return Err(invalid(
                    "em_vars",
                    "pykalman's `all` also estimates the transition and observation matrices and \
                     offsets, which steer's EM does not: name what to estimate from \
                     transition_covariance, observation_covariance, initial_state_mean and \
                     initial_state_covariance",
                ));
            }
            "transition_matrices"
            | "observation_matrices"
            | "transition_offsets"
            | "observation_offsets" => {
                return Err(invalid(
                    "em_vars",
                    format!(
                        "`{name}` is not estimated by steer's EM (it estimates transition_covariance, \
                         observation_covariance, initial_state_mean and initial_state_covariance)"
                    ),
                ));
            }
            other => {
                return Err(invalid(
                    "em_vars",
                    format!(
                        "unknown `{other}` (transition_covariance, observation_covariance, \
                         initial_state_mean, initial_state_covariance, or Q, R, m0, P0)"
                    ),
                ));
            }
        }
    }
    Ok(vars)
}

pub(crate) fn default_em_vars() -> EmVariables {
    EmVariables::pykalman()
}

impl LinearGaussian {
    fn nx(&self) -> usize {
        self.a.nrows()
    }
    fn ny(&self) -> usize {
        self.h.nrows()
    }

    /// The model and data as the engine takes them: observations less `d_k` (a row with a NaN
    /// is missing), the drive `B u_k + b_k`.
    fn problem(
        &self,
        observations: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<LinearProblem> {
        let ys = observed_rows("observations", observations, self.ny())?;
        let steps = ys.len();
        let mut obs = Vec::with_capacity(steps);
        for (k, y) in ys.into_iter().enumerate() {
            obs.push(match y {
                Some(y) => Some(
                    y - self
                        .observation_offset
                        .at(k, "observation_offsets", steps)?,
                ),
                None => None,
            });
        }
        let drive = self.drive(steps, u)?;
        Ok(LinearProblem {
            a: self.a.clone(),
            h: self.h.clone(),
            q: self.q.clone(),
            r: self.r.clone(),
            m0: self.m0.clone(),
            p0: self.p0.clone(),
            drive,
            observations: obs,
        })
    }

    /// `B u_k + b_k` for the steps `k = 0 … T−2`, and zero at the last.
    fn drive(&self, steps: usize, u: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<DVector<f64>>> {
        let transitions = steps.saturating_sub(1);
        let controls = match (&self.b, u.filter(|u| !u.is_none())) {
            (Some(b), Some(u)) => Some((b, rows("u", u, b.ncols(), transitions)?)),
            (None, None) => None,
            (Some(_), None) => {
                return Err(invalid("u", "the model has a control matrix B: pass u"));
            }
            (None, Some(_)) => {
                return Err(invalid("u", "given, but the model has no control matrix B"));
            }
        };
        let mut drive = Vec::with_capacity(steps);
        for k in 0..transitions {
            let mut v = self
                .transition_offset
                .at(k, "transition_offsets", transitions)?;
            if let Some((b, us)) = &controls {
                let uk = DVector::from_row_slice(&us[k]);
                if uk.iter().any(|x| !x.is_finite()) {
                    return Err(invalid("u", format!("row {k} is not finite")));
                }
                v += *b * uk;
            }
            drive.push(v);
        }
        drive.push(DVector::zeros(self.nx()));
        Ok(drive)
    }

    fn run<T>(
        &self,
        observations: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
        work: impl FnOnce(
            &dyn crate::linear::sizes::LinearEngine,
            &LinearProblem,
        ) -> Result<T, steer_observers::EstimationError>,
    ) -> PyResult<T> {
        let problem = self.problem(observations, u)?;
        let engine = engine(self.nx(), self.ny()).map_err(|e| invalid("model", e))?;
        let py_free = work(engine.as_ref(), &problem);
        py_free.map_err(|e| steer_error(&e))
    }
}

#[pymethods]
impl LinearGaussian {
    /// `LinearGaussian(A, H, Q, R, m0, P0, B=None, offsets=None)`; `offsets = (b, d)`, each
    /// constant or one row per step.
    #[new]
    #[pyo3(signature = (A, H, Q, R, m0, P0, B=None, offsets=None, em_vars=None))]
    #[expect(
        non_snake_case,
        clippy::too_many_arguments,
        reason = "pykalman's and the literature's names"
    )]
    fn new(
        A: &Bound<'_, PyAny>,
        H: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        m0: &Bound<'_, PyAny>,
        P0: &Bound<'_, PyAny>,
        B: Option<&Bound<'_, PyAny>>,
        offsets: Option<&Bound<'_, PyTuple>>,
        em_vars: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let a = square("A (transition_matrices)", A)?;
        let nx = a.nrows();
        engine(nx, 1).map_err(|e| invalid("A (transition_matrices)", e))?;
        let (h_shape, _) = crate::conversions::arrays::values("H (observation_matrices)", H)?;
        let ny = match h_shape.as_slice() {
            [ny, _] => *ny,
            [_] | [] => 1,
            _ => 0,
        };
        if ny == 0 {
            return Err(invalid(
                "H (observation_matrices)",
                format!("shape {h_shape:?}, expected (n_outputs, {nx})"),
            ));
        }
        let h = matrix("H (observation_matrices)", H, ny, nx)?;
        let q = matrix("Q (transition_covariance)", Q, nx, nx)?;
        let r = matrix("R (observation_covariance)", R, ny, ny)?;
        let m0 = vector("m0 (initial_state_mean)", m0, nx)?;
        let p0 = matrix("P0 (initial_state_covariance)", P0, nx, nx)?;
        let b = match B.filter(|b| !b.is_none()) {
            Some(b) => {
                let (shape, _) = crate::conversions::arrays::values("B", b)?;
                let nu = match shape.as_slice() {
                    [_, nu] => *nu,
                    [_] => 1,
                    _ => 0,
                };
                Some(matrix("B", b, nx, nu)?)
            }
            None => None,
        };
        let (b_off, d_off) = match offsets {
            Some(t) if t.len() == 2 => (Some(t.get_item(0)?), Some(t.get_item(1)?)),
            Some(t) => {
                return Err(invalid(
                    "offsets",
                    format!("a pair (b, d), got {} items", t.len()),
                ));
            }
            None => (None, None),
        };
        let model = Self {
            transition_offset: Offset::read("transition_offsets", b_off.as_ref(), nx)?,
            observation_offset: Offset::read("observation_offsets", d_off.as_ref(), ny)?,
            a,
            h,
            q,
            r,
            m0,
            p0,
            b,
            em_vars: match em_vars {
                Some(names) => em_variables(&names)?,
                None => default_em_vars(),
            },
            em_log_likelihoods: Vec::new(),
            em_outcome: None,
        };
        // the covariances are checked by the core now, not at the first filter
        let probe = LinearProblem {
            a: model.a.clone(),
            h: model.h.clone(),
            q: model.q.clone(),
            r: model.r.clone(),
            m0: model.m0.clone(),
            p0: model.p0.clone(),
            drive: vec![DVector::zeros(nx)],
            observations: vec![None],
        };
        engine(nx, ny)
            .map_err(|e| invalid("model", e))?
            .filter(&probe)
            .map_err(|e| steer_error(&e))?;
        Ok(model)
    }

    /// Filtered means (T, n_states) and covariances (T, n_states, n_states).
    #[pyo3(signature = (X, *, u=None))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn filter<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let m = self.run(X, u, |e, p| py.detach(|| e.filter(p)))?;
        let (t, nx) = (m.means.len() / self.nx(), self.nx());
        PyTuple::new(
            py,
            [
                array(py, m.means, &[t, nx])?,
                array(py, m.covs, &[t, nx, nx])?,
            ],
        )
    }

    /// Smoothed means and covariances; with `lag_one=True` also `Cov(x_k, x_{k−1} | all)`
    /// (zero at k = 0), pykalman's pairwise covariances.
    #[pyo3(signature = (X, *, u=None, lag_one=false))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn smooth<'py>(
        &self,
        py: Python<'py>,
        X: &Bound<'py, PyAny>,
        u: Option<&Bound<'py, PyAny>>,
        lag_one: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let m = self.run(X, u, |e, p| py.detach(|| e.smooth(p)))?;
        let (t, nx) = (m.means.len() / self.nx(), self.nx());
        let mut out = vec![
            array(py, m.means, &[t, nx])?,
            array(py, m.covs, &[t, nx, nx])?,
        ];
        if lag_one {
            out.push(array(py, m.lag_one, &[t, nx, nx])?);
        }
        PyTuple::new(py, out)
    }

    /// The log-likelihood of the observations, `Σ log N(y_k; H x̂(k|k−1) + d_k, S_k)`.
    #[pyo3(signature = (X, *, u=None))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn loglikelihood(
        &self,
        py: Python<'_>,
        X: &Bound<'_, PyAny>,
        u: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<f64> {
        let m = self.run(X, u, |e, p| py.detach(|| e.filter(p)))?;
        Ok(m.log_likelihood)
    }

    /// `n_iter` EM iterations (pykalman's: one smoothing pass each) on the quantities of
    /// `em_vars` (default: the constructor's, or all four); updates the model in place and
    /// returns it. `y` is ignored, as in pykalman. `n_iter = 0` leaves the model as it is, as
    /// pykalman's does (the observations are still checked).
    #[pyo3(signature = (X, y=None, n_iter=10, em_vars=None, *, u=None))]
    #[expect(non_snake_case, reason = "pykalman's name")]
    fn em<'py>(
        slf: Bound<'py, Self>,
        X: &Bound<'py, PyAny>,
        y: Option<&Bound<'py, PyAny>>,
        #[pyo3(from_py_with = crate::conversions::counts::n_iter)] n_iter: usize,
        em_vars: Option<Vec<String>>,
        u: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, Self>> {
        let _ = y;
        let py = slf.py();
        let vars = match em_vars {
            Some(names) => em_variables(&names)?,
            None => slf.borrow().em_vars,
        };
        if n_iter == 0 {
            slf.borrow().problem(X, u)?;
            let mut this = slf.borrow_mut();
            this.em_log_likelihoods = Vec::new();
            this.em_outcome = Some(steer_framework::Outcome::IterationLimit);
            drop(this);
            return Ok(slf);
        }
        let fit = {
            let this = slf.borrow();
            let problem = this.problem(X, u)?;
            let engine = engine(this.nx(), this.ny()).map_err(|e| invalid("model", e))?;
            py.detach(|| engine.em(problem, vars, n_iter))
                .map_err(|e| steer_error(&e))?
        };
        {
            let mut this = slf.borrow_mut();
            this.q = fit.q;
            this.r = fit.r;
            this.m0 = fit.m0;
            this.p0 = fit.p0;
            this.em_log_likelihoods = fit.log_likelihoods;
            this.em_outcome = Some(fit.outcome);
        }
        Ok(slf)
    }

    /// Draws `n_timesteps` states and observations (`random_state`: an int seed, or None for
    /// fresh entropy).
    #[pyo3(signature = (n_timesteps, initial_state=None, random_state=None, *, u=None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = crate::conversions::counts::n_timesteps)] n_timesteps: usize,
        initial_state: Option<&Bound<'py, PyAny>>,
        #[pyo3(from_py_with = crate::conversions::counts::random_state)] random_state: Option<u64>,
        u: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        if n_timesteps == 0 {
            return Err(invalid("n_timesteps", "must be at least 1"));
        }
        let (nx, ny) = (self.nx(), self.ny());
        // the states and observations drawn are held in memory: 10⁸ values is 800 MB
        if n_timesteps.saturating_mul(nx + ny) > MAX_SAMPLED_VALUES {
            return Err(invalid(
                "n_timesteps",
                format!(
                    "{n_timesteps} steps of {nx} states and {ny} outputs are over the {MAX_SAMPLED_VALUES} values sample() may draw"
                ),
            ));
        }
        let sqrt = |m: &DMatrix<f64>, what: &'static str| {
            steer_observers::inference::psd_square_root(m, what).map_err(|e| steer_error(&e))
        };
        let (l0, lq, lr) = (
            sqrt(&self.p0, "initial state covariance P0")?,
            sqrt(&self.q, "transition covariance Q")?,
            sqrt(&self.r, "observation covariance R")?,
        );
        let drive = self.drive(n_timesteps, u)?;
        let mut rng = match random_state {
            Some(seed) => StdRng::seed_from_u64(seed),
            None => rand::make_rng(),
        };
        let mut normal = |n: usize| DVector::from_fn(n, |_, _| StandardNormal.sample(&mut rng));
        let mut x = match initial_state.filter(|s| !s.is_none()) {
            Some(s) => vector("initial_state", s, nx)?,
            None => &self.m0 + &l0 * normal(nx),
        };
        let (mut xs, mut ys) = (
            Vec::with_capacity(n_timesteps * nx),
            Vec::with_capacity(n_timesteps * ny),
        );
        for (k, drive_k) in drive.iter().enumerate() {
            let d = self
                .observation_offset
                .at(k, "observation_offsets", n_timesteps)?;
            let y = &self.h * &x + d + &lr * normal(ny);
            xs.extend(x.iter().copied());
            ys.extend(y.iter().copied());
            x = &self.a * &x + drive_k + &lq * normal(nx);
        }
        PyTuple::new(
            py,
            [
                array(py, xs, &[n_timesteps, nx])?,
                array(py, ys, &[n_timesteps, ny])?,
            ],
        )
    }

    /// `A`.
    #[getter]
    fn transition_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.a)
    }
    /// `H`.
    #[getter]
    fn observation_matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.h)
    }
    /// `Q`.
    #[getter]
    fn transition_covariance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.q)
    }
    /// `R`.
    #[getter]
    fn observation_covariance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.r)
    }
    /// `m0`.
    #[getter]
    fn initial_state_mean<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector_out(py, &self.m0)
    }
    /// `P0`.
    #[getter]
    fn initial_state_covariance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.p0)
    }
    /// `B` (None without control input).
    #[getter]
    fn control_matrix<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.b.as_ref().map(|b| matrix_out(py, b)).transpose()
    }
    /// `b` (constant, or one row per step).
    #[getter]
    fn transition_offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.transition_offset.to_python(py)
    }
    /// `d` (constant, or one row per step).
    #[getter]
    fn observation_offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.observation_offset.to_python(py)
    }
    /// Sets `Q`.
    #[setter]
    fn set_transition_covariance(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.q = matrix("Q (transition_covariance)", value, self.nx(), self.nx())?;
        Ok(())
    }
    /// Sets `R`.
    #[setter]
    fn set_observation_covariance(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.r = matrix("R (observation_covariance)", value, self.ny(), self.ny())?;
        Ok(())
    }
    /// Sets `m0`.
    #[setter]
    fn set_initial_state_mean(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.m0 = vector("m0 (initial_state_mean)", value, self.nx())?;
        Ok(())
    }
    /// Sets `P0`.
    #[setter]
    fn set_initial_state_covariance(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.p0 = matrix("P0 (initial_state_covariance)", value, self.nx(), self.nx())?;
        Ok(())
    }
    /// The log-likelihood of each iteration of the last `em` (its E-step's model).
    #[getter]
    fn em_loglikelihoods(&self) -> Vec<f64> {
        self.em_log_likelihoods.clone()
    }
    /// How the last `em` ended (`{"status": ...}`, as in the CLI's JSON), or None.
    #[getter]
    fn em_outcome(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        match &self.em_outcome {
            Some(o) => crate::conversions::json::serialize(py, o),
            None => Ok(py.None()),
        }
    }
    /// `(n_states, n_outputs)`.
    #[getter]
    fn dims(&self) -> (usize, usize) {
        (self.nx(), self.ny())
    }

    fn __repr__(&self) -> String {
        format!(
            "LinearGaussian(n_states={}, n_outputs={}, control={})",
            self.nx(),
            self.ny(),
            self.b.as_ref().map_or(0, DMatrix::ncols)
        )
    }
}
