//! `steer.CatheterModel`: the bundled magnetic catheter as an estimation model. Its state is the
//! disturbance `d` (a random walk: a tip offset, a field bias or a tip force), its inputs the
//! free length and the field, and its sensor the tip position of the quasi-static rod
//! (`steer_plants::catheter::CatheterTip`, a rod solve per reading, differentiated by the
//! implicit-function theorem), on the core's EKF, UKF, smoothers and EM of Q, R, m0, P0.

use nalgebra::{DMatrix, DVector, Matrix3, SVector};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use steer_apps::catheter::{CatheterShapeSettings, catheter_disturbance_walk};
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{InputSchedule, Outcome, Signal};
use steer_observers::{
    EmSettings, EstimationError, EstimationProblem, ObservationModel, ProcessNoise, SensorModel,
    StateSpaceModel, identify,
};
use steer_plants::catheter::{CatheterTip, Disturbance};

use crate::conversions::arrays::{
    array, matrix, matrix_out, observed_rows, rows, vector, vector_out,
};
use crate::errors::{invalid, steer_error};
use crate::linear::gaussian::{default_em_vars, em_variables};

type CatheterStateSpace = StateSpaceModel<steer_framework::RandomWalk<3, 4>, 3, 4, 0>;

/// The catheter's disturbance observed through its tip.
#[pyclass(module = "steer._native", name = "CatheterModel")]
#[derive(Debug)]
pub(crate) struct CatheterModel {
    params: steer_plants::catheter::CatheterParams,
    disturbance: Disturbance,
    q: Matrix3<f64>,
    r: Matrix3<f64>,
    m0: DVector<f64>,
    p0: DMatrix<f64>,
    dt: f64,
    em_log_likelihoods: Vec<f64>,
    em_outcome: Option<Outcome>,
}

fn m3(name: &str, v: &Bound<'_, PyAny>) -> PyResult<Matrix3<f64>> {
    let m = matrix(name, v, 3, 3)?;
    Ok(Matrix3::from_iterator(m.iter().copied()))
}

/// The data of one call: the inputs at every step and the tip readings (NaN rows missing).
struct Data {
    schedule: InputSchedule<4>,
    log: MeasurementLog,
    steps: usize,
}

impl CatheterModel {
    fn model(&self) -> Result<CatheterStateSpace, EstimationError> {
        StateSpaceModel::new(
            catheter_disturbance_walk(),
            SVector::<f64, 0>::zeros(),
            ProcessNoise::PerSecond(self.q),
        )?
        .with_sensor(
            SensorModel::<_, 3>::new("camera", CatheterTip::new(self.params, self.disturbance)),
            DMatrix::from_iterator(3, 3, self.r.iter().copied()),
        )
    }

    fn data(&self, y: &Bound<'_, PyAny>, u: &Bound<'_, PyAny>) -> PyResult<Data> {
        let ys = observed_rows("y", y, 3)?;
        let us = inputs(u, ys.len())?;
        let mut schedule = InputSchedule::new();
        let outputs = [Signal::new("tip", "m"); 3];
        let mut log = MeasurementLog::new(vec![SensorChannel::new("camera", &outputs)])
            .map_err(|e| steer_error(&e))?;
        let fail = |e: &dyn std::error::Error| steer_error(e);
        for (k, (y, u)) in ys.iter().zip(&us).enumerate() {
            let t = k as f64 * self.dt;
            schedule.push(t, SVector::from(*u)).map_err(|e| fail(&e))?;
            if let Some(y) = y {
                log.push(t, 0, y.iter().copied().collect())
                    .map_err(|e| fail(&e))?;
            }
        }
        Ok(Data {
            schedule,
            log,
            steps: ys.len(),
        })
    }

