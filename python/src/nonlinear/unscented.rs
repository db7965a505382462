//! filterpy's `UnscentedKalmanFilter` (predict/update with the scaled sigma points of Van der
//! Merwe) on the core's sigma points, unscented transform and statistically linearized
//! correction. `fx` and `hx` are Python callables, as in filterpy (each sigma point costs a
//! Python call), or matrices: a linear map then runs without Python in the step.

use nalgebra::{DMatrix, DVector};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use steer_observers::inference::{
    SigmaPoints, SigmaRule, correct, predict_covariance, statistical_factor,
};

use nalgebra::{SMatrix, SVector};
use steer_observers::inference::InferenceError;

use crate::conversions::arrays::{matrix, matrix_out, vector, vector_out};
use crate::errors::{invalid, steer_error};
use crate::nonlinear::tape::{Tape, TapeCall};

/// A model function: a Python callable, a traced one (`steer.trace`, evaluated in Rust), or a
/// matrix (a linear map, evaluated natively).
#[derive(Debug)]
enum Map {
    Python(Py<PyAny>),
    Traced(Tape),
    Linear(DMatrix<f64>),
}

impl Map {
    /// `obj` as `name`: a tape must take `x` (`cols` values) and, for `fx`, `dt`, and return
    /// `rows` values.
    fn read(name: &str, obj: &Bound<'_, PyAny>, rows: usize, cols: usize) -> PyResult<Self> {
        if let Ok(tape) = obj.cast::<Tape>() {
            let tape = tape.get().clone();
            let (arguments, count) = if name == "fx" {
                ("x, dt", cols + 1)
            } else {
                ("x", cols)
            };
            tape.check_signature(name, arguments, count, rows)?;
            return Ok(Self::Traced(tape));
        }
        if obj.is_callable() {
            Ok(Self::Python(obj.clone().unbind()))
        } else {
            Ok(Self::Linear(matrix(name, obj, rows, cols)?))
        }
    }

    /// The map without Python (a matrix or a tape), if it is one.
    fn native(&self) -> Option<NativeMap> {
        match self {
            Self::Python(_) => None,
            Self::Traced(tape) => Some(NativeMap::Traced(tape.clone())),
            Self::Linear(a) => Some(NativeMap::Linear(a.clone())),
        }
    }

