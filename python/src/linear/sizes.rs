//! The linear-Gaussian model at run-time sizes on the steer core: one implementation per state
//! size (1 to [`MAX_STATES`], the core's state is sized at compile time), any number of outputs
//! (the sensor is run-time sized), and the control input and the offsets folded into one
//! per-step drive `B u_k + b_k`, so pykalman's time-varying offsets come for free.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::measurement_log::MeasurementLog;
use steer_framework::{DiscretePlant, InputSchedule, Measurement, ModelError, Scalar, Signal};
use steer_observers::{
    EmSettings, EmVariables, EstimationError, ObservationLinearization, ObservationModel,
    ProcessNoise, SensorModel, StateSpaceModel, identify_augmented_pipelined,
};

use crate::estimation::{
    Fit, MAX_STATES, Moments, SENSOR, moments, observation_log, prior, to_last_step,
};

/// A linear-Gaussian problem at run-time sizes: the model and its data.
#[derive(Debug, Clone)]
pub(crate) struct LinearProblem {
    /// `A`, nx × nx.
    pub a: DMatrix<f64>,
    /// `H`, ny × nx.
    pub h: DMatrix<f64>,
    /// `Q`, nx × nx.
    pub q: DMatrix<f64>,
    /// `R`, ny × ny.
    pub r: DMatrix<f64>,
    /// `m₀`.
    pub m0: DVector<f64>,
    /// `P₀`.
    pub p0: DMatrix<f64>,
    /// The drive `B u_k + b_k` of the step from `k` to `k + 1`, one per time step (the last one
    /// unused).
    pub drive: Vec<DVector<f64>>,
    /// `y_k − d_k`, `None` where missing.
    pub observations: Vec<Option<DVector<f64>>>,
}

/// The work one state size can do.
pub(crate) trait LinearEngine: Send + Sync {
    fn filter(&self, problem: &LinearProblem) -> Result<Moments, EstimationError>;
    fn smooth(&self, problem: &LinearProblem) -> Result<Moments, EstimationError>;
    /// EM takes the problem whole: once its data are in the schedule and the log, the per-step
    /// copies are freed before the iterations run.
    fn em(
        &self,
        problem: LinearProblem,
        vars: EmVariables,
        iterations: usize,
    ) -> Result<Fit, EstimationError>;
}

/// The implementation for `nx` states and `ny` outputs: sized at compile time for up to 8
/// states and 3 outputs (the sensor's correction then allocates nothing), with a run-time sized
/// sensor otherwise.
///
/// # Errors
/// A message for 0 or more than [`MAX_STATES`] states.
pub(crate) fn engine(nx: usize, ny: usize) -> Result<Box<dyn LinearEngine>, String> {
    macro_rules! fixed {
        ($($n:literal),*) => {
            match (nx, ny) {
                $(
                    ($n, 1) => return Ok(Box::new(Engine::<$n, 1>)),
                    ($n, 2) => return Ok(Box::new(Engine::<$n, 2>)),
                    ($n, 3) => return Ok(Box::new(Engine::<$n, 3>)),
                )*
                _ => {}
            }
        };
    }
    fixed!(1, 2, 3, 4, 5, 6, 7, 8);
    macro_rules! sizes {
        ($($n:literal),*) => {
            match nx {
                $($n => Ok(Box::new(Engine::<$n, 0>)),)*
                _ => Err(format!(
                    "{nx} states: models from Python have 1 to {MAX_STATES} states (one compiled \
                     implementation per size)"
                )),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)
}

/// `x⁺ = A x + drive`.
#[derive(Debug, Clone, Copy)]
struct Drive<const NX: usize> {
    a: SMatrix<f64, NX, NX>,
}

impl<const NX: usize> DiscretePlant<NX, NX> for Drive<NX> {
    fn states(&self) -> [Signal; NX] {
        [Signal::new("x", ""); NX]
    }
    fn inputs(&self) -> [Signal; NX] {
        [Signal::new("drive", ""); NX]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NX>,
        _p: &SVector<D, 0>,
        _t: f64,
        _dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            let mut v = u[i];
            for j in 0..NX {
                v += x[j] * self.a[(i, j)];
            }
            v
        }))
    }
}

/// `y = H x` at compile-time sizes.
#[derive(Debug, Clone, Copy)]
struct FixedSensor<const NX: usize, const NY: usize> {
    h: SMatrix<f64, NY, NX>,
}

impl<const NX: usize, const NY: usize> Measurement<NX, NX, 0, NY> for FixedSensor<NX, NY> {
    fn outputs(&self) -> [Signal; NY] {
        [Signal::new("y", ""); NY]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NX>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, NY>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            let mut v = D::from(0.0);
            for j in 0..NX {
                v += x[j] * self.h[(i, j)];
            }
            v
        }))
    }
}

