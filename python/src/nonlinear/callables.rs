//! A model given by Python callables, `x⁺ = f(x, u, p, t)` and `y = h(x, u, p, t)`, on the
//! core's EKF, UKF, RTS smoothers and EM. Jacobians are the user's (`jacobian_f`,
//! `jacobian_h`) or central differences. The core differentiates a model by dual numbers; a
//! Python function cannot take them, so the transition is evaluated at the real part and its
//! dual part is carried through the Jacobian: `f(x) ≈ f(x̄) + J (x − x̄)`, exact to first order,
//! which is all the EKF and EM use.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use num_dual::DualSVec64;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use steer_framework::measurement_log::MeasurementLog;
use steer_framework::{DiscretePlant, InputSchedule, ModelError, Scalar, Signal};
use steer_observers::{
    EmSettings, EmVariables, EstimationError, ObservationLinearization, ObservationModel,
    ProcessNoise, StateSpaceModel, identify_augmented,
};

use crate::estimation::{Fit, MAX_STATES, Method, Moments, moments, observation_log, prior};
use crate::nonlinear::tape::Tape;

/// The Python side of a model: its functions, parameters and inputs.
#[derive(Debug)]
pub(crate) struct Functions {
    pub f: Py<PyAny>,
    pub h: Py<PyAny>,
    pub jacobian_f: Option<Py<PyAny>>,
    pub jacobian_h: Option<Py<PyAny>>,
    /// `f` and `h` traced (`steer.trace`): evaluated in Rust on the core's own scalars, so
    /// their derivatives are exact and no Python runs (docs/guides/python.md, "Traced models").
    pub traced: Option<TracedPair>,
    pub params: Vec<f64>,
    /// `u_k` of each step (empty vectors without inputs).
    pub inputs: Vec<DVector<f64>>,
    pub dt: f64,
    pub ny: usize,
}

/// `g(x, u, p, t)` as a vector of length `shape.0` (`shape.1 = 1`) or a `shape` matrix (a
/// Jacobian). A Python exception, or a result of another shape, is a [`ModelError::Solver`]
/// naming the function and the time.
pub(crate) fn call_python(
    what: &'static str,
    g: &Py<PyAny>,
    (x, u, p): (&[f64], &[f64], &[f64]),
    t: f64,
    shape: (usize, usize),
) -> Result<DMatrix<f64>, ModelError> {
    Python::attach(|py| {
        let out = (|| -> PyResult<DMatrix<f64>> {
            let y = g.bind(py).call1(arguments(py, (x, u, p), t)?)?;
            matrix_result(what, &y, shape)
        })();
        out.map_err(|e| failure(what, t, e))
    })
}

/// The arguments `(x, u, p, t)` of a model function, as numpy arrays and a float.
pub(crate) fn arguments<'py>(
    py: Python<'py>,
    (x, u, p): (&[f64], &[f64], &[f64]),
    t: f64,
) -> PyResult<Bound<'py, PyTuple>> {
    PyTuple::new(
        py,
        [
            crate::conversions::arrays::array(py, x.to_vec(), &[x.len()])?,
            crate::conversions::arrays::array(py, u.to_vec(), &[u.len()])?,
            crate::conversions::arrays::array(py, p.to_vec(), &[p.len()])?,
            t.into_pyobject(py)?.into_any(),
        ],
    )
}

/// A function's result, checked to have `shape` (a vector when `shape.1 = 1`).
pub(crate) fn matrix_result(
    what: &str,
    y: &Bound<'_, PyAny>,
    shape: (usize, usize),
) -> PyResult<DMatrix<f64>> {
    let (got, data) = crate::conversions::arrays::values(what, y)?;
    let expected = if shape.1 == 1 {
        vec![shape.0]
    } else {
        vec![shape.0, shape.1]
    };
    let fits = got == expected || (shape.1 == 1 && got == [shape.0, 1]);
    if !fits {
        return Err(crate::errors::invalid(
            what,
            format!("returned shape {got:?}, expected {expected:?}"),
        ));
    }
    Ok(DMatrix::from_row_slice(shape.0, shape.1, &data))
}