    /// The images of `points`: `f(x, *leading, **kwargs)` or `A x`.
    fn images(
        &self,
        py: Python<'_>,
        name: &str,
        points: &[DVector<f64>],
        size: usize,
        leading: Option<f64>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Vec<DVector<f64>>> {
        match self {
            Self::Linear(a) => Ok(points.iter().map(|x| a * x).collect()),
            Self::Traced(tape) => {
                if kwargs.is_some_and(|k| !k.is_empty()) {
                    return Err(invalid(
                        name,
                        "a traced function takes no keyword arguments (trace it with them bound)",
                    ));
                }
                let mut call = TapeCall::new(tape, leading);
                points
                    .iter()
                    .map(|x| {
                        let mut y = DVector::zeros(size);
                        call.run(x.as_slice(), leading.unwrap_or(0.0), y.as_mut_slice())
                            .map_err(|e| invalid(name, e))?;
                        Ok(y)
                    })
                    .collect()
            }
            Self::Python(f) => points
                .iter()
                .map(|x| {
                    let arg = vector_out(py, x)?;
                    let args = match leading {
                        Some(dt) => PyTuple::new(py, [arg, dt.into_pyobject(py)?.into_any()])?,
                        None => PyTuple::new(py, [arg])?,
                    };
                    let y = f.bind(py).call(args, kwargs)?;
                    vector(&format!("{name}'s result"), &y, size)
                })
                .collect(),
        }
    }
}

/// filterpy's `UnscentedKalmanFilter(dim_x, dim_z, dt, hx, fx, points)`.
#[pyclass(module = "steer._native", subclass, name = "UnscentedKalmanFilter")]
#[derive(Debug)]
pub(crate) struct UnscentedKalmanFilter {
    dim_x: usize,
    dim_z: usize,
    dt: f64,
    fx: Map,
    hx: Map,
    rule: SigmaRule,
    x: DVector<f64>,
    p: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    /// The predicted sigma points (the update uses them, as filterpy does).
    predicted: Option<SigmaPoints<nalgebra::Dyn>>,
    y: DVector<f64>,
    k: DMatrix<f64>,
    s: DMatrix<f64>,
    log_likelihood: f64,
}

impl UnscentedKalmanFilter {
    /// `batch_filter` of a model without Python (matrices or traced functions for `fx` and
    /// `hx`) at compile-time sizes, with filterpy's steps (see [`native_batch`]).
    fn batch_native<'py>(
        &mut self,
        py: Python<'py>,
        f: NativeMap,
        h: NativeMap,
        rows: &[Vec<f64>],
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (n, m, t) = (self.dim_x, self.dim_z, rows.len());
        let model = NativeUkf {
            f,
            h,
            dt: self.dt,
            q: self.q.clone(),
            r: self.r.clone(),
            rule: self.rule,
        };
        let (x, p) = (self.x.clone(), self.p.clone());
        let run = |b: Batch| py.detach(|| b(&model, &x, &p, rows));
        macro_rules! sizes {
            ($($n:literal),*) => {
                match (n, m) {
                    $(
                        ($n, 1) => run(native_batch::<$n, 1>),
                        ($n, 2) => run(native_batch::<$n, 2>),
                        ($n, 3) => run(native_batch::<$n, 3>),
                    )*
                    _ => return self.batch_loop(py, rows, vec![self.dt; t]),
                }
            };
        }
        let (means, covs) = sizes!(1, 2, 3, 4, 5, 6)
            .map_err(|(k, e)| invalid(&format!("step {k}"), steer_error(&e)))?;
        if let (Some(x), Some(p)) = (means.get((t - 1) * n..), covs.get((t - 1) * n * n..)) {
            self.x = DVector::from_row_slice(x);
            self.p = DMatrix::from_row_slice(n, n, p);
            self.predicted = None;
        }
        PyTuple::new(
            py,
            [
                crate::conversions::arrays::array(py, means, &[t, n])?,
                crate::conversions::arrays::array(py, covs, &[t, n, n])?,
            ],
        )
    }

    /// `batch_filter` step by step (callables, or sizes without a compiled step).
    fn batch_loop<'py>(
        &mut self,
        py: Python<'py>,
        rows: &[Vec<f64>],
        dts: Vec<f64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (n, t) = (self.dim_x, rows.len());
        let (mut means, mut covs) = (Vec::with_capacity(t * n), Vec::with_capacity(t * n * n));
        for (k, (z, dt)) in rows.iter().zip(dts).enumerate() {
            let fail = |e: PyErr| invalid(&format!("step {k}"), e);
            self.predict(py, Some(dt), None, None).map_err(fail)?;
            if z.iter().all(|v| v.is_finite()) {
                let z = DVector::from_row_slice(z);
                let r = self.r.clone();
                self.update_step(py, &z, r, None, None).map_err(fail)?;
            }
            means.extend(self.x.iter().copied());
            covs.extend(self.p.transpose().iter().copied());
        }
        PyTuple::new(
            py,
            [
                crate::conversions::arrays::array(py, means, &[t, n])?,
                crate::conversions::arrays::array(py, covs, &[t, n, n])?,
            ],
        )
    }

    fn finish_prediction(
        &mut self,
        points: SigmaPoints<nalgebra::Dyn>,
        images: Vec<DVector<f64>>,
    ) -> PyResult<()> {
        let moments = points.transform(&images).map_err(|e| steer_error(&e))?;
        let identity = DMatrix::identity(self.dim_x, self.dim_x);
        let cov =
            predict_covariance(&moments.cov, &identity, &self.q).map_err(|e| steer_error(&e))?;
        self.x = moments.mean.clone();
        self.p = cov;
        self.predicted = Some(SigmaPoints {
            points: images,
            mean_weights: points.mean_weights,
            cov_weights: points.cov_weights,
            mean: moments.mean,
        });
        Ok(())
    }

    /// One update through `hx` (the filter's unless given) with noise `r`.
    fn update_step(
        &mut self,
        py: Python<'_>,
        z: &DVector<f64>,
        r: DMatrix<f64>,
        hx: Option<&Map>,
        hx_args: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let points = match self.predicted.take() {
            Some(p) => p,
            None => SigmaPoints::new(&self.x, &self.p, self.rule).map_err(|e| steer_error(&e))?,
        };
        let map = hx.unwrap_or(&self.hx);
        let images = map.images(py, "hx", &points.points, self.dim_z, None, hx_args)?;
        let factor = statistical_factor(&points, &self.p, &images, z.as_slice(), r)
            .map_err(|e| steer_error(&e))?;
        let c = correct(&mut self.x, &mut self.p, &factor, None).map_err(|e| steer_error(&e))?;
        let l = c.innovation.unpack();
        self.s = &l * l.transpose();
        self.y = factor.residual;
        self.k = c.gain;
        self.log_likelihood = c.log_likelihood;
        Ok(())
    }
}

