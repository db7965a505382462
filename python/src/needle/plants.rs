//! The bundled needle plants and sensors, by name, on the core's EKF, UKF, RTS smoothers and
//! EM (κ included): the plant is the crate's own Rust model, differentiated by dual numbers, so
//! nothing here calls Python.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{DiscretePlant, Discretized, InputSchedule, Outcome, Plant, Rk4};
use steer_observers::{
    AugmentedSize, EmSettings, EstimationError, EstimationProblem, ProcessNoise, SensorModel,
    Sizes, StateSpaceModel, identify,
};
use steer_plants::{
    BicycleNeedle, FieldSensor, FullState, MagneticNeedle, PositionCamera, PositionCameraXY,
    TipCamera, TipNeedle,
};

use crate::estimation::Method;
use crate::estimation::{Moments, moments, prior};

/// The bundled needle plants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PlantKind {
    /// The Chapter 2 magnetic needle model: 9 states, κ in 1/m.
    Magnetic,
    /// The bicycle needle model: 9 states, 1/ℓ in 1/m.
    Bicycle,
    /// The Chapter 3 tip-heading model: 6 states, κ in 1/(m·T), the field vector in tesla.
    Tip,
}

impl PlantKind {
    /// The plant named `name`.
    pub(crate) fn parse(name: &str) -> Result<Self, String> {
        match name {
            "magnetic" => Ok(Self::Magnetic),
            "bicycle" => Ok(Self::Bicycle),
            "tip" => Ok(Self::Tip),
            other => Err(format!(
                "unknown plant `{other}` (magnetic: the Chapter 2 magnetic needle; bicycle: the \
                 bicycle needle; tip: the Chapter 3 tip-heading needle)"
            )),
        }
    }

    /// The number of states.
    pub(crate) const fn states(self) -> usize {
        match self {
            Self::Magnetic | Self::Bicycle => 9,
            Self::Tip => 6,
        }
    }

    /// The plant's state, input and parameter names with their units, `name [unit]`.
    pub(crate) fn signals(self, normalization_gain: f64) -> (Vec<String>, Vec<String>, String) {
        fn named(s: &[steer_framework::Signal]) -> Vec<String> {
            s.iter()
                .map(|s| {
                    if s.unit.is_empty() {
                        s.name.to_string()
                    } else {
                        format!("{} [{}]", s.name, s.unit)
                    }
                })
                .collect()
        }
        fn of<P: Plant<NX, 4, 1>, const NX: usize>(p: &P) -> (Vec<String>, Vec<String>, String) {
            let parameter = named(&p.parameters()).concat();
            (named(&p.states()), named(&p.inputs()), parameter)
        }
        match self {
            Self::Magnetic => of(&MagneticNeedle { normalization_gain }),
            Self::Bicycle => of(&BicycleNeedle {
                normalization_gain,
                ..BicycleNeedle::default()
            }),
            Self::Tip => of(&TipNeedle { normalization_gain }),
        }
    }
}

/// The bundled needle sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SensorKind {
    /// `y = p` (m).
    Position,
    /// `y = [p_x, p_y]` (m), the Chapter 2 overhead camera.
    PositionXy,
    /// `y = B`, the field direction of the 9-state models.
    Field,
    /// `y = [p_x, p_y, h_x, h_y]`, the Chapter 3 camera.
    TipCamera,
    /// `y = x`.
    FullState,
}

impl SensorKind {
    /// The sensor named `name`, checked to read `plant`'s states.
    pub(crate) fn parse(name: &str, plant: PlantKind) -> Result<Self, String> {
        let kind = match name {
            "position" => Self::Position,
            "position_xy" => Self::PositionXy,
            "field" => Self::Field,
            "tip_camera" => Self::TipCamera,
            "full_state" => Self::FullState,
            other => {
                return Err(format!(
                    "unknown sensor `{other}` (position, position_xy, field, tip_camera, full_state)"
                ));
            }
        };
        if kind == Self::Field && plant == PlantKind::Tip {
            return Err(
                "the field sensor reads the field direction of the 9-state plants (magnetic, \
                 bicycle); the tip plant takes the field as its input"
                    .to_string(),
            );
        }
        Ok(kind)
    }

    /// The number of outputs on a plant of `nx` states.
    pub(crate) const fn outputs(self, nx: usize) -> usize {
        match self {
            Self::Position | Self::Field => 3,
            Self::PositionXy => 2,
            Self::TipCamera => 4,
            Self::FullState => nx,
        }
    }
}

/// One sensor of the model: its name in the data, what it is, and its `R`.
#[derive(Debug, Clone)]
pub(crate) struct SensorSpec {
    pub name: String,
    pub kind: SensorKind,
    pub r: DMatrix<f64>,
}

