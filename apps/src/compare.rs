//! Needle-model comparison (thesis §2.8.2): EM with the magnetic and the bicycle needle models
//! on data from the magnetic needle model, along a constant turn and along a path crossing hᵀB = 0.

use std::time::Instant;

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;
use steer_framework::{Discretized, Gaussian, Outcome, Plant, Rk4};
use steer_observers::{
    EmSettings, EstimationProblem, ProcessNoise, SensorModel, StateSpaceModel, Structure, identify,
};
use steer_plants::{BicycleNeedle, FieldSensor, MagneticNeedle, PositionCameraXY};

use super::{
    NeedleData, NeedleModelKind, SensorPlan, StudyError, constant_turn, simulate_needle_data,
};

/// The comparison trajectories.
///
/// # Example
/// ```
/// use steer_apps::thesis::CompareTrajectory;
/// assert!(CompareTrajectory::T2Naive.field_rate() > CompareTrajectory::T2.field_rate());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CompareTrajectory {
    /// Constant turn: the field rotates at 0.05 rad/s; the steering angle grows from 0 to ≈65°
    /// over the 27 s insertion while the needle turns ever faster.
    T2,
    /// The field rotates at 0.1 rad/s, faster than the needle can follow: hᵀB crosses 0.
    T2Naive,
}

impl crate::Named for CompareTrajectory {
    const WHAT: &'static str = "trajectory";
    const ALL: &'static [Self] = &[Self::T2, Self::T2Naive];
    fn name(self) -> &'static str {
        match self {
            Self::T2 => "t2",
            Self::T2Naive => "t2-naive",
        }
    }
    fn description(self) -> &'static str {
        match self {
            Self::T2 => {
                "Constant turn: the field rotates at 0.05 rad/s; the steering angle grows from 0 to ≈65° over the 27 s insertion while the needle turns ever faster"
            }
            Self::T2Naive => {
                "The field rotates at 0.1 rad/s, faster than the needle can follow: hᵀB crosses 0"
            }
        }
    }
}
crate::names::named_text!(CompareTrajectory);

impl CompareTrajectory {
    /// Field rotation rate, rad/s.
    pub fn field_rate(self) -> f64 {
        match self {
            Self::T2 => 0.05,
            Self::T2Naive => 0.1,
        }
    }
}

/// Configuration of the comparison.
///
/// # Example
/// ```
/// assert_eq!(steer_apps::thesis::CompareSettings::default().camera_hz, 6.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CompareSettings {
    /// Trajectory.
    pub trajectory: CompareTrajectory,
    /// True κ, 1/m.
    pub kappa_true: f64,
    /// Camera rate, Hz (thesis 6).
    pub camera_hz: f64,
    /// Field sensor rate, Hz (thesis 18; also the model step rate).
    pub field_hz: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for CompareSettings {
    fn default() -> Self {
        Self {
            trajectory: CompareTrajectory::T2,
            kappa_true: 10.0,
            camera_hz: 6.0,
            field_hz: 18.0,
            seed: 2,
        }
    }
}

/// One model's EM fit.
#[derive(Debug, Clone, Serialize)]
pub struct ModelFit {
    /// Model.
    pub model: NeedleModelKind,
    /// Identified parameter (κ or 1/ℓ), 1/m.
    pub parameter: f64,
    /// `tr(Q_p)/3, tr(Q_h)/3, tr(Q_B)/3`, per second.
    pub q_block_traces: Vec<f64>,
    /// `tr(R)/n` per sensor (camera, field).
    pub r_traces: Vec<f64>,
    /// EM status.
    pub status: Outcome,
    /// Iterations.
    pub iterations: usize,
    /// Final log-likelihood.
    pub log_likelihood: Option<f64>,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// Both fits and the truth's closest approach to the singularity.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// Configuration.
    pub config: CompareSettings,
    /// Smallest |hᵀB| along the true trajectory.
    pub min_abs_h_dot_b: f64,
    /// Magnetic needle model fit.
    pub mnm: ModelFit,
    /// Bicycle needle model fit.
    pub binm: ModelFit,
}

/// True process noise of the comparison, per second: thesis Table 2.2's tr(Q_p)/3 and tr(Q_B)/3,
/// and a heading noise of 1e-5 (the simulated truth has no model mismatch).
const Q_P: f64 = 1.1e-7;
const Q_H: f64 = 1e-5;
const Q_B: f64 = 7.3e-9;
/// Camera and field noise (Table 2.2's R_p and R_B).
const R_P: f64 = 2.7e-9;
const R_B: f64 = 5.6e-12;

