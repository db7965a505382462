//! `needle demo`: an S-turn insertion of the magnetic needle model (thesis Chapter 2, T1-like).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use serde_json::json;
use steer::framework::nalgebra::SVector;
use steer::framework::{
    AdaptiveMethod, AdaptiveSettings, DiscretePlant, Discretized, InputSchedule, Plant, Rk4,
    Trajectory, simulate,
};
use steer::plants::MagneticNeedle;

/// Options of `needle demo`.
#[derive(Debug, Args)]
pub(crate) struct DemoArgs {
    /// Output folder for the CSV files, the plot and the JSON summary.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Also write the JSON summary here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Curvature gain κ of the magnetic needle model, 1/m (thesis default 10).
    #[arg(long, default_value_t = 10.0)]
    kappa: f64,
    /// Peak field angular rate of the S-turn, rad/s.
    #[arg(long, default_value_t = 0.25)]
    omega_peak: f64,
    /// Skip the PNG plot.
    #[arg(long)]
    no_plot: bool,
}

/// Insertion speed of the thesis's trajectories: 2 mm/s.
const SPEED: f64 = 0.002;
/// Duration of the thesis's trajectories: 27 s.
const DURATION: f64 = 27.0;
/// Input update rate (zero-order hold), Hz.
const INPUT_RATE: f64 = 10.0;
/// Output sample interval, s.
const SAMPLE_DT: f64 = 0.1;

/// The S-turn field schedule: ω_z(t) = ω₀ cos(2π t / T), so the field swings to one side and then
/// to the other (field angle ω₀T/2π · sin(2πt/T)), held over each input period (zero-order hold).
fn s_turn_inputs(omega_peak: f64) -> anyhow::Result<InputSchedule<4>> {
    let mut u = InputSchedule::new();
    let n = (DURATION * INPUT_RATE).round() as usize;
    for k in 0..n {
        let t = k as f64 / INPUT_RATE;
        let mid = t + 0.5 / INPUT_RATE;
        let omega = omega_peak * (2.0 * std::f64::consts::PI * mid / DURATION).cos();
        u.push(t, SVector::from([SPEED, 0.0, 0.0, omega]))?;
    }
    Ok(u)
}

fn angle_from_down_deg(x: f64, y: f64) -> f64 {
    // angle of (x, y) measured from −y, positive toward +x
    x.atan2(-y).to_degrees()
}