    /// The filter's or smoother's means `(T, 3)` and covariances `(T, 3, 3)` as numpy arrays.
    fn moments_out<'py>(
        &self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: &str,
        smooth: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let method = crate::nonlinear::model::method(method, 1.0, 2.0, 0.0)?;
        let (m, t) = self.pass(py, y, u, method, smooth)?;
        PyTuple::new(
            py,
            [array(py, m.means, &[t, 3])?, array(py, m.covs, &[t, 3, 3])?],
        )
    }

    fn prior(&self) -> Result<steer_framework::Gaussian<3>, EstimationError> {
        crate::estimation::prior::<3>(&self.m0, &self.p0)
    }

    fn pass<'py>(
        &self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: crate::estimation::Method,
        smooth: bool,
    ) -> PyResult<(crate::estimation::Moments, usize)> {
        let data = self.data(y, u)?;
        let model = self.model().map_err(|e| steer_error(&e))?;
        let prior = self.prior().map_err(|e| steer_error(&e))?;
        let m = py
            .detach(|| {
                crate::estimation::moments(
                    &model,
                    &prior,
                    (&data.schedule, &data.log),
                    method,
                    smooth,
                    data.steps,
                )
            })
            .map_err(|e| steer_error(&e))?;
        Ok((m, data.steps))
    }
}

/// T rows of `[L (m), B_x, B_y, B_z (T)]`: the sensor reads the input of its own step.
fn inputs(u: &Bound<'_, PyAny>, steps: usize) -> PyResult<Vec<[f64; 4]>> {
    let us = rows("u", u, 4, steps)?;
    if us.len() != steps {
        return Err(invalid(
            "u",
            format!("{} rows for {steps} readings (one per step)", us.len()),
        ));
    }
    us.iter()
        .enumerate()
        .map(|(k, row)| match row.as_slice() {
            [l, bx, by, bz] if row.iter().all(|v| v.is_finite()) => Ok([*l, *bx, *by, *bz]),
            _ => Err(invalid("u", format!("row {k} is not finite"))),
        })
        .collect()
}