/// `y = H x` at run-time output size.
#[derive(Debug, Clone)]
struct LinearSensor {
    h: DMatrix<f64>,
}

impl<const NX: usize> ObservationModel<NX, NX, 0> for LinearSensor {
    fn name(&self) -> &str {
        SENSOR
    }
    fn outputs(&self) -> Vec<Signal> {
        vec![Signal::new("y", ""); self.h.nrows()]
    }
    fn dimension(&self) -> usize {
        self.h.nrows()
    }
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        _u: &SVector<f64, NX>,
        _p: &SVector<f64, 0>,
        _t: f64,
    ) -> Result<DVector<f64>, ModelError> {
        Ok(&self.h * x)
    }
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        _u: &SVector<f64, NX>,
        _p: &SVector<f64, 0>,
        _t: f64,
    ) -> Result<ObservationLinearization, ModelError> {
        Ok(ObservationLinearization {
            y: &self.h * x,
            h: self.h.clone(),
            hp: DMatrix::zeros(self.h.nrows(), 0),
        })
    }
}

/// `NY = 0`: the sensor is sized at run time.
struct Engine<const NX: usize, const NY: usize>;

type Model<const NX: usize> = StateSpaceModel<Drive<NX>, NX, NX, 0>;

impl<const NX: usize, const NY: usize> Engine<NX, NY> {
    fn model(p: &LinearProblem) -> Result<Model<NX>, EstimationError> {
        let model = StateSpaceModel::new(
            Drive {
                a: SMatrix::from_iterator(p.a.iter().copied()),
            },
            SVector::zeros(),
            ProcessNoise::PerStep(SMatrix::from_iterator(p.q.iter().copied())),
        )?;
        if NY == 0 {
            model.with_sensor(LinearSensor { h: p.h.clone() }, p.r.clone())
        } else {
            let h = FixedSensor::<NX, NY> {
                h: SMatrix::from_iterator(p.h.iter().copied()),
            };
            model.with_sensor(SensorModel::<_, NY>::new(SENSOR, h), p.r.clone())
        }
    }

    /// A unit-spaced schedule (every step a grid point, a missing observation's too) and the
    /// log of the observed steps.
    fn data(p: &LinearProblem) -> Result<(InputSchedule<NX>, MeasurementLog), EstimationError> {
        let mut schedule = InputSchedule::new();
        for (k, u) in p.drive.iter().enumerate() {
            schedule.push(k as f64, SVector::from_iterator(u.iter().copied()))?;
        }
        Ok((
            schedule,
            observation_log(p.h.nrows(), &p.observations, 1.0)?,
        ))
    }

    fn run(p: &LinearProblem, smooth: bool) -> Result<Moments, EstimationError> {
        let model = Self::model(p)?;
        let (schedule, log) = Self::data(p)?;
        // every step has a schedule entry, so the grid is the steps 0 … T−1
        let prior = prior(&p.m0, &p.p0)?;
        let ekf = crate::estimation::Method::Ekf;
        moments(
            &model,
            &prior,
            (&schedule, &log),
            ekf,
            smooth,
            p.drive.len(),
        )
    }
}

impl<const NX: usize, const NY: usize> LinearEngine for Engine<NX, NY> {
    fn filter(&self, p: &LinearProblem) -> Result<Moments, EstimationError> {
        Self::run(p, false)
    }

    fn smooth(&self, p: &LinearProblem) -> Result<Moments, EstimationError> {
        Self::run(p, true)
    }

    fn em(
        &self,
        p: LinearProblem,
        vars: EmVariables,
        iterations: usize,
    ) -> Result<Fit, EstimationError> {
        let model = Self::model(&p)?;
        let (schedule, log) = Self::data(&p)?;
        let prior = prior(&p.m0, &p.p0)?;
        // the data live in the schedule and the log now: the per-step vectors go
        let LinearProblem { r, m0, .. } = p;
        let mut settings = EmSettings::pykalman(iterations, vars);
        settings.ekf = to_last_step(settings.ekf, &schedule);
        // the fit returns no trajectory: EM need not keep one; a long series re-runs its filter
        // segments on a second thread (the same numbers)
        settings.keep_trajectory = false;
        let fit = identify_augmented_pipelined::<_, NX, NX, 0, NX>(
            &model,
            &prior,
            &SMatrix::zeros(),
            0.0,
            &schedule,
            &log,
            &settings,
        )?;
        Ok(Fit::from_em(&fit, &r, &m0, vars))
    }
}
