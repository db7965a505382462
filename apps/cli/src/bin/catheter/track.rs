//! `catheter track` and `catheter demo`: observed control of the catheter along the cube.

use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;
use serde_json::json;
use steer::apps::catheter::{CatheterTrackReport, CatheterTrackSettings, run_catheter_track};
use steer::apps::rig::{RigFile, catheter_rig_config, run_catheter_track_rig};

use steer_cli::font::register_font;
use steer_cli::output::write_json;

/// The reference trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TrajectoryArg {
    /// A 10 mm cube (every edge, three retraced) at 2 mm/s.
    Cube,
}

/// The disturbance form (docs/decisions/0009).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DisturbanceArg {
    /// A tip-position offset (σ_d = 1 mm/√s).
    Offset,
    /// A tip force (σ_d = 1 mN/√s).
    Force,
}

/// Options of `catheter track`.
#[derive(Debug, clap::Args)]
pub struct TrackArgs {
    /// Reference trajectory.
    #[arg(long, value_enum, default_value = "cube")]
    trajectory: TrajectoryArg,
    /// Open loop: no disturbance observer (the controller trusts its model).
    #[arg(long)]
    open_loop: bool,
    /// Camera-noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The disturbance observer's model: a tip-position offset, or a tip force.
    #[arg(long, value_enum, default_value = "offset")]
    disturbance: DisturbanceArg,
    /// Where to write the JSON report (`-` for stdout).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Where to write a PNG: target against tip (two projections) and error against time.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Drive the field through this eMNS (MPEM calibration): the catheter's base is placed so
    /// that the cube's centre is the calibrated box's centre; the gradient's pull on the tip
    /// magnet enters the rod as a tip force. Also runs the uniform field for comparison.
    #[arg(long)]
    emns: Option<PathBuf>,
    /// Largest current per coil with --emns, A.
    #[arg(long, default_value_t = 60.0)]
    max_current: f64,
    /// Drive a catheter rig over OpenIGTLink (a TOML rig file with `plant = "catheter"`: link,
    /// tracker or cameras, field device, eMNS, speed-up; `rig-sim` serves a simulated one)
    /// instead of the in-process simulation. The camera rate, limits and seed are the rig's.
    #[arg(long, conflicts_with_all = ["emns", "seed"])]
    rig: Option<PathBuf>,
}

/// Options of `catheter demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/catheter_demo")]
    out: PathBuf,
}

/// The cube run's JSON: the report's fields (checked finite), its trajectory, loop, disturbance
/// form, frame count and units.
fn report_json(r: &CatheterTrackReport) -> anyhow::Result<serde_json::Value> {
    Ok(r.to_json()?)
}

fn run(config: &CatheterTrackSettings) -> anyhow::Result<CatheterTrackReport> {
    let bar = steer_cli::progress::spinner(&format!(
        "catheter cube, {} loop",
        if config.closed_loop { "closed" } else { "open" }
    ));
    let r = run_catheter_track(config);
    bar.finish_and_clear();
    Ok(r?)
}

/// `catheter track`.
pub fn track(args: &TrackArgs) -> anyhow::Result<()> {
    let inputs: Vec<&Path> = args
        .emns
        .iter()
        .chain(&args.rig)
        .map(PathBuf::as_path)
        .collect();
    steer_cli::output::check_outputs(
        &[
            ("--json", args.json.as_deref(), true),
            ("--plot", args.plot.as_deref(), false),
        ],
        &inputs,
    )?;
    let TrajectoryArg::Cube = args.trajectory;
    let config = CatheterTrackSettings {
        closed_loop: !args.open_loop,
        seed: args.seed,
        disturbance: match args.disturbance {
            DisturbanceArg::Offset => steer::plants::catheter::Disturbance::TipOffset,
            DisturbanceArg::Force => steer::plants::catheter::Disturbance::TipForce,
        },
        ..CatheterTrackSettings::default()
    };
    if let Some(file) = &args.emns {
        return track_emns(args, &config, file);
    }
    if let Some(file) = &args.rig {
        return track_rig(args, &config, file);
    }
    let r = run(&config)?;
    note!(
        "catheter track (cube, {} loop): mean {:.3} mm, max {:.3} mm, final {:.3} mm; {:.3} ms per control update (thesis: 3.3 mm open loop, 0.33 mm closed loop)",
        if config.closed_loop { "closed" } else { "open" },
        r.mean_error_mm,
        r.max_error_mm,
        r.final_error_mm,
        r.mean_update_ms
    );
    match &args.json {
        Some(t) => write_json(t, &report_json(&r)?)?,
        None => steer_cli::output::print_stdout(&format!(
            "{}",
            json!({"mean_error_mm": r.mean_error_mm, "max_error_mm": r.max_error_mm,
                   "final_error_mm": r.final_error_mm, "mean_update_ms": r.mean_update_ms})
        ))?,
    }
    // after the JSON: a plot that fails must not lose the results
    if let Some(path) = &args.plot {
        plot(path, &[&r])?;
    }
    Ok(())
}

