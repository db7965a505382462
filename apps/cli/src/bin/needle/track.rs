//! `needle track`: closed-loop Lyapunov steering on the thesis's scenarios.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use nalgebra::SVector;
use steer::adapters::JsonLinesLog;
use steer::apps::StudyError;
use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track_path, run_track_recorded};
use steer::controllers::LyapunovLaw;
use steer::controllers::paths::Path;

/// Control law names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum LawArg {
    /// Thesis-literal Cases 1–4.
    Literal,
    /// Blended Cases 1/2 (default).
    Blended,
}

/// Options of `needle track`.
#[derive(Debug, Args)]
pub(crate) struct TrackArgs {
    /// Scenario (`planned` needs --path).
    #[arg(long, default_value = "cube", value_parser = steer_cli::choices::named::<TrackTrajectory>())]
    trajectory: TrackTrajectory,
    /// Add process noise (thesis Table 2.2) and camera noise (0.052 mm).
    #[arg(long)]
    noise: bool,
    /// Saturate v to [0, 5.6] mm/s and each field axis to ±43 mT.
    #[arg(long)]
    saturate: bool,
    /// Control law.
    #[arg(long, value_enum, default_value = "blended")]
    law: LawArg,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Length scale ℓ of the gains, m.
    #[arg(long, default_value_t = 0.03)]
    length_scale: f64,
    /// const_v of the gains (γ_v = const_v ℓ²/T).
    #[arg(long, default_value_t = 5.0)]
    const_v: f64,
    /// const_B of the gains (γ_B = const_B/T).
    #[arg(long, default_value_t = 300.0)]
    const_b: f64,
    /// Scale of the Table 2.2 process noise used with --noise (truth and filter).
    #[arg(long, default_value_t = 1.0)]
    process_noise_scale: f64,
    /// Follow a path planned by `needle plan` (its JSON) instead of a scenario; the needle
    /// starts at the plan's entry along its insertion direction.
    #[arg(long, conflicts_with = "trajectory")]
    path: Option<PathBuf>,
    /// Track a path that breaks the needle's curvature or wire-angle limit instead of refusing
    /// it; the violation is in the JSON's `feasibility`.
    #[arg(long)]
    allow_infeasible: bool,
    /// Drive the field through this eMNS (MPEM calibration, 8 coils): the scenario is placed in
    /// its calibrated box and cut where it leaves it, and also run with a uniform field.
    #[arg(long, conflicts_with = "path")]
    pub(crate) emns: Option<PathBuf>,
    /// Largest current per coil with --emns, A.
    #[arg(long, default_value_t = 60.0)]
    max_current: f64,
    /// Drive a rig over OpenIGTLink (a TOML rig file: link, tracker, field device, speed-up;
    /// `rig-sim` serves a simulated one) instead of the in-process simulation.
    #[arg(long, conflicts_with_all = ["emns", "log"])]
    pub(crate) rig: Option<PathBuf>,
    /// With --rig, show the run in 3D Slicer: its OpenIGTLinkIF server's address (e.g.
    /// 127.0.0.1:18945) gets the path, the estimated tip (`SteerTip`) and the target.
    #[arg(long, requires = "rig")]
    pub(crate) slicer: Option<std::net::SocketAddr>,
    /// Write the run's log here as JSON lines (every control step with its command and record,
    /// every camera reading), for `needle replay`.
    #[arg(long, conflicts_with = "emns")]
    pub(crate) log: Option<PathBuf>,
    /// Write the JSON report here (`-` = stdout; the per-step samples are included).
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
    /// Write a PNG plot (target vs actual path, error vs time).
    #[arg(long)]
    pub(crate) plot: Option<PathBuf>,
}

