//! Recorded data: the single-file CSV schema (`t [s]`, `input.*` columns, sensor columns),
//! `needle simulate` (writes it) and `needle identify --data` (reads it).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use nalgebra::{SMatrix, SVector};
use steer::apps::recorded::{
    RECORDED_INPUT, RecordedData, RecordedFitSettings, RecordedLimits, fit_recorded_with_progress,
};
use steer::apps::thesis::{SensorPlan, constant_turn, s_turn, simulate_needle_data};
use steer::framework::Plant;
use steer::framework::measurement_log::{MeasurementLog, SensorChannel};
use steer::plants::MagneticNeedle;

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
    steer_cli::output::check_outputs(
        &[
            ("--out", Some(args.out.as_path()), false),
            ("--truth", args.truth.as_deref(), false),
        ],
        &[],
    )?;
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
        RECORDED_INPUT,
        &MagneticNeedle::default().inputs(),
    )];
    channels.extend(data.log.channels().iter().cloned());
    let mut merged = MeasurementLog::new(channels)?;
    let mut records = data.log.records().iter().peekable();
    for (t, u) in inputs
        .times()
        .iter()
        .zip(inputs.values())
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
    note!(
        "needle simulate: {:?}, {} samples over {duration} s ({} measurement records), wrote {}",
        args.trajectory,
        data.truth.len(),
        data.log.records().len(),
        args.out.display()
    );
    Ok(())
}

/// `needle identify --data`: reads and checks the file, fits it, reports.
pub(crate) fn identify(
    path: &Path,
    settings: &RecordedFitSettings,
    json_out: Option<&PathBuf>,
) -> anyhow::Result<()> {
    settings.validate()?;
    let data = RecordedData::load(path, &RecordedLimits::default())?;
    for c in &data.conversions {
        note!(
            "needle identify: {} converted to {} (× {})",
            c.column,
            if c.to.is_empty() {
                "a unit direction"
            } else {
                &c.to
            },
            c.factor
        );
    }
    let start = Instant::now();
    let (bar, progress) = crate::identify::em_bar(
        &format!(
            "EM on {} measurement rows of {}",
            data.log.records().len(),
            path.display()
        ),
        settings.max_iterations,
    );
    let fit = fit_recorded_with_progress(&data, settings, &progress);
    bar.finish_and_clear();
    let fit = fit?;
    let report = fit.to_json(settings.model, path, start.elapsed().as_secs_f64())?;
    note!(
        "needle identify --data {}: {:?}, {} = {}, status {}, {} iterations",
        path.display(),
        settings.model,
        fit.parameter_name,
        fit.parameter,
        report["status"]["status"].as_str().unwrap_or("unknown"),
        fit.iterations
    );
    if let Some(target) = json_out {
        crate::write_json(target, &report)?;
    }
    Ok(())
}