/// `catheter track --rig`: the same loop against a rig over OpenIGTLink.
fn track_rig(args: &TrackArgs, base: &CatheterTrackSettings, file: &Path) -> anyhow::Result<()> {
    let rig = RigFile::load(file)?;
    let config = CatheterTrackSettings {
        closed_loop: base.closed_loop,
        disturbance: base.disturbance,
        ..catheter_rig_config(&rig)
    };
    note!(
        "catheter track: driving the rig at {} for {:.0} s of cube ({}× real time)",
        rig.link_description(),
        config.duration_s(),
        rig.simulation.speed_up
    );
    let r =
        steer_cli::output::rig_run(run_catheter_track_rig(&config, &rig), args.json.as_deref())?;
    let error = |v: f64| {
        if r.true_tip {
            format!("{v:.3} mm")
        } else {
            "unknown".into()
        }
    };
    note!(
        "catheter track (cube, {} loop) over the rig, tip from the {}: mean {}, max {}, final {} ({})\n  \
         {} control steps ({} late), {} tip readings ({} rejected, {} camera pairs missed), {:.1} s",
        if config.closed_loop { "closed" } else { "open" },
        r.tip_source,
        error(r.track.mean_error_mm),
        error(r.track.max_error_mm),
        error(r.track.final_error_mm),
        {
            // the true tip is a device on OpenIGTLink, a topic on ROS 2
            let source = rig
                .ros2
                .as_ref()
                .map_or(steer::apps::rig::TRUE_TIP_DEVICE, |r| {
                    r.topics.true_tip.as_str()
                });
            if r.true_tip {
                format!("true tip from {source}")
            } else {
                format!("the rig publishes no {source}")
            }
        },
        r.control_steps,
        r.late_steps,
        r.tip_readings,
        r.rejected_readings,
        r.missed_frames,
        r.wall_seconds
    );
    let out = r.to_json(file, &rig.link_description())?;
    match &args.json {
        Some(t) => write_json(t, &out)?,
        None => steer_cli::output::print_stdout(&format!(
            "{}",
            json!({"mean_error_mm": out["mean_error_mm"], "max_error_mm": out["max_error_mm"],
                   "final_error_mm": out["final_error_mm"], "tip_source": r.tip_source,
                   "late_steps": r.late_steps, "stop_acknowledged": r.stop_acknowledged})
        ))?,
    }
    // after the JSON: a plot that fails must not lose the results
    if let Some(path) = &args.plot {
        if !r.true_tip {
            anyhow::bail!(
                "--plot: the rig publishes no true tip, so there is no error to plot (the JSON is written)"
            );
        }
        plot(path, &[&r.track])?;
    }
    Ok(())
}

/// `catheter demo`: the cube open and closed loop, JSON and PNG for each, one summary line.
pub fn demo(args: &DemoArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut reports = Vec::new();
    for closed in [false, true] {
        let config = CatheterTrackSettings {
            closed_loop: closed,
            ..CatheterTrackSettings::default()
        };
        let r = run(&config)?;
        let name = if closed { "closed_loop" } else { "open_loop" };
        write_json(&args.out.join(format!("{name}.json")), &report_json(&r)?)?;
        note!(
            "{name:>11}: mean {:.3} mm, max {:.3} mm, final {:.3} mm, {:.3} ms/update",
            r.mean_error_mm,
            r.max_error_mm,
            r.final_error_mm,
            r.mean_update_ms
        );
        reports.push(r);
    }
    let refs: Vec<&CatheterTrackReport> = reports.iter().collect();
    let png = args.out.join("cube.png");
    plot(&png, &refs)?;
    note!(
        "wrote {} (thesis: 3.3 mm open loop, 0.33 mm closed loop)",
        png.display()
    );
    steer_cli::output::print_stdout(&format!(
        "{}",
        json!({
            "open_loop_mean_error_mm": reports[0].mean_error_mm,
            "closed_loop_mean_error_mm": reports[1].mean_error_mm,
            "closed_loop_max_error_mm": reports[1].max_error_mm,
            "mean_update_ms": reports[1].mean_update_ms,
            "out": args.out,
        })
    ))?;
    Ok(())
}