/// Which function failed, for the error.
pub(crate) fn failure(what: &'static str, t: f64, reason: impl std::fmt::Display) -> ModelError {
    ModelError::Solver {
        model: what,
        reason: reason.to_string(),
        t,
    }
}

/// A model's `f(x, u, p, t)` and `h(x, u, p, t)` as tapes.
#[derive(Debug, Clone)]
pub(crate) struct TracedPair {
    pub f: Tape,
    pub h: Tape,
}

impl Functions {
    /// The arguments `[x; u; p; t]` of a traced function: `x` as the core gives it, the step's
    /// input, the core's parameters when it estimates them (`NP > 0`, with their derivative
    /// parts) or the model's own.
    fn traced_arguments<D: Scalar, const NP: usize>(
        &self,
        x: &[D],
        p: &SVector<D, NP>,
        t: f64,
    ) -> Vec<D> {
        let u = self.input(t);
        let mut args = Vec::with_capacity(x.len() + u.len() + self.params.len().max(NP) + 1);
        args.extend_from_slice(x);
        args.extend(u.iter().map(|&v| D::from(v)));
        if NP == 0 {
            args.extend(self.params.iter().map(|&v| D::from(v)));
        } else {
            args.extend(p.iter().copied());
        }
        args.push(D::from(t));
        args
    }

    fn input(&self, t: f64) -> DVector<f64> {
        let k = (t / self.dt).round();
        let k = if k.is_finite() && k >= 0.0 {
            k as usize
        } else {
            0
        };
        self.inputs
            .get(k)
            .or(self.inputs.last())
            .cloned()
            .unwrap_or_else(|| DVector::zeros(0))
    }

    /// `g(x, u_k, p, t)` with the step's input, shaped `shape`.
    fn call(
        &self,
        what: &'static str,
        g: &Py<PyAny>,
        (x, p): (&[f64], &[f64]),
        t: f64,
        shape: (usize, usize),
    ) -> Result<DMatrix<f64>, ModelError> {
        call_python(what, g, (x, self.input(t).as_slice(), p), t, shape)
    }

    /// The Jacobian of `g` in `x` at `(x, p)`: the user's, or central differences.
    fn jacobian(
        &self,
        what: &'static str,
        g: &Py<PyAny>,
        user: Option<&Py<PyAny>>,
        (x, p): (&[f64], &[f64]),
        t: f64,
        rows: usize,
    ) -> Result<DMatrix<f64>, ModelError> {
        if let Some(j) = user {
            return self.call(what, j, (x, p), t, (rows, x.len()));
        }
        self.differences(what, g, (x, p), t, rows, false)
    }

    /// Central differences of `g` in `x` (or, with `in_parameters`, in `p`), step `ε^(1/3)`
    /// scaled by the value.
    fn differences(
        &self,
        what: &'static str,
        g: &Py<PyAny>,
        (x, p): (&[f64], &[f64]),
        t: f64,
        rows: usize,
        in_parameters: bool,
    ) -> Result<DMatrix<f64>, ModelError> {
        let at = if in_parameters { p } else { x };
        let mut jac = DMatrix::zeros(rows, at.len());
        let mut probe = at.to_vec();
        fn point<'a>(
            in_parameters: bool,
            x: &'a [f64],
            p: &'a [f64],
            probe: &'a [f64],
        ) -> (&'a [f64], &'a [f64]) {
            if in_parameters {
                (x, probe)
            } else {
                (probe, p)
            }
        }
        for j in 0..at.len() {
            let step = f64::EPSILON.cbrt() * at[j].abs().max(1.0);
            probe[j] = at[j] + step;
            let up = self.call(what, g, point(in_parameters, x, p, &probe), t, (rows, 1))?;
            probe[j] = at[j] - step;
            let down = self.call(what, g, point(in_parameters, x, p, &probe), t, (rows, 1))?;
            probe[j] = at[j];
            jac.set_column(j, &((up - down) / (2.0 * step)).column(0));
        }
        Ok(jac)
    }

    /// The parameters a function sees: the core's (estimated, `NP > 0`) or the model's own.
    fn parameters<D: Scalar, const NP: usize>(
        &self,
        p: &SVector<D, NP>,
    ) -> std::borrow::Cow<'_, [f64]> {
        if NP == 0 {
            std::borrow::Cow::Borrowed(&self.params)
        } else {
            std::borrow::Cow::Owned(p.iter().map(|v| v.re()).collect())
        }
    }
}

