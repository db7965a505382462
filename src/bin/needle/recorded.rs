//! Recorded data: the single-file CSV schema (`t [s]`, `input.*` columns, sensor columns),
//! `needle simulate` (writes it) and `needle identify --data` (reads it).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use nalgebra::{DMatrix, SMatrix, SVector};
use serde_json::json;
use steer::framework::measurements::{MeasurementLog, SensorChannel};
use steer::framework::{Discretized, Gaussian, InputSchedule, Plant, Rk4};
use steer::observers::{
    EmSettings, EstimationProblem, ProcessNoise, SensorModel, StateSpaceModel, Structure,
    identify as em_identify,
};
use steer::plants::{BicycleNeedle, FieldSensor, FullState, MagneticNeedle, PositionCameraXY};
use steer::studies::{NeedleModelKind, SensorPlan, constant_turn, s_turn, simulate_needle_data};

/// The name of the pseudo-sensor that carries the inputs in the CSV.
const INPUT: &str = "input";

/// Trajectories `needle simulate` can produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum SimTrajectory {
    /// S-turn (thesis T1-like).
    STurn,
    /// Constant turn (T2).
    T2,
    /// Turn the needle cannot follow, crossing hᵀB = 0 (T2-naive).
    T2Naive,
}

/// Sensor sets `needle simulate` can produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum SimSensors {
    /// Identity measurement of all 9 states (Table 2.1).
    State,
    /// Overhead camera xy at 6 Hz and field sensor at 18 Hz (the thesis's rig).
    CameraField,
}

/// Options of `needle simulate`.
#[derive(Debug, Args)]
pub(crate) struct SimulateArgs {
    /// Trajectory.
    #[arg(long, value_enum, default_value = "s-turn")]
    trajectory: SimTrajectory,
    /// Sensors.
    #[arg(long, value_enum, default_value = "camera-field")]
    sensors: SimSensors,
    /// True κ, 1/m.
    #[arg(long, default_value_t = 10.0)]
    kappa: f64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output CSV (inputs and measurements).
    #[arg(long)]
    out: PathBuf,
    /// Also write the true states here (trajectory CSV).
    #[arg(long)]
    truth: Option<PathBuf>,
}

pub(crate) fn simulate(args: &SimulateArgs) -> anyhow::Result<()> {
    let (duration, dt): (f64, f64) = (27.0, 1.0 / 18.0);
    let steps = (duration / dt).round() as usize + 1;
    let inputs = match args.trajectory {
        SimTrajectory::STurn => s_turn(0.002, duration + dt, dt, 0.25)?,
        SimTrajectory::T2 => constant_turn(0.002, duration + dt, dt, 0.05)?,
        SimTrajectory::T2Naive => constant_turn(0.002, duration + dt, dt, 0.1)?,
    };
    let (q, sensors) = match args.sensors {
        SimSensors::State => (
            SMatrix::<f64, 9, 9>::identity() * 5e-7,
            vec![SensorPlan::FullState {
                every: 1,
                variance: 5e-7,
            }],
        ),
        SimSensors::CameraField => (
            SMatrix::<f64, 9, 9>::from_diagonal(&SVector::from([
                1.1e-7, 1.1e-7, 1.1e-7, 1e-5, 1e-5, 1e-5, 7.3e-9, 7.3e-9, 7.3e-9,
            ])),
            vec![
                SensorPlan::CameraXY {
                    every: 3,
                    variance: 2.7e-9,
                },
                SensorPlan::Field {
                    every: 1,
                    variance: 5.6e-12,
                },
            ],
        ),
    };
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    let data = simulate_needle_data(&x0, args.kappa, &inputs, dt, steps, &q, &sensors, args.seed)?;
    // merge inputs and measurements into one log, in time order
    let mut channels = vec![SensorChannel::new(
        INPUT,
        &MagneticNeedle::default().inputs(),
    )];
    channels.extend(data.log.channels.iter().cloned());
    let mut merged = MeasurementLog::new(channels);
    let mut records = data.log.records.iter().peekable();
    for (t, u) in inputs
        .times
        .iter()
        .zip(&inputs.values)
        .filter(|(t, _)| **t <= data.truth.times.last().copied().unwrap_or(0.0))
    {
        while let Some(r) = records.next_if(|r| r.t < *t) {
            merged.push(r.t, r.sensor + 1, r.value.clone())?;
        }
        merged.push(*t, 0, u.iter().copied().collect())?;
    }
    for r in records {
        merged.push(r.t, r.sensor + 1, r.value.clone())?;
    }
    merged.save_csv(&args.out)?;
    if let Some(path) = &args.truth {
        data.truth
            .save_csv(path, &MagneticNeedle::default().states())?;
    }
    eprintln!(
        "needle simulate: {:?}, {} samples over {duration} s ({} measurement records), wrote {}",
        args.trajectory,
        data.truth.len(),
        data.log.records.len(),
        args.out.display()
    );
    Ok(())
}

/// Splits a recorded log into the inputs and the measurements.
fn split(log: MeasurementLog, file: &Path) -> anyhow::Result<(InputSchedule<4>, MeasurementLog)> {
    let input = log
        .channels
        .iter()
        .position(|c| c.name == INPUT)
        .with_context(|| {
            format!(
                "{}: no `input.*` columns (v [m/s], wx, wy, wz [rad/s])",
                file.display()
            )
        })?;
    if log.channels[input].dimension() != 4 {
        bail!(
            "{}: the input has {} columns, the needle models need 4 (v, wx, wy, wz)",
            file.display(),
            log.channels[input].dimension()
        );
    }
    let mut inputs = InputSchedule::new();
    let channels: Vec<SensorChannel> = log
        .channels
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != input)
        .map(|(_, c)| c.clone())
        .collect();
    let mut out = MeasurementLog::new(channels);
    for r in log.records {
        if r.sensor == input {
            inputs.push(r.t, SVector::from_iterator(r.value.iter().copied()))?;
        } else {
            let idx = if r.sensor > input {
                r.sensor - 1
            } else {
                r.sensor
            };
            out.push(r.t, idx, r.value)?;
        }
    }
    Ok((inputs, out))
}

