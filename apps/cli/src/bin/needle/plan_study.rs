//! `needle plan-study`: random reachable targets behind obstacles, planned and then tracked with
//! noise and saturation.

use std::path::PathBuf;

use clap::Args;
use steer::apps::thesis::{PlanStudySettings, run_plan_study};

/// Options of `needle plan-study`.
#[derive(Debug, Args)]
pub(crate) struct PlanStudyArgs {
    /// Random scenes.
    #[arg(long, default_value_t = 100)]
    insertions: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Spheres per scene.
    #[arg(long, default_value_t = 5)]
    obstacles: usize,
    /// Clearance from the spheres, mm.
    #[arg(long, default_value_t = 2.0)]
    clearance: f64,
    /// Plan only (no tracking).
    #[arg(long)]
    no_track: bool,
    /// Scale of the Table 2.2 process noise when tracking (docs/decisions/0007).
    #[arg(long, default_value_t = 0.05)]
    process_noise_scale: f64,
    /// Write the JSON report here (`-` = stdout; every scene is included).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(crate) fn run(args: &PlanStudyArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(&[("--json", args.json.as_deref(), true)], &[])?;
    let cfg = PlanStudySettings {
        insertions: args.insertions,
        seed: args.seed,
        obstacles: args.obstacles,
        clearance_m: args.clearance * 1e-3,
        track: !args.no_track,
        process_noise_scale: args.process_noise_scale,
        ..PlanStudySettings::default()
    };
    let r = run_plan_study(&cfg)?;
    let spread = |s: Option<steer::apps::thesis::Spread>| {
        s.map_or_else(
            || "none".to_string(),
            |s| {
                format!(
                    "median {:.3}, p95 {:.3}, p99 {:.3}, max {:.3}",
                    s.median, s.p95, s.p99, s.max
                )
            },
        )
    };
    note!(
        "needle plan-study: {} scenes with {} spheres, {} planned, unreachable {:?}\n  \
         planning ms: {}\n  planning ms of the {} that needed the tree search: {}\n  final error mm: {}\n  final error below 2 mm: {}, tracking failures {}, {:.1} s wall",
        cfg.insertions,
        cfg.obstacles,
        r.planned,
        r.unreachable,
        spread(r.planning_ms),
        r.searched,
        spread(r.searched_planning_ms),
        spread(r.final_error_mm),
        r.final_below_2mm.map_or_else(
            || "not tracked".to_string(),
            |s| format!("{:.1} %", 100.0 * s)
        ),
        r.tracking_failures,
        r.wall_seconds
    );
    if let Some(target) = &args.json {
        crate::write_json(target, &steer::apps::report_json(&r)?)?;
    }
    Ok(())
}