/// Runs the comparison.
///
/// # Errors
/// [`StudyError`] for invalid settings or a failed simulation; EM failures (including the bicycle
/// model's singularity) are statuses in the report.
///
/// # Example
/// ```no_run
/// let r = steer_apps::thesis::run_compare(&Default::default())?;
/// assert!(r.binm.q_block_traces[1] > r.mnm.q_block_traces[1]);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_compare(cfg: &CompareSettings) -> Result<CompareReport, StudyError> {
    if !(cfg.camera_hz > 0.0 && cfg.field_hz >= cfg.camera_hz && cfg.kappa_true > 0.0) {
        return Err(StudyError::Config(
            "need 0 < camera rate ≤ field rate and κ > 0".into(),
        ));
    }
    let duration = 27.0;
    let dt = 1.0 / cfg.field_hz;
    let steps = (duration * cfg.field_hz).round() as usize + 1;
    let every_camera = (cfg.field_hz / cfg.camera_hz).round().max(1.0) as usize;
    let inputs = constant_turn(0.002, duration + dt, dt, cfg.trajectory.field_rate())?;
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    let q = SMatrix::<f64, 9, 9>::from_diagonal(&SVector::from([
        Q_P, Q_P, Q_P, Q_H, Q_H, Q_H, Q_B, Q_B, Q_B,
    ]));
    let sensors = [
        SensorPlan::CameraXY {
            every: every_camera,
            variance: R_P,
        },
        SensorPlan::Field {
            every: 1,
            variance: R_B,
        },
    ];
    let data = simulate_needle_data(
        &x0,
        cfg.kappa_true,
        &inputs,
        dt,
        steps,
        &q,
        &sensors,
        cfg.seed,
    )?;
    let min_abs_h_dot_b = data
        .truth
        .states
        .iter()
        .map(|s| (s[3] * s[6] + s[4] * s[7] + s[5] * s[8]).abs())
        .fold(f64::INFINITY, f64::min);
    Ok(CompareReport {
        config: *cfg,
        min_abs_h_dot_b,
        mnm: fit(
            MagneticNeedle::default(),
            NeedleModelKind::Mnm,
            cfg.kappa_true * 1.5,
            &data,
            &x0,
        )?,
        binm: fit(
            BicycleNeedle::default(),
            NeedleModelKind::Binm,
            cfg.kappa_true * 1.5,
            &data,
            &x0,
        )?,
    })
}

fn fit<P>(
    plant: P,
    kind: NeedleModelKind,
    guess: f64,
    data: &NeedleData,
    x0: &SVector<f64, 9>,
) -> Result<ModelFit, StudyError>
where
    P: Plant<9, 4, 1> + Copy + Send + Sync + 'static,
{
    let q_guess = SMatrix::<f64, 9, 9>::from_diagonal(&SVector::from([
        1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-7, 1e-7, 1e-7,
    ]));
    let model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([guess]),
        ProcessNoise::PerSecond(q_guess),
    )?
    .with_sensor(
        SensorModel::<_, 2>::new("camera", PositionCameraXY),
        DMatrix::identity(2, 2) * 1e-8,
    )?
    .with_sensor(
        SensorModel::<_, 3>::new("field", FieldSensor),
        DMatrix::identity(3, 3) * 1e-10,
    )?;
    let prior = Gaussian::new(*x0, SMatrix::<f64, 9, 9>::identity() * 1e-6).map_err(|source| {
        steer_observers::EstimationError::Covariance {
            what: "prior",
            source,
        }
    })?;
    let settings = EmSettings {
        max_iterations: 100,
        tolerance: 1e-4,
        q_structure: Structure::BlockScalar(3),
        r_structure: Structure::Scalar,
        ..EmSettings::default()
    }
    .with_r_floor("camera", 2.5e-9);
    let start = Instant::now();
    let problem = EstimationProblem::new(&model, prior, 0.0, &data.inputs, &data.log)?
        .with_parameter_prior(SMatrix::<f64, 1, 1>::new(guess * guess))?;
    let em = identify(&problem, &settings)?;
    let q_block_traces = (0..3)
        .map(|b| (0..3).map(|i| em.q[(3 * b + i, 3 * b + i)]).sum::<f64>() / 3.0)
        .collect();
    Ok(ModelFit {
        model: kind,
        parameter: em.params[0],
        q_block_traces,
        r_traces: em
            .r
            .iter()
            .map(|(_, m)| m.trace() / m.nrows() as f64)
            .collect(),
        iterations: em.history.len(),
        log_likelihood: em.history.last().map(|h| h.log_likelihood),
        status: em.outcome,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}