/// Whether the core evaluates at plain `f64` (simulation, sigma points) rather than with dual
/// numbers (linearization): every dual type is wider than `f64`.
pub(crate) fn is_plain<D: Scalar>() -> bool {
    std::mem::size_of::<D>() == std::mem::size_of::<f64>()
}

/// `value + Σ J (v − v̄)` over `terms` of (Jacobian, dual arguments): a Python function's value
/// at the real parts, with the dual parts the core seeded carried through its Jacobians (exact
/// to first order, which is all a linearization reads).
pub(crate) fn first_order<D: Scalar, const N: usize>(
    value: &DMatrix<f64>,
    terms: &[(&DMatrix<f64>, &[D])],
) -> SVector<D, N> {
    SVector::from_fn(|i, _| {
        let mut v = D::from(value[(i, 0)]);
        for (jacobian, args) in terms {
            for (j, a) in args.iter().enumerate() {
                v += (*a - D::from(a.re())) * jacobian[(i, j)];
            }
        }
        v
    })
}

/// The transition `f` as a core plant of `NX` states (inputs looked up by time, so the core
/// sees none) and `NP` estimated parameters (none: `f` gets the model's own).
pub(crate) struct Transition<const NX: usize, const NP: usize> {
    functions: Arc<Functions>,
}

impl<const NX: usize, const NP: usize> DiscretePlant<NX, 0, NP> for Transition<NX, NP> {
    fn states(&self) -> [Signal; NX] {
        [Signal::new("x", ""); NX]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, 0>,
        p: &SVector<D, NP>,
        t: f64,
        _dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        let fx = &self.functions;
        if let Some(traced) = &fx.traced {
            let mut next = SVector::<D, NX>::zeros();
            traced.f.evaluate_finite(
                &fx.traced_arguments(x.as_slice(), p, t),
                t,
                next.as_mut_slice(),
            )?;
            return Ok(next);
        }
        let real: Vec<f64> = x.iter().map(|v| v.re()).collect();
        let params = fx.parameters(p);
        let at = (real.as_slice(), params.as_ref());
        let value = fx.call("f", &fx.f, at, t, (NX, 1))?;
        if is_plain::<D>() {
            return Ok(first_order(&value, &[]));
        }
        let jac = fx.jacobian("jacobian_f", &fx.f, fx.jacobian_f.as_ref(), at, t, NX)?;
        if NP == 0 {
            return Ok(first_order(&value, &[(&jac, x.as_slice())]));
        }
        let jac_p = fx.differences("f", &fx.f, at, t, NX, true)?;
        Ok(first_order(
            &value,
            &[(&jac, x.as_slice()), (&jac_p, p.as_slice())],
        ))
    }
}

/// The observation `h` as a core sensor.
pub(crate) struct Observation {
    functions: Arc<Functions>,
}