fn plot(path: &Path, reports: &[&CatheterTrackReport]) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (1500, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, 3));
    let colors = [RED, BLUE];
    let label = |r: &CatheterTrackReport| {
        if r.config.closed_loop {
            "closed loop"
        } else {
            "open loop"
        }
    };
    for (area, (a, b), title) in [
        (&panels[0], (1usize, 2usize), "y-z (across the insertion)"),
        (&panels[1], (0, 2), "x-z"),
    ] {
        let all = reports
            .iter()
            .flat_map(|r| r.samples.iter().flat_map(|s| [s.target, s.tip]));
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in all {
            for (k, i) in [a, b].into_iter().enumerate() {
                lo[k] = lo[k].min(p[i] * 1e3);
                hi[k] = hi[k].max(p[i] * 1e3);
            }
        }
        let names = ["x [mm]", "y [mm]", "z [mm]"];
        let mut chart = ChartBuilder::on(area)
            .caption(format!("tip and target, {title}"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(lo[0] - 1.0..hi[0] + 1.0, lo[1] - 1.0..hi[1] + 1.0)?;
        chart
            .configure_mesh()
            .x_desc(names[a])
            .y_desc(names[b])
            .draw()?;
        if let Some(first) = reports.first() {
            chart
                .draw_series(LineSeries::new(
                    first
                        .samples
                        .iter()
                        .map(|s| (s.target[a] * 1e3, s.target[b] * 1e3)),
                    BLACK.stroke_width(2),
                ))?
                .label("target")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 15, y)], BLACK));
        }
        for (r, color) in reports.iter().zip(colors) {
            chart
                .draw_series(LineSeries::new(
                    r.samples.iter().map(|s| (s.tip[a] * 1e3, s.tip[b] * 1e3)),
                    color.stroke_width(1),
                ))?
                .label(label(r))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], color));
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()?;
    }
    let t_end = reports
        .iter()
        .filter_map(|r| r.samples.last().map(|s| s.t))
        .fold(1.0, f64::max);
    let err = |s: &steer::apps::catheter::CatheterTrackSample| {
        ((0..3)
            .map(|i| (s.tip[i] - s.target[i]).powi(2))
            .sum::<f64>())
        .sqrt()
            * 1e3
    };
    let e_max = reports
        .iter()
        .flat_map(|r| r.samples.iter().map(err))
        .fold(0.1, f64::max);
    let mut chart = ChartBuilder::on(&panels[2])
        .caption("tip error", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..t_end, 0.0..e_max * 1.05)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("|tip − target| [mm]")
        .draw()?;
    for (r, color) in reports.iter().zip(colors) {
        chart
            .draw_series(LineSeries::new(
                r.samples.iter().map(|s| (s.t, err(s))),
                color.stroke_width(1),
            ))?
            .label(label(r))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 15, y)], color));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

fn track_emns(
    args: &TrackArgs,
    config: &CatheterTrackSettings,
    file: &std::path::Path,
) -> anyhow::Result<()> {
    let calibration = steer::adapters::emns::Calibration::load(file)?;
    let settings = steer::apps::catheter::CatheterEmnsSettings {
        max_current_a: args.max_current,
        ..steer::apps::catheter::CatheterEmnsSettings::default()
    };
    let bar = steer_cli::progress::spinner(&format!(
        "catheter cube through {}",
        calibration.system_name
    ));
    let r = steer::apps::catheter::run_catheter_track_emns(config, &calibration, &settings);
    bar.finish_and_clear();
    let r = r?;
    note!(
        "catheter track (cube, {} loop) through {}: mean {:.3} mm (uniform field {:.3}), max {:.3} mm, final {:.3} mm\n  \
         currents peak {:.2} A, RMS {:.2} A; gradient force on the tip mean {:.3} mN, max {:.3} mN; {} saturated commands, {} unsettled frames",
        if config.closed_loop { "closed" } else { "open" },
        r.system_name,
        r.emns.mean_error_mm,
        r.uniform.mean_error_mm,
        r.emns.max_error_mm,
        r.emns.final_error_mm,
        r.peak_current_a,
        r.rms_current_a,
        r.mean_force_n * 1e3,
        r.max_force_n * 1e3,
        r.saturated_commands,
        r.unsettled_frames,
    );
    let value = json!({
        "system_name": r.system_name,
        "base_m": r.base_m,
        "mean_error_mm": r.emns.mean_error_mm,
        "max_error_mm": r.emns.max_error_mm,
        "final_error_mm": r.emns.final_error_mm,
        "uniform_mean_error_mm": r.uniform.mean_error_mm,
        "peak_current_a": r.peak_current_a,
        "rms_current_a": r.rms_current_a,
        "mean_force_n": r.mean_force_n,
        "max_force_n": r.max_force_n,
        "saturated_commands": r.saturated_commands,
        "unsettled_frames": r.unsettled_frames,
        "emns": report_json(&r.emns)?,
        "uniform": report_json(&r.uniform)?,
    });
    match &args.json {
        Some(t) => write_json(t, &value)?,
        None => steer_cli::output::print_stdout(&format!(
            "{}",
            json!({"mean_error_mm": r.emns.mean_error_mm, "uniform_mean_error_mm": r.uniform.mean_error_mm})
        ))?,
    }
    // after the JSON: a plot that fails must not lose the results
    if let Some(path) = &args.plot {
        plot(path, &[&r.emns])?;
    }
    Ok(())
}