/// A bundled needle model and its data on a uniform grid `t_k = k·dt`.
#[derive(Debug, Clone)]
pub(crate) struct NeedleProblem {
    pub plant: PlantKind,
    /// λ of the plant's unit-norm terms, 1/s.
    pub normalization_gain: f64,
    /// The plant's parameter (κ, or 1/ℓ for the bicycle).
    pub kappa: f64,
    /// `Q`, per second (`per_second`) or per step.
    pub q: DMatrix<f64>,
    pub per_second: bool,
    pub dt: f64,
    pub sensors: Vec<SensorSpec>,
    pub m0: DVector<f64>,
    pub p0: DMatrix<f64>,
    /// `u_k`, held from `t_k` to `t_{k+1}`; one per step.
    pub inputs: Vec<[f64; 4]>,
    /// `observations[j][k]`: sensor `j` at step `k`, `None` where missing.
    pub observations: Vec<Vec<Option<DVector<f64>>>>,
}

/// What EM estimated, at run-time sizes.
#[derive(Debug, Clone)]
pub(crate) struct NeedleFit {
    pub q: DMatrix<f64>,
    pub r: Vec<DMatrix<f64>>,
    pub kappa: f64,
    pub m0: DVector<f64>,
    pub p0: DMatrix<f64>,
    pub log_likelihoods: Vec<f64>,
    pub kappa_history: Vec<f64>,
    pub outcome: Outcome,
}

/// The work, by plant (each plant is its own compiled implementation).
macro_rules! by_plant {
    ($problem:expr, $call:ident ( $($arg:expr),* )) => {
        match $problem.plant {
            PlantKind::Magnetic => $call::<_, 9>(
                MagneticNeedle { normalization_gain: $problem.normalization_gain }, $($arg),*),
            PlantKind::Bicycle => $call::<_, 9>(
                BicycleNeedle {
                    normalization_gain: $problem.normalization_gain,
                    ..BicycleNeedle::default()
                },
                $($arg),*),
            PlantKind::Tip => $call::<_, 6>(
                TipNeedle { normalization_gain: $problem.normalization_gain }, $($arg),*),
        }
    };
}

/// The filter (EKF or UKF) over the data, or with `smooth` its RTS smoother.
///
/// # Errors
/// As the core's filter and smoother.
pub(crate) fn run(
    problem: &NeedleProblem,
    method: Method,
    smooth: bool,
) -> Result<Moments, EstimationError> {
    by_plant!(problem, run_plant(problem, method, smooth))
}

/// EM of what `settings.estimate` names, κ's prior variance `kappa_variance`.
///
/// # Errors
/// As the core's EM.
pub(crate) fn em(
    problem: &NeedleProblem,
    settings: &EmSettings,
    kappa_variance: f64,
) -> Result<NeedleFit, EstimationError> {
    by_plant!(problem, em_plant(problem, settings, kappa_variance))
}

/// The noiseless trajectory from `x0` under the problem's inputs, row-major `(T, nx)`.
///
/// # Errors
/// The plant's error at the step it failed.
pub(crate) fn simulate(
    problem: &NeedleProblem,
    x0: &DVector<f64>,
) -> Result<Vec<f64>, EstimationError> {
    by_plant!(problem, simulate_plant(problem, x0))
}

type NeedleStateSpace<P, const NX: usize> = StateSpaceModel<Discretized<P, Rk4>, NX, 4, 1>;

fn model<P, const NX: usize>(
    plant: P,
    p: &NeedleProblem,
) -> Result<NeedleStateSpace<P, NX>, EstimationError>
where
    P: Plant<NX, 4, 1> + Copy + Send + Sync + 'static,
{
    let q = SMatrix::<f64, NX, NX>::from_iterator(p.q.iter().copied());
    let noise = if p.per_second {
        ProcessNoise::PerSecond(q)
    } else {
        ProcessNoise::PerStep(q)
    };
    let mut model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([p.kappa]),
        noise,
    )?;
    for s in &p.sensors {
        let r = s.r.clone();
        model = match s.kind {
            SensorKind::Position => {
                model.with_sensor(SensorModel::<_, 3>::new(&s.name, PositionCamera), r)?
            }
            SensorKind::PositionXy => {
                model.with_sensor(SensorModel::<_, 2>::new(&s.name, PositionCameraXY), r)?
            }
            SensorKind::Field => {
                model.with_sensor(SensorModel::<_, 3>::new(&s.name, FieldSensor), r)?
            }
            SensorKind::TipCamera => {
                model.with_sensor(SensorModel::<_, 4>::new(&s.name, TipCamera), r)?
            }
            SensorKind::FullState => model.with_sensor(
                SensorModel::<_, NX>::new(&s.name, FullState::new(plant.states())),
                r,
            )?,
        };
    }
    Ok(model)
}

/// The inputs as the core's schedule and the observations as its log, step `k` at `k·dt`.
fn data<const NX: usize>(
    p: &NeedleProblem,
) -> Result<(InputSchedule<4>, MeasurementLog), EstimationError> {
    let mut schedule = InputSchedule::new();
    for (k, u) in p.inputs.iter().enumerate() {
        schedule.push(k as f64 * p.dt, SVector::from(*u))?;
    }
    let channels = p
        .sensors
        .iter()
        .map(|s| {
            let outputs = vec![steer_framework::Signal::new("y", ""); s.kind.outputs(NX)];
            SensorChannel::new(&s.name, &outputs)
        })
        .collect();
    let mut log = MeasurementLog::new(channels)?;
    for k in 0..p.inputs.len() {
        for (j, sensor) in p.observations.iter().enumerate() {
            if let Some(Some(y)) = sensor.get(k) {
                log.push(k as f64 * p.dt, j, y.iter().copied().collect())?;
            }
        }
    }
    Ok((schedule, log))
}