impl<const NX: usize, const NP: usize> ObservationModel<NX, 0, NP> for Observation {
    fn name(&self) -> &str {
        "y"
    }
    fn outputs(&self) -> Vec<Signal> {
        vec![Signal::new("y", ""); self.functions.ny]
    }
    fn dimension(&self) -> usize {
        self.functions.ny
    }
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        _u: &SVector<f64, 0>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<DVector<f64>, ModelError> {
        let fx = &self.functions;
        if let Some(traced) = &fx.traced {
            let mut y = DVector::zeros(fx.ny);
            traced.h.evaluate_finite(
                &fx.traced_arguments(x.as_slice(), p, t),
                t,
                y.as_mut_slice(),
            )?;
            return Ok(y);
        }
        let params = fx.parameters(p);
        Ok(fx
            .call("h", &fx.h, (x.as_slice(), params.as_ref()), t, (fx.ny, 1))?
            .column(0)
            .into_owned())
    }
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, 0>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<ObservationLinearization, ModelError> {
        let fx = &self.functions;
        if let Some(traced) = &fx.traced {
            return traced_linearization(&traced.h, fx, x, p, t);
        }
        let y = self.observe(x, u, p, t)?;
        let params = fx.parameters(p);
        let at = (x.as_slice(), params.as_ref());
        let h = fx.jacobian("jacobian_h", &fx.h, fx.jacobian_h.as_ref(), at, t, fx.ny)?;
        let hp = if NP == 0 {
            DMatrix::zeros(fx.ny, 0)
        } else {
            fx.differences("h", &fx.h, at, t, fx.ny, true)?
        };
        Ok(ObservationLinearization { y, h, hp })
    }
}

/// A traced `h` and its exact Jacobians in `x` and `p` by forward-mode dual numbers (one pass
/// seeded in the states, one in the parameters when the core estimates them).
fn traced_linearization<const NX: usize, const NP: usize>(
    h: &Tape,
    fx: &Functions,
    x: &SVector<f64, NX>,
    p: &SVector<f64, NP>,
    t: f64,
) -> Result<ObservationLinearization, ModelError> {
    let (y, h_x) = dual_pass::<NX, NX, NP>(h, fx, (x, p), true, t)?;
    let h_p = if NP > 0 {
        dual_pass::<NP, NX, NP>(h, fx, (x, p), false, t)?.1
    } else {
        DMatrix::zeros(fx.ny, 0)
    };
    Ok(ObservationLinearization { y, h: h_x, hp: h_p })
}

/// `h` at `(x, p)` on dual numbers of width `N` seeded in `x` (`in_states`, `N = NX`) or in `p`
/// (`N = NP`): its value and the Jacobian in the seeded argument.
fn dual_pass<const N: usize, const NX: usize, const NP: usize>(
    h: &Tape,
    fx: &Functions,
    (x, p): (&SVector<f64, NX>, &SVector<f64, NP>),
    in_states: bool,
    t: f64,
) -> Result<(DVector<f64>, DMatrix<f64>), ModelError> {
    let seed = |v: f64, i: usize, seeded: bool| {
        let d = DualSVec64::<N>::from_re(v);
        if seeded { d.derivative(i) } else { d }
    };
    let xs = SVector::<DualSVec64<N>, NX>::from_fn(|i, _| seed(x[i], i, in_states));
    let ps = SVector::<DualSVec64<N>, NP>::from_fn(|i, _| seed(p[i], i, !in_states));
    let mut out = vec![DualSVec64::<N>::from_re(0.0); fx.ny];
    h.evaluate_finite(&fx.traced_arguments(xs.as_slice(), &ps, t), t, &mut out)?;
    let value = DVector::from_iterator(fx.ny, out.iter().map(|v| v.re));
    let jacobian = DMatrix::from_fn(fx.ny, N, |i, j| out[i].eps.0.as_ref().map_or(0.0, |e| e[j]));
    Ok((value, jacobian))
}

/// A problem for a callable model: noises, prior and the observations.
#[derive(Debug, Clone)]
pub(crate) struct CallableProblem {
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub m0: DVector<f64>,
    pub p0: DMatrix<f64>,
    pub observations: Vec<Option<DVector<f64>>>,
}