pub(crate) fn run(args: &DemoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.kappa.is_finite() && args.kappa > 0.0,
        "--kappa must be a positive number of 1/m"
    );
    anyhow::ensure!(args.omega_peak.is_finite(), "--omega-peak must be finite");
    let plant = MagneticNeedle::default();
    let kappa = SVector::from([args.kappa]);
    // top-centre, heading −y, field along the heading (thesis §1.11)
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    let inputs = s_turn_inputs(args.omega_peak)?;
    let samples: Vec<f64> = (0..=(DURATION / SAMPLE_DT).round() as usize)
        .map(|k| k as f64 * SAMPLE_DT)
        .collect();

    let start = Instant::now();
    let settings = AdaptiveSettings::new(1e-10, 1e-12)?;
    let (truth, stats) = simulate(
        AdaptiveMethod::Dop853,
        &plant,
        &x0,
        &inputs,
        &kappa,
        &samples,
        &settings,
    )
    .context("truth simulation (adaptive DOP853)")?;
    let truth_seconds = start.elapsed().as_secs_f64();

    // the same insertion with the fixed-step RK4 map the estimators propagate
    let start = Instant::now();
    let discrete = Discretized::new(plant, Rk4);
    let mut rk4 = Trajectory::new();
    let mut x = x0;
    rk4.push(samples[0], x)?;
    for w in samples.windows(2) {
        let u = inputs.at(w[0])?;
        x = discrete.transition(&x, &u, &kappa, w[0], w[1] - w[0])?;
        rk4.push(w[1], x)?;
    }
    let rk4_seconds = start.elapsed().as_secs_f64();
    let max_rk4_gap_mm = truth
        .states
        .iter()
        .zip(&rk4.states)
        .map(|(a, b)| (a.fixed_rows::<3>(0) - b.fixed_rows::<3>(0)).norm() * 1e3)
        .fold(0.0, f64::max);

    let last = truth.states.last().copied().unwrap_or(x0);
    let max_lateral_mm = truth
        .states
        .iter()
        .map(|s| s[0].abs() * 1e3)
        .fold(0.0, f64::max);
    let max_norm_drift = truth
        .states
        .iter()
        .map(|s| {
            (s.fixed_rows::<3>(3).norm() - 1.0)
                .abs()
                .max((s.fixed_rows::<3>(6).norm() - 1.0).abs())
        })
        .fold(0.0, f64::max);
    let path_length_mm = truth
        .states
        .windows(2)
        .map(|w| (w[1].fixed_rows::<3>(0) - w[0].fixed_rows::<3>(0)).norm() * 1e3)
        .sum::<f64>();

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let traj_csv = args.out.join("needle_s_turn.csv");
    let input_csv = args.out.join("needle_s_turn_inputs.csv");
    truth.save_csv(&traj_csv, &plant.states())?;
    let mut file = std::fs::File::create(&input_csv)
        .with_context(|| format!("creating {}", input_csv.display()))?;
    inputs.write_csv(&mut file, &plant.inputs())?;
    let png = args.out.join("needle_s_turn.png");
    if !args.no_plot {
        crate::plot::s_turn(&png, &truth, args.kappa).context("drawing the plot")?;
    }

    let summary = json!({
        "command": "demo",
        "model": "magnetic needle (thesis Eqs 2.5-2.7)",
        "kappa_per_m": args.kappa,
        "speed_mm_per_s": SPEED * 1e3,
        "duration_s": DURATION,
        "omega_peak_rad_per_s": args.omega_peak,
        "samples": truth.len(),
        "final_position_mm": [last[0] * 1e3, last[1] * 1e3, last[2] * 1e3],
        "final_heading_deg_from_down": angle_from_down_deg(last[3], last[4]),
        "final_field_deg_from_down": angle_from_down_deg(last[6], last[7]),
        "max_lateral_deviation_mm": max_lateral_mm,
        "path_length_mm": path_length_mm,
        "max_unit_norm_drift": max_norm_drift,
        "max_rk4_vs_dop853_position_gap_mm": max_rk4_gap_mm,
        "truth": {"method": "dop853 adaptive", "rtol": 1e-10, "accepted_steps": stats.accepted,
                  "rejected_steps": stats.rejected, "evaluations": stats.evaluations,
                  "wall_seconds": truth_seconds},
        "rk4_wall_seconds": rk4_seconds,
        "files": {
            "trajectory_csv": traj_csv,
            "inputs_csv": input_csv,
            "plot_png": if args.no_plot { serde_json::Value::Null } else { json!(png) },
        },
    });
    note!(
        "needle demo: S-turn insertion, κ = {} 1/m, {} mm/s for {} s\n  \
         final tip position ({:.3}, {:.3}, {:.3}) mm, max lateral deviation {:.3} mm, path {:.2} mm\n  \
         heading {:.2}° and field {:.2}° from −y at the end; |h|,|B| within {:.1e} of 1\n  \
         DOP853 truth: {} steps ({} rejected) in {:.2} ms; RK4 at {} s differs by ≤ {:.2e} mm\n  \
         wrote {} , {}{}",
        args.kappa,
        SPEED * 1e3,
        DURATION,
        last[0] * 1e3,
        last[1] * 1e3,
        last[2] * 1e3,
        max_lateral_mm,
        path_length_mm,
        angle_from_down_deg(last[3], last[4]),
        angle_from_down_deg(last[6], last[7]),
        max_norm_drift,
        stats.accepted,
        stats.rejected,
        truth_seconds * 1e3,
        SAMPLE_DT,
        max_rk4_gap_mm,
        traj_csv.display(),
        input_csv.display(),
        if args.no_plot {
            String::new()
        } else {
            format!(", {}", png.display())
        },
    );
    // closed loop: Lyapunov steering of the tip needle along the cube, EKF in the loop
    let mut summary = summary;
    let mut cube_runs = Vec::new();
    for (noise, saturate) in [(false, false), (true, true)] {
        let cfg = steer::apps::needle::TrackSettings {
            noise,
            saturate,
            ..steer::apps::needle::TrackSettings::new(steer::apps::needle::TrackTrajectory::Cube)
        };
        let r = steer::apps::needle::run_track(&cfg).context("closed-loop cube")?;
        let name = if noise {
            "cube_noise_saturation"
        } else {
            "cube_ideal"
        };
        let png = args.out.join(format!("{name}.png"));
        if !args.no_plot {
            crate::plot::track(&png, &r)?;
        }
        note!(
            "  closed loop, cube ({}): average error {:.3} mm, converged average {} mm, final {:.3} mm",
            if noise {
                "noise + saturation"
            } else {
                "no noise, no saturation"
            },
            r.avg_error_mm,
            r.converged_avg_error_mm
                .map_or_else(|| "-".into(), |v| format!("{v:.3}")),
            r.final_error_mm
        );
        cube_runs.push(json!({
            "name": name,
            "avg_error_mm": r.avg_error_mm,
            "converged_avg_error_mm": r.converged_avg_error_mm,
            "final_error_mm": r.final_error_mm,
            "max_error_mm": r.max_error_mm,
            "case_counts": r.case_counts,
            "plot_png": if args.no_plot { serde_json::Value::Null } else { json!(png) },
        }));
    }
    summary["closed_loop_cube"] = json!(cube_runs);
    crate::write_json(&args.out.join("summary.json"), &summary)?;
    if let Some(target) = &args.json {
        crate::write_json(target, &summary)?;
    }
    Ok(())
}