/// The configuration the options describe.
pub(crate) fn config(args: &TrackArgs) -> anyhow::Result<TrackSettings> {
    let cfg = TrackSettings {
        noise: args.noise,
        saturate: args.saturate,
        law: match args.law {
            LawArg::Literal => LyapunovLaw::Literal,
            LawArg::Blended => LyapunovLaw::Blended,
        },
        seed: args.seed,
        length_scale: args.length_scale,
        const_v: args.const_v,
        const_b: args.const_b,
        process_noise_scale: args.process_noise_scale,
        allow_infeasible: args.allow_infeasible,
        ..TrackSettings::new(if args.path.is_some() {
            TrackTrajectory::Planned
        } else {
            args.trajectory
        })
    };
    if args.path.is_none() && args.trajectory == TrackTrajectory::Planned {
        anyhow::bail!("--trajectory planned needs --path PLAN.json (written by `needle plan`)");
    }
    Ok(cfg)
}

/// The path to follow and the needle's start `[p; h]`: the plan's, or the scenario's.
pub(crate) fn path_and_start(
    args: &TrackArgs,
    cfg: &TrackSettings,
) -> anyhow::Result<(Box<dyn Path>, SVector<f64, 6>)> {
    Ok(match &args.path {
        Some(file) => {
            let plan = crate::plan::read_plan(file)?;
            let (p, h) = (plan.entry_m, plan.direction);
            (
                Box::new(plan.path()?),
                SVector::from([p[0], p[1], p[2], h[0], h[1], h[2]]),
            )
        }
        None => {
            let path = cfg.trajectory.path()?;
            let x0 = cfg.trajectory.start_state(path.as_ref());
            (path, x0)
        }
    })
}

pub(crate) fn run(args: &TrackArgs) -> anyhow::Result<()> {
    let inputs: Vec<&std::path::Path> = args
        .path
        .iter()
        .chain(&args.emns)
        .chain(&args.rig)
        .map(PathBuf::as_path)
        .collect();
    steer_cli::output::check_outputs(
        &[
            ("--json", args.json.as_deref(), true),
            ("--plot", args.plot.as_deref(), false),
            ("--log", args.log.as_deref(), false),
        ],
        &inputs,
    )?;
    let cfg = config(args)?;
    if let Some(file) = &args.emns {
        return emns(args, &cfg, file);
    }
    let hint = "run with --allow-infeasible to track it anyway";
    if let Some(file) = &args.rig {
        let rig = steer::apps::rig::RigFile::load(file)?;
        let (path, x0) = match (&rig.emns, &args.path) {
            // the rig simulator places its needle in the coils' box the same way
            (Some(_), None) => steer::apps::rig::needle_rig_scenario(&rig, cfg.trajectory)?,
            (Some(_), Some(_)) => anyhow::bail!(
                "--path: a planned path on an eMNS rig must lie in its calibrated box; plan it there and use a rig file without [emns]"
            ),
            (None, _) => path_and_start(args, &cfg)?,
        };
        let r = steer_cli::output::rig_run(
            steer::apps::rig::run_track_rig(&cfg, path.as_ref(), x0, &rig, args.slicer),
            args.json.as_deref(),
        )?;
        note!(
            "needle track {} over the rig at {}: average error {:.3} mm, final {:.3} mm (true tip from {})\n  \
             {} control steps ({} late), {} camera readings ({} rejected, {} refused on the link), {:.2} s wall",
            cfg.trajectory.name(),
            rig.link_description(),
            r.avg_error_mm.unwrap_or(f64::NAN),
            r.final_error_mm.unwrap_or(f64::NAN),
            if rig.ros2.is_some() {
                rig.ros2.as_ref().map_or("", |r| r.topics.true_tip.as_str())
            } else {
                steer::apps::rig::TRUE_TIP_DEVICE
            },
            r.control_steps,
            r.late_steps,
            r.camera_readings,
            r.rejected_readings,
            r.refused_samples,
            r.wall_seconds
        );
        if let Some(target) = &args.json {
            crate::write_json(target, &steer::apps::report_json(&r)?)?;
        }
        return Ok(());
    }
    let (path, x0) = path_and_start(args, &cfg)?;
    let r = match &args.log {
        Some(file) => {
            let out = std::fs::File::create(file)
                .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
            let mut log = JsonLinesLog::new(std::io::BufWriter::new(out));
            run_track_recorded(&cfg, path.as_ref(), x0, &mut log)
        }
        None => run_track_path(&cfg, path.as_ref(), x0),
    }
    .map_err(|e| match e {
        StudyError::Infeasible(_) => anyhow::anyhow!("{e}; {hint}"),
        other => other.into(),
    })?;
    if let Some(v) = r.feasibility.violation() {
        note!("warning: tracking an infeasible path: {v}");
    }
    let opt = |v: Option<f64>| v.map_or_else(|| "never".to_string(), |v| format!("{v:.3}"));
    note!(
        "needle track {} (noise {}, saturation {}, {:?}): T = {:.0} s over {:.1} mm\n  \
         average error {:.3} mm, converged average {} mm, final {:.3} mm, max after convergence {} mm (converged at {} s)\n  \
         cases {:?}, {} control steps, {} clipped commands, {:.2} s wall",
        cfg.trajectory.name(),
        cfg.noise,
        cfg.saturate,
        cfg.law,
        r.duration_s,
        r.path_length_m * 1e3,
        r.avg_error_mm,
        opt(r.converged_avg_error_mm),
        r.final_error_mm,
        opt(r.max_error_mm),
        opt(r.converged_at_s),
        r.case_counts,
        r.control_steps,
        r.clipped_commands,
        r.wall_seconds
    );
    // the JSON first: a plot that fails must not lose the results
    if let Some(target) = &args.json {
        crate::write_json(target, &steer::apps::report_json(&r)?)?;
    }
    if let Some(path) = &args.plot {
        crate::plot::track(path, &r)?;
    }
    Ok(())
}