fn run_plant<P, const NX: usize>(
    plant: P,
    p: &NeedleProblem,
    method: Method,
    smooth: bool,
) -> Result<Moments, EstimationError>
where
    P: Plant<NX, 4, 1> + Copy + Send + Sync + 'static,
{
    let model = model::<P, NX>(plant, p)?;
    let (schedule, log) = data::<NX>(p)?;
    let prior = prior::<NX>(&p.m0, &p.p0)?;
    moments(
        &model,
        &prior,
        (&schedule, &log),
        method,
        smooth,
        p.inputs.len(),
    )
}

fn em_plant<P, const NX: usize>(
    plant: P,
    p: &NeedleProblem,
    settings: &EmSettings,
    kappa_variance: f64,
) -> Result<NeedleFit, EstimationError>
where
    P: Plant<NX, 4, 1> + Copy + Send + Sync + 'static,
    Sizes<NX, 1>: AugmentedSize<NX, 1>,
{
    let model = model::<P, NX>(plant, p)?;
    let (schedule, log) = data::<NX>(p)?;
    let prior = prior::<NX>(&p.m0, &p.p0)?;
    let problem = EstimationProblem::new(&model, prior, 0.0, &schedule, &log)?
        .with_parameter_prior(SMatrix::<f64, 1, 1>::new(kappa_variance))?;
    let settings = EmSettings {
        ekf: crate::estimation::to_last_step(settings.ekf, &schedule),
        ..settings.clone()
    };
    let fit = identify(&problem, &settings)?;
    let vars = settings.estimate;
    Ok(NeedleFit {
        q: DMatrix::from_column_slice(NX, NX, fit.q.as_slice()),
        r: fit.r.into_iter().map(|(_, r)| r).collect(),
        kappa: fit.params[0],
        m0: if vars.initial_mean {
            DVector::from_column_slice(fit.initial_state.as_slice())
        } else {
            p.m0.clone()
        },
        p0: if vars.initial_covariance {
            DMatrix::from_column_slice(NX, NX, fit.initial_cov.as_slice())
        } else {
            p.p0.clone()
        },
        log_likelihoods: fit.history.iter().map(|h| h.log_likelihood).collect(),
        kappa_history: fit.history.iter().map(|h| h.params[0]).collect(),
        outcome: fit.outcome,
    })
}

fn simulate_plant<P, const NX: usize>(
    plant: P,
    p: &NeedleProblem,
    x0: &DVector<f64>,
) -> Result<Vec<f64>, EstimationError>
where
    P: Plant<NX, 4, 1> + Copy + Send + Sync + 'static,
{
    let stepper = Discretized::new(plant, Rk4);
    let kappa = SVector::from([p.kappa]);
    let mut x = SVector::<f64, NX>::from_iterator(x0.iter().copied());
    let mut out = Vec::with_capacity(p.inputs.len() * NX);
    for (k, u) in p.inputs.iter().enumerate() {
        out.extend(x.iter().copied());
        if k + 1 < p.inputs.len() {
            let t = k as f64 * p.dt;
            x = stepper
                .transition(&x, &SVector::from(*u), &kappa, t, p.dt)
                .map_err(|source| EstimationError::Model { step: k, t, source })?;
        }
    }
    Ok(out)
}

/// Each sensor's noiseless output at each of `states` (row-major `(T, nx)`), row-major
/// `(T, ny_j)` per sensor.
///
/// # Errors
/// The sensor's error at the step it failed.
pub(crate) fn measure(
    problem: &NeedleProblem,
    states: &[f64],
) -> Result<Vec<Vec<f64>>, EstimationError> {
    by_plant!(problem, measure_plant(problem, states))
}

fn measure_plant<P, const NX: usize>(
    plant: P,
    p: &NeedleProblem,
    states: &[f64],
) -> Result<Vec<Vec<f64>>, EstimationError>
where
    P: Plant<NX, 4, 1> + Copy + Send + Sync + 'static,
{
    let model = model::<P, NX>(plant, p)?;
    let kappa = SVector::from([p.kappa]);
    let mut out = vec![Vec::new(); model.sensors.len()];
    for (k, x) in states.chunks_exact(NX).enumerate() {
        let x = SVector::<f64, NX>::from_column_slice(x);
        let u = SVector::from(p.inputs.get(k).copied().unwrap_or_default());
        let t = k as f64 * p.dt;
        for (j, sensor) in model.sensors.iter().enumerate() {
            let y = sensor
                .model
                .observe(&x, &u, &kappa, t)
                .map_err(|source| EstimationError::Model { step: k, t, source })?;
            out[j].extend(y.iter().copied());
        }
    }
    Ok(out)
}