#[pymethods]
impl UnscentedKalmanFilter {
    /// `points`: filterpy's `MerweScaledSigmaPoints` or steer's (anything with `alpha`,
    /// `beta`, `kappa`); `fx(x, dt)` and `hx(x)`: callables or matrices.
    #[new]
    #[pyo3(signature = (dim_x, dim_z, dt, hx, fx, points))]
    fn new(
        #[pyo3(from_py_with = crate::conversions::counts::dim_x)] dim_x: usize,
        #[pyo3(from_py_with = crate::conversions::counts::dim_z)] dim_z: usize,
        dt: f64,
        hx: &Bound<'_, PyAny>,
        fx: &Bound<'_, PyAny>,
        points: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        if dim_x == 0 || dim_z == 0 {
            return Err(invalid("dim_x, dim_z", "must be at least 1"));
        }
        if !dt.is_finite() {
            return Err(invalid("dt", format!("{dt} is not finite")));
        }
        let get = |name: &str| -> PyResult<f64> {
            points
                .getattr(name)
                .and_then(|v| v.extract::<f64>())
                .map_err(|_| {
                    invalid(
                        "points",
                        format!("needs a number `{name}` (α, β, κ of the scaled sigma points)"),
                    )
                })
        };
        let rule = SigmaRule::unscented(get("alpha")?, get("beta")?, get("kappa")?)
            .map_err(|e| steer_error(&e))?;
        Ok(Self {
            dim_x,
            dim_z,
            dt,
            fx: Map::read("fx", fx, dim_x, dim_x)?,
            hx: Map::read("hx", hx, dim_z, dim_x)?,
            rule,
            x: DVector::zeros(dim_x),
            p: DMatrix::identity(dim_x, dim_x),
            q: DMatrix::identity(dim_x, dim_x),
            r: DMatrix::identity(dim_z, dim_z),
            predicted: None,
            y: DVector::zeros(dim_z),
            k: DMatrix::zeros(dim_x, dim_z),
            s: DMatrix::zeros(dim_z, dim_z),
            log_likelihood: 0.0,
        })
    }

    /// The sigma points of `N(x, P)` through `fx`: `x, P ← UT(f(σ), Wm, Wc) + Q`.
    #[pyo3(signature = (dt=None, fx=None, **fx_args))]
    fn predict(
        &mut self,
        py: Python<'_>,
        dt: Option<f64>,
        fx: Option<&Bound<'_, PyAny>>,
        fx_args: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let dt = dt.unwrap_or(self.dt);
        let points = SigmaPoints::new(&self.x, &self.p, self.rule).map_err(|e| steer_error(&e))?;
        let images = match fx {
            Some(f) => Map::read("fx", f, self.dim_x, self.dim_x)?.images(
                py,
                "fx",
                &points.points,
                self.dim_x,
                Some(dt),
                fx_args,
            )?,
            None => self
                .fx
                .images(py, "fx", &points.points, self.dim_x, Some(dt), fx_args)?,
        };
        self.finish_prediction(points, images)
    }

    /// The update with `z` (`None`: skipped), through the predicted sigma points and `hx`.
    #[pyo3(signature = (z, R=None, hx=None, **hx_args))]
    #[expect(non_snake_case, reason = "filterpy's name")]
    fn update(
        &mut self,
        py: Python<'_>,
        z: Option<&Bound<'_, PyAny>>,
        R: Option<&Bound<'_, PyAny>>,
        hx: Option<&Bound<'_, PyAny>>,
        hx_args: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let Some(z) = z.filter(|z| !z.is_none()) else {
            return Ok(());
        };
        let z = vector("z", z, self.dim_z)?;
        let r = match R.filter(|r| !r.is_none()) {
            Some(r) => scalar_or_matrix("R", r, self.dim_z)?,
            None => self.r.clone(),
        };
        let hx = hx
            .map(|h| Map::read("hx", h, self.dim_z, self.dim_x))
            .transpose()?;
        self.update_step(py, &z, r, hx.as_ref(), hx_args)
    }