#[pymethods]
impl CatheterModel {
    /// `CatheterModel(Q, R, m0, P0, *, dt, disturbance="tip_offset", ei=None, dipole=None,
    /// magnet_length_mm=0.0, gravity=True, model="kirchhoff", base_dir=(1, 0, 0), steps=50)`:
    /// `Q` per second on the disturbance (a random walk), `R` the camera's, m². The rod options
    /// are `catheter.shape`'s; `steps` the RK4 steps along the rod.
    #[new]
    #[pyo3(signature = (Q, R, m0, P0, *, dt, disturbance="tip_offset", ei=None, dipole=None,
        magnet_length_mm=0.0, gravity=true, model="kirchhoff", base_dir=(1.0, 0.0, 0.0), steps=50))]
    #[expect(
        non_snake_case,
        clippy::too_many_arguments,
        reason = "the literature's names; the rod's options, as keywords"
    )]
    fn new(
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        m0: &Bound<'_, PyAny>,
        P0: &Bound<'_, PyAny>,
        dt: f64,
        disturbance: &str,
        ei: Option<f64>,
        dipole: Option<f64>,
        magnet_length_mm: f64,
        gravity: bool,
        model: &str,
        base_dir: (f64, f64, f64),
        #[pyo3(from_py_with = crate::conversions::counts::steps)] steps: usize,
    ) -> PyResult<Self> {
        let disturbance = match disturbance {
            "tip_offset" => Disturbance::TipOffset,
            "field_bias" => Disturbance::FieldBias,
            "tip_force" => Disturbance::TipForce,
            other => {
                return Err(invalid(
                    "disturbance",
                    format!("`{other}`: tip_offset (m), field_bias (T) or tip_force (N)"),
                ));
            }
        };
        let model = crate::catheter::studies::rod_model(model)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid("dt", format!("{dt} s must be finite and > 0")));
        }
        if !(1..=100_000).contains(&steps) {
            return Err(invalid("steps", format!("{steps}: 1 to 100000 RK4 steps")));
        }
        let options = CatheterShapeSettings {
            ei,
            dipole,
            magnet_length_mm,
            gravity,
            model,
            base_dir: [base_dir.0, base_dir.1, base_dir.2],
            ..CatheterShapeSettings::default()
        };
        let (mut params, _) = options.params_and_input().map_err(|e| steer_error(&e))?;
        params.steps = steps;
        Ok(Self {
            params,
            disturbance,
            q: m3("Q", Q)?,
            r: m3("R", R)?,
            m0: vector("m0", m0, 3)?,
            p0: matrix("P0", P0, 3, 3)?,
            dt,
            em_log_likelihoods: Vec::new(),
            em_outcome: None,
        })
    }

    /// Filtered means (T, 3) and covariances (T, 3, 3) of the disturbance, by the EKF or the UKF.
    #[pyo3(signature = (y, u, *, method="ekf"))]
    fn filter<'py>(
        &self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: &str,
    ) -> PyResult<Bound<'py, PyTuple>> {
        self.moments_out(py, y, u, method, false)
    }

    /// Smoothed means and covariances (extended or unscented RTS).
    #[pyo3(signature = (y, u, *, method="ekf"))]
    fn smooth<'py>(
        &self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        method: &str,
    ) -> PyResult<Bound<'py, PyTuple>> {
        self.moments_out(py, y, u, method, true)
    }

    /// The log-likelihood of the readings under the EKF's innovations.
    fn loglikelihood(
        &self,
        py: Python<'_>,
        y: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
    ) -> PyResult<f64> {
        Ok(self
            .pass(py, y, u, crate::estimation::Method::Ekf, false)?
            .0
            .log_likelihood)
    }

    /// `n_iter` EM iterations (one smoothing pass each, as pykalman's) of `em_vars` (Q, R, m0,
    /// P0 or pykalman's names; default all four); updates the model and returns it.
    #[pyo3(signature = (y, u, n_iter=10, em_vars=None))]
    fn em<'py>(
        slf: Bound<'py, Self>,
        y: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        #[pyo3(from_py_with = crate::conversions::counts::n_iter)] n_iter: usize,
        em_vars: Option<Vec<String>>,
    ) -> PyResult<Bound<'py, Self>> {
        let py = slf.py();
        let vars = match em_vars {
            Some(names) => em_variables(&names)?,
            None => default_em_vars(),
        };
        let mut settings = EmSettings::pykalman(n_iter, vars);
        let fit = {
            let this = slf.borrow();
            let data = this.data(y, u)?;
            settings.ekf = crate::estimation::to_last_step(settings.ekf, &data.schedule);
            let model = this.model().map_err(|e| steer_error(&e))?;
            let prior = this.prior().map_err(|e| steer_error(&e))?;
            py.detach(|| {
                let problem =
                    EstimationProblem::new(&model, prior, 0.0, &data.schedule, &data.log)?;
                identify(&problem, &settings)
            })
            .map_err(|e| steer_error(&e))?
        };
        let mut this = slf.borrow_mut();
        this.q = fit.q;
        if let Some((_, r)) = fit.r.first() {
            this.r = Matrix3::from_iterator(r.iter().copied());
        }
        if vars.initial_mean {
            this.m0 = DVector::from_column_slice(fit.initial_state.as_slice());
        }
        if vars.initial_covariance {
            this.p0 = DMatrix::from_column_slice(3, 3, fit.initial_cov.as_slice());
        }
        this.em_log_likelihoods = fit.history.iter().map(|h| h.log_likelihood).collect();
        this.em_outcome = Some(fit.outcome);
        drop(this);
        Ok(slf)
    }

    /// The tip position (m) the model predicts for disturbance `d` under each row of `u`:
    /// `(T, 3)`.
    fn measure<'py>(
        &self,
        py: Python<'py>,
        d: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let d = vector("d", d, 3)?;
        let d = SVector::<f64, 3>::from_column_slice(d.as_slice());
        let (shape, _) = crate::conversions::arrays::values("u", u)?;
        let steps = shape.first().copied().unwrap_or(1);
        let us = inputs(u, steps)?;
        let tip =
            SensorModel::<_, 3>::new("camera", CatheterTip::new(self.params, self.disturbance));
        let mut out = Vec::with_capacity(3 * us.len());
        for (k, u) in us.iter().enumerate() {
            let y = ObservationModel::<3, 4, 0>::observe(
                &tip,
                &d,
                &SVector::from(*u),
                &SVector::zeros(),
                0.0,
            )
            .map_err(|e| invalid(&format!("u row {k}"), e))?;
            out.extend(y.iter().copied());
        }
        array(py, out, &[us.len(), 3])
    }

    /// `Q` (per second).
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &DMatrix::from_iterator(3, 3, self.q.iter().copied()))
    }
    /// `R`.
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &DMatrix::from_iterator(3, 3, self.r.iter().copied()))
    }
    /// `m0`.
    #[getter]
    fn m0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector_out(py, &self.m0)
    }
    /// `P0`.
    #[getter(P0)]
    fn p0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.p0)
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
