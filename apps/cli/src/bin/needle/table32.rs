//! `needle table32`: the thesis's Table 3.2 scenarios with noise and saturation over seeds.

use std::path::PathBuf;

use clap::Args;
use steer::apps::thesis::{Table32Settings, run_table32};

/// Options of `needle table32`.
#[derive(Debug, Args)]
pub(crate) struct Table32Args {
    /// Seeds 1 ..= N per scenario.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Scale of the Table 2.2 process noise (docs/decisions/0007: 0.05 reproduces the noisy cube).
    #[arg(long, default_value_t = 0.05)]
    process_noise_scale: f64,
    /// Write the JSON report here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write a PNG: each scenario's path (seed 1) and every seed's error against time.
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub(crate) fn run(args: &Table32Args) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[
            ("--json", args.json.as_deref(), true),
            ("--plot", args.plot.as_deref(), false),
        ],
        &[],
    )?;
    let cfg = Table32Settings {
        seeds: args.seeds,
        process_noise_scale: args.process_noise_scale,
    };
    let r = run_table32(&cfg)?;
    note!(
        "needle table32: {} seeds each, noise (process × {}) and saturation; after convergence, mm (thesis in brackets)",
        cfg.seeds,
        cfg.process_noise_scale
    );
    for row in &r.rows {
        note!(
            "  {:<16} avg {:.3} ± {:.3} [{:.2}]  final {:.3} ± {:.3} [{:.2}]  max {:.3} ± {:.3} [{:.3}]  estimation {:.3}  curvature use {:.2}, wire angle {:.1}°",
            row.trajectory.name(),
            row.avg_mm.mean,
            row.avg_mm.sd,
            row.thesis_mm[0],
            row.final_mm.mean,
            row.final_mm.sd,
            row.thesis_mm[1],
            row.max_mm.mean,
            row.max_mm.sd,
            row.thesis_mm[2],
            row.estimation_mm.mean,
            row.curvature_use,
            row.wire_angle_deg,
        );
    }
    note!(
        "  mean of the averages {:.3} mm [0.52], {:.1} s wall",
        r.mean_of_averages_mm,
        r.wall_seconds
    );
    // the JSON first: a plot that fails must not lose the results
    if let Some(target) = &args.json {
        crate::write_json(target, &steer::apps::report_json(&r)?)?;
    }
    if let Some(file) = &args.plot {
        crate::plot::table32(file, &r)?;
    }
    Ok(())
}