    /// filterpy's `batch_filter`: predict and update over the rows of `zs` (a row with a NaN is
    /// skipped, as filterpy skips `None`); the filtered means (T, n) and covariances (T, n, n).
    /// With matrices for `fx` and `hx` the loop runs without Python.
    #[pyo3(signature = (zs, Rs=None, dts=None))]
    #[expect(non_snake_case, reason = "filterpy's name")]
    fn batch_filter<'py>(
        &mut self,
        py: Python<'py>,
        zs: &Bound<'py, PyAny>,
        Rs: Option<&Bound<'py, PyAny>>,
        dts: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        if Rs.is_some_and(|r| !r.is_none()) {
            return Err(invalid("Rs", "per-step R is not supported: set R"));
        }
        let rows = crate::conversions::arrays::rows("zs", zs, self.dim_z, 1)?;
        if let (Some(f), Some(h), true) = (
            self.fx.native(),
            self.hx.native(),
            dts.is_none_or(|d| d.is_none()),
        ) {
            return self.batch_native(py, f, h, &rows);
        }
        let dts = match dts.filter(|d| !d.is_none()) {
            Some(d) => crate::conversions::arrays::rows("dts", d, 1, rows.len())?
                .into_iter()
                .map(|r| r[0])
                .collect(),
            None => vec![self.dt; rows.len()],
        };
        self.batch_loop(py, &rows, dts)
    }

    /// The state mean.
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector_out(py, &self.x)
    }
    /// Sets the state mean.
    #[setter]
    fn set_x(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.x = crate::conversions::arrays::state("x", value, Some(self.dim_x))?;
        self.predicted = None;
        Ok(())
    }
    /// The state covariance.
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.p)
    }
    /// Sets the state covariance.
    #[setter(P)]
    fn set_p(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.p = scalar_or_matrix("P", value, self.dim_x)?;
        self.predicted = None;
        Ok(())
    }
    /// The process noise.
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.q)
    }
    /// Sets the process noise.
    #[setter(Q)]
    fn set_q(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.q = scalar_or_matrix("Q", value, self.dim_x)?;
        Ok(())
    }
    /// The measurement noise.
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.r)
    }
    /// Sets the measurement noise.
    #[setter(R)]
    fn set_r(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.r = scalar_or_matrix("R", value, self.dim_z)?;
        Ok(())
    }
    /// The last update's residual `z − ẑ`.
    #[getter]
    fn y<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vector_out(py, &self.y)
    }
    /// The last update's gain.
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.k)
    }
    /// The last update's innovation covariance.
    #[getter(S)]
    fn s<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix_out(py, &self.s)
    }
    /// The last update's log-likelihood.
    #[getter]
    fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }
    /// The time step `fx` is called with.
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }
}

/// A matrix, or a scalar times the identity (filterpy's `ukf.R = 0.5`).
fn scalar_or_matrix(name: &str, value: &Bound<'_, PyAny>, n: usize) -> PyResult<DMatrix<f64>> {
    let (shape, data) = crate::conversions::arrays::values(name, value)?;
    if shape.is_empty() && n > 1 {
        let v = data.first().copied().unwrap_or(f64::NAN);
        if !v.is_finite() {
            return Err(invalid(name, format!("{v} is not finite")));
        }
        return Ok(DMatrix::identity(n, n) * v);
    }
    matrix(name, value, n, n)
}

/// A model function evaluated without Python.
#[derive(Debug, Clone)]
enum NativeMap {
    /// `A x`.
    Linear(DMatrix<f64>),
    /// A traced `fx(x, dt)` or `hx(x)`.
    Traced(Tape),
}

/// A model for the unscented filter without Python: `x⁺ = f(x, dt) + w`, `z = h(x) + v`.
#[derive(Debug, Clone)]
struct NativeUkf {
    f: NativeMap,
    h: NativeMap,
    dt: f64,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    rule: SigmaRule,
}