pub(crate) fn identify(
    path: &Path,
    kind: NeedleModelKind,
    guess: f64,
    max_iterations: usize,
    json_out: Option<&PathBuf>,
) -> anyhow::Result<()> {
    let log = MeasurementLog::load_csv(path)?;
    let (inputs, log) = split(log, path)?;
    let start = Instant::now();
    let report = match kind {
        NeedleModelKind::Mnm => fit(
            MagneticNeedle::default(),
            kind,
            &inputs,
            &log,
            guess,
            max_iterations,
            path,
        )?,
        NeedleModelKind::Binm => fit(
            BicycleNeedle::default(),
            kind,
            &inputs,
            &log,
            guess,
            max_iterations,
            path,
        )?,
    };
    let mut report = report;
    report["wall_seconds"] = json!(start.elapsed().as_secs_f64());
    report["model"] = json!(kind);
    report["data"] = json!(path);
    eprintln!(
        "needle identify --data {}: {:?}, {} = {}, status {}, {} iterations",
        path.display(),
        kind,
        kind.parameter_name(),
        report["parameter"],
        report["status"]["status"].as_str().unwrap_or("unknown"),
        report["iterations"]
    );
    if let Some(target) = json_out {
        crate::write_json(target, &report)?;
    }
    Ok(())
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn fit<P>(
    plant: P,
    kind: NeedleModelKind,
    inputs: &InputSchedule<4>,
    log: &MeasurementLog,
    guess: f64,
    max_iterations: usize,
    file: &Path,
) -> anyhow::Result<serde_json::Value>
where
    P: Plant<9, 4, 1> + Copy + Send + Sync + 'static,
{
    let q_guess = SMatrix::<f64, 9, 9>::from_diagonal(&SVector::from([
        1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-4, 1e-7, 1e-7, 1e-7,
    ]));
    let mut model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([guess]),
        ProcessNoise::PerSecond(q_guess),
    )?;
    let mut settings = EmSettings {
        max_iterations,
        q_structure: Structure::BlockScalar(3),
        r_structure: Structure::Scalar,
        ..EmSettings::default()
    };
    let first = |name: &str| {
        log.sensor_index(name)
            .ok()
            .and_then(|j| log.records.iter().find(|r| r.sensor == j))
    };
    let mut x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    for c in &log.channels {
        model = match (c.name.as_str(), c.dimension()) {
            ("state", 9) => model.with_sensor(
                SensorModel::<_, 9>::new(
                    "state",
                    FullState::new(MagneticNeedle::default().states()),
                ),
                DMatrix::identity(9, 9) * 1e-6,
            )?,
            ("camera", 2) => {
                settings = settings.with_r_floor("camera", 2.5e-9);
                model.with_sensor(
                    SensorModel::<_, 2>::new("camera", PositionCameraXY),
                    DMatrix::identity(2, 2) * 1e-8,
                )?
            }
            ("field", 3) => model.with_sensor(
                SensorModel::<_, 3>::new("field", FieldSensor),
                DMatrix::identity(3, 3) * 1e-10,
            )?,
            (name, n) => bail!(
                "{}: sensor `{name}` with {n} outputs is not supported (state: 9, camera: px, py; field: Bx, By, Bz)",
                file.display()
            ),
        };
    }
    if let Some(r) = first("state") {
        x0 = SVector::from_iterator(r.value.iter().copied());
    } else {
        if let Some(r) = first("camera") {
            x0[0] = r.value[0];
            x0[1] = r.value[1];
        }
        if let Some(r) = first("field") {
            // the tip starts aligned with the field (no steering torque at insertion)
            for i in 0..3 {
                x0[3 + i] = r.value[i];
                x0[6 + i] = r.value[i];
            }
        }
    }
    let prior = Gaussian::new(x0, SMatrix::<f64, 9, 9>::identity() * 1e-6)?;
    let t0 = inputs.times.first().copied().unwrap_or(0.0);
    let problem = EstimationProblem::new(&model, inputs, log, t0, prior)?
        .with_parameter_prior(SMatrix::<f64, 1, 1>::new(guess * guess))?;
    let em = em_identify(&problem, &settings)?;
    let q = DMatrix::from_column_slice(9, 9, em.q.as_slice());
    Ok(json!({
        "parameter": em.params[0],
        "parameter_name": kind.parameter_name(),
        "q_per_second": rows(&q),
        "q_block_traces": [(0..3).map(|i| q[(i, i)]).sum::<f64>() / 3.0, (3..6).map(|i| q[(i, i)]).sum::<f64>() / 3.0, (6..9).map(|i| q[(i, i)]).sum::<f64>() / 3.0],
        "r": em.r.iter().map(|(n, m)| json!({"sensor": n, "matrix": rows(m), "trace_over_n": m.trace() / m.nrows() as f64})).collect::<Vec<_>>(),
        "status": em.status,
        "iterations": em.history.len(),
        "log_likelihood": em.history.iter().map(|h| h.log_likelihood).collect::<Vec<_>>(),
        "parameter_history": em.history.iter().map(|h| h.params[0]).collect::<Vec<_>>(),
        "floors_applied": em.floors_applied,
    }))
}