fn emns(args: &TrackArgs, cfg: &TrackSettings, file: &std::path::Path) -> anyhow::Result<()> {
    let calibration = steer::adapters::emns::Calibration::load(file)?;
    let settings = steer::apps::coils::EmnsSettings {
        max_current_a: args.max_current,
        ..steer::apps::coils::EmnsSettings::default()
    };
    let r = steer::apps::coils::run_track_emns(cfg, &calibration, &settings)?;
    note!(
        "needle track {} through {} (noise {}, saturation {}): {:.1} of {:.1} mm tracked from ({:.1}, {:.1}, {:.1}) mm\n  \
         average error {:.3} mm (uniform field {:.3}), final {:.3} mm (uniform {:.3})\n  \
         currents peak {:.2} A, RMS {:.2} A; power mean {:.1} W, peak {:.1} W; {} of {} field commands saturated, {} speeds clipped\n  \
         field error mean {:.3} mT, max {:.3} mT; gradient force on the tip mean {:.3} mN, max {:.3} mN; peak coil {:.1} °C",
        cfg.trajectory.name(),
        r.system_name,
        cfg.noise,
        cfg.saturate,
        r.tracked_length_m * 1e3,
        r.scenario_length_m * 1e3,
        r.start_m[0] * 1e3,
        r.start_m[1] * 1e3,
        r.start_m[2] * 1e3,
        r.emns.avg_error_mm,
        r.uniform.avg_error_mm,
        r.emns.final_error_mm,
        r.uniform.final_error_mm,
        r.peak_current_a,
        r.rms_current_a,
        r.mean_power_w,
        r.peak_power_w,
        r.saturated_commands,
        r.commands,
        r.clipped_speeds,
        r.mean_field_error_t * 1e3,
        r.max_field_error_t * 1e3,
        r.mean_force_n * 1e3,
        r.max_force_n * 1e3,
        r.peak_temperature_c,
    );
    // the JSON first: a plot that fails must not lose the results
    if let Some(target) = &args.json {
        crate::write_json(target, &steer::apps::report_json(&r)?)?;
    }
    if let Some(path) = &args.plot {
        crate::plot::track(path, &r.emns)?;
    }
    Ok(())
}