/// A [`NativeMap`] at compile-time sizes (`R` outputs of `C` inputs), with the buffers a tape
/// evaluates in (reused from point to point).
enum FixedMap<'a, const R: usize, const C: usize> {
    Linear(SMatrix<f64, R, C>),
    /// A tape called with `dt` after the point for `fx`, with nothing for `hx`.
    Traced(TapeCall<'a>),
}

impl<'a, const R: usize, const C: usize> FixedMap<'a, R, C> {
    fn new(map: &'a NativeMap, dt: Option<f64>) -> Self {
        match map {
            NativeMap::Linear(a) => Self::Linear(SMatrix::from_iterator(a.iter().copied())),
            NativeMap::Traced(tape) => Self::Traced(TapeCall::new(tape, dt)),
        }
    }

    /// The map at each of `points`.
    fn images(
        &mut self,
        points: &[SVector<f64, C>],
        what: &'static str,
    ) -> Result<Vec<SVector<f64, R>>, InferenceError> {
        points.iter().map(|x| self.apply(x, what)).collect()
    }

    /// The map at `x`; a traced output that is not finite is an error naming `what`.
    fn apply(
        &mut self,
        x: &SVector<f64, C>,
        what: &'static str,
    ) -> Result<SVector<f64, R>, InferenceError> {
        match self {
            Self::Linear(a) => Ok(*a * x),
            Self::Traced(call) => {
                let mut y = SVector::<f64, R>::zeros();
                call.run(x.as_slice(), 0.0, y.as_mut_slice())
                    .map_err(|_| InferenceError::NonFinite { what })?;
                Ok(y)
            }
        }
    }
}

/// A batch run: the filtered means and covariances, row-major.
type Batch = fn(
    &NativeUkf,
    &DVector<f64>,
    &DMatrix<f64>,
    &[Vec<f64>],
) -> Result<(Vec<f64>, Vec<f64>), (usize, InferenceError)>;

/// filterpy's unscented steps at compile-time sizes: predict the sigma points of `N(x, P)`
/// through `f` (`x, P ← UT + Q`), then update with the same propagated points through `h`
/// (filterpy does not redraw them after adding Q), skipping rows with a NaN.
fn native_batch<const N: usize, const M: usize>(
    model: &NativeUkf,
    x0: &DVector<f64>,
    p0: &DMatrix<f64>,
    rows: &[Vec<f64>],
) -> Result<(Vec<f64>, Vec<f64>), (usize, InferenceError)> {
    let mut f = FixedMap::<N, N>::new(&model.f, Some(model.dt));
    let mut h = FixedMap::<M, N>::new(&model.h, None);
    let q = SMatrix::<f64, N, N>::from_iterator(model.q.iter().copied());
    let r = SMatrix::<f64, M, M>::from_iterator(model.r.iter().copied());
    let mut x = SVector::<f64, N>::from_iterator(x0.iter().copied());
    let mut p = SMatrix::<f64, N, N>::from_iterator(p0.iter().copied());
    let identity = SMatrix::<f64, N, N>::identity();
    let (mut means, mut covs) = (
        Vec::with_capacity(rows.len() * N),
        Vec::with_capacity(rows.len() * N * N),
    );
    for (k, z) in rows.iter().enumerate() {
        let at = |e: InferenceError| (k, e);
        let points = SigmaPoints::new(&x, &p, model.rule).map_err(at)?;
        let images = f.images(&points.points, "fx's result").map_err(at)?;
        let moments = points.transform(&images).map_err(at)?;
        p = predict_covariance(&moments.cov, &identity, &q).map_err(at)?;
        x = moments.mean;
        if z.iter().all(|v| v.is_finite()) {
            let predicted = SigmaPoints {
                points: images,
                mean_weights: points.mean_weights,
                cov_weights: points.cov_weights,
                mean: x,
            };
            let seen = h.images(&predicted.points, "hx's result").map_err(at)?;
            let factor = statistical_factor(&predicted, &p, &seen, z, r).map_err(at)?;
            correct(&mut x, &mut p, &factor, None).map_err(at)?;
        }
        means.extend(x.iter().copied());
        covs.extend(p.transpose().iter().copied());
    }
    Ok((means, covs))
}