/// The work one state size can do for a callable model.
pub(crate) trait CallableEngine {
    fn run(
        &self,
        functions: &Arc<Functions>,
        problem: &CallableProblem,
        method: Method,
        smooth: bool,
    ) -> Result<Moments, EstimationError>;
    fn em(
        &self,
        functions: &Arc<Functions>,
        problem: &CallableProblem,
        vars: EmVariables,
        iterations: usize,
    ) -> Result<Fit, EstimationError>;
}

struct Sized<const NX: usize>;

/// The implementation for `nx` states.
///
/// # Errors
/// A message for 0 or more than [`MAX_STATES`] states.
pub(crate) fn callable_engine(nx: usize) -> Result<Box<dyn CallableEngine>, String> {
    macro_rules! sizes {
        ($($n:literal),*) => {
            match nx {
                $($n => Ok(Box::new(Sized::<$n>)),)*
                _ => Err(format!("{nx} states: models from Python have 1 to {MAX_STATES} states")),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)
}

/// A callable model on the core, `NP` of its parameters estimated (none: `f` and `h` get the
/// model's own).
pub(crate) type CallableModel<const NX: usize, const NP: usize> =
    StateSpaceModel<Transition<NX, NP>, NX, 0, NP>;

/// The core's model of `functions`, its parameters starting at `functions.params` when `NP > 0`.
pub(crate) fn callable_model<const NX: usize, const NP: usize>(
    functions: &Arc<Functions>,
    p: &CallableProblem,
) -> Result<CallableModel<NX, NP>, EstimationError> {
    let params = if NP == 0 {
        SVector::zeros()
    } else {
        SVector::from_iterator(functions.params.iter().copied())
    };
    StateSpaceModel::new(
        Transition {
            functions: Arc::clone(functions),
        },
        params,
        ProcessNoise::PerStep(SMatrix::from_iterator(p.q.iter().copied())),
    )?
    .with_sensor(
        Observation {
            functions: Arc::clone(functions),
        },
        p.r.clone(),
    )
}

/// Step `k` at `k·dt` (every step a grid point, so the rows come back aligned) and the log.
pub(crate) fn callable_data(
    functions: &Functions,
    p: &CallableProblem,
) -> Result<(InputSchedule<0>, MeasurementLog), EstimationError> {
    let mut schedule = InputSchedule::new();
    for k in 0..p.observations.len() {
        schedule.push(k as f64 * functions.dt, SVector::zeros())?;
    }
    Ok((
        schedule,
        observation_log(functions.ny, &p.observations, functions.dt)?,
    ))
}

impl<const NX: usize> CallableEngine for Sized<NX> {
    fn run(
        &self,
        functions: &Arc<Functions>,
        p: &CallableProblem,
        method: Method,
        smooth: bool,
    ) -> Result<Moments, EstimationError> {
        let model = callable_model::<NX, 0>(functions, p)?;
        let (schedule, log) = callable_data(functions, p)?;
        let prior = prior(&p.m0, &p.p0)?;
        moments(
            &model,
            &prior,
            (&schedule, &log),
            method,
            smooth,
            p.observations.len(),
        )
    }

    fn em(
        &self,
        functions: &Arc<Functions>,
        p: &CallableProblem,
        vars: EmVariables,
        iterations: usize,
    ) -> Result<Fit, EstimationError> {
        let model = callable_model::<NX, 0>(functions, p)?;
        let (schedule, log) = callable_data(functions, p)?;
        let mut settings = EmSettings::pykalman(iterations, vars);
        settings.ekf = crate::estimation::to_last_step(settings.ekf, &schedule);
        // the fit returns no trajectory: EM need not keep one
        settings.keep_trajectory = false;
        let prior = prior(&p.m0, &p.p0)?;
        let fit = identify_augmented::<_, NX, 0, 0, NX>(
            &model,
            &prior,
            &SMatrix::zeros(),
            0.0,
            &schedule,
            &log,
            &settings,
        )?;
        Ok(Fit::from_em(&fit, &p.r, &p.m0, vars))
    }
}
