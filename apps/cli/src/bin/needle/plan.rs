//! `needle plan`: a path from an entry point and insertion direction to a target, around
//! spherical obstacles, within the needle's curvature and wire-angle limits.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use steer::controllers::feasibility::NeedleLimits;
use steer::controllers::planner::{Plan, PlanError, PlanRequest, PlannerSettings, Sphere, plan};

/// Options of `needle plan` (coordinates in mm).
#[derive(Debug, Args)]
pub(crate) struct PlanArgs {
    /// Entry point X,Y,Z, mm.
    #[arg(long, value_parser = parse_triple, allow_hyphen_values = true)]
    entry: [f64; 3],
    /// Insertion direction DX,DY,DZ (any length); the tissue lies ahead of the entry plane.
    #[arg(long, value_parser = parse_triple, allow_hyphen_values = true)]
    direction: [f64; 3],
    /// Target X,Y,Z, mm.
    #[arg(long, value_parser = parse_triple, allow_hyphen_values = true)]
    target: [f64; 3],
    /// An obstacle `sphere:X,Y,Z,R` (mm); repeat for more.
    #[arg(long = "obstacle", value_parser = parse_sphere, allow_hyphen_values = true)]
    obstacles: Vec<Sphere>,
    /// Distance kept from every obstacle's surface, mm.
    #[arg(long, default_value_t = 2.0)]
    clearance: f64,
    /// Share of the curvature bound κ·B_max the path may use.
    #[arg(long, default_value_t = 0.8)]
    curvature_fraction: f64,
    /// Share of the 45° wire-to-tip break angle the path may use.
    #[arg(long, default_value_t = 0.5)]
    wire_angle_fraction: f64,
    /// Largest total heading change, degrees.
    #[arg(long, default_value_t = 180.0)]
    max_turn_deg: f64,
    /// Curvature gain κ, 1/(m·T).
    #[arg(long, default_value_t = 455.0)]
    kappa: f64,
    /// Largest field per axis, mT.
    #[arg(long, default_value_t = 43.0)]
    b_max_mt: f64,
    /// Length over which the wire's heading relaxes toward the tip's, mm (docs/decisions/0011).
    #[arg(long, default_value_t = 22.0)]
    wire_relaxation_mm: f64,
    /// Seed of the tree search.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Samples of the tree search before it gives up.
    #[arg(long, default_value_t = 10000)]
    max_iterations: usize,
    /// Write the plan (or the reason it failed) here as JSON (`-` = stdout); `needle track
    /// --path` reads it.
    #[arg(long)]
    json: PathBuf,
    /// Write a PNG of the path and the obstacles (two projections).
    #[arg(long)]
    plot: Option<PathBuf>,
}

fn parse_numbers(text: &str, count: usize) -> Result<Vec<f64>, String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|e| format!("{v:?} is not a number ({e})"))
        })
        .collect::<Result<_, _>>()?;
    if values.len() != count {
        return Err(format!(
            "expected {count} comma-separated numbers, got {}",
            values.len()
        ));
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!("{bad} is not finite"));
    }
    Ok(values)
}

fn parse_triple(text: &str) -> Result<[f64; 3], String> {
    let v = parse_numbers(text, 3)?;
    Ok([v[0], v[1], v[2]])
}

fn parse_sphere(text: &str) -> Result<Sphere, String> {
    let body = text
        .strip_prefix("sphere:")
        .ok_or_else(|| format!("expected sphere:X,Y,Z,R (mm), got {text:?}"))?;
    let v = parse_numbers(body, 4)?;
    if v[3] <= 0.0 {
        return Err(format!("the radius must be positive, got {}", v[3]));
    }
    Ok(Sphere {
        center_m: [v[0] * 1e-3, v[1] * 1e-3, v[2] * 1e-3],
        radius_m: v[3] * 1e-3,
    })
}

/// Reads a plan written by `needle plan` and checks it (pieces valid and continuous).
pub(crate) fn read_plan(file: &Path) -> anyhow::Result<Plan> {
    let text = steer::framework::files::read_capped(file, steer::framework::files::DATA_FILE_LIMIT)
        .with_context(|| format!("reading {}", file.display()))?;
    let plan: Plan = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a plan written by `needle plan`", file.display()))?;
    plan.path()
        .with_context(|| format!("the plan in {}", file.display()))?;
    Ok(plan)
}

pub(crate) fn run(args: &PlanArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[
            ("--json", Some(args.json.as_path()), true),
            ("--plot", args.plot.as_deref(), false),
        ],
        &[],
    )?;
    let mm = |v: [f64; 3]| [v[0] * 1e-3, v[1] * 1e-3, v[2] * 1e-3];
    let request = PlanRequest {
        entry_m: mm(args.entry),
        direction: args.direction,
        target_m: mm(args.target),
        obstacles: args.obstacles.clone(),
        clearance_m: args.clearance * 1e-3,
    };
    let settings = PlannerSettings {
        limits: NeedleLimits {
            kappa: args.kappa,
            b_max: args.b_max_mt * 1e-3,
            wire_relaxation_length: args.wire_relaxation_mm * 1e-3,
            ..NeedleLimits::thesis()
        }
        .with_fractions(args.curvature_fraction, args.wire_angle_fraction),
        max_turn_rad: args.max_turn_deg.to_radians(),
        seed: args.seed,
        max_iterations: args.max_iterations,
        ..PlannerSettings::default()
    };
    match plan(&request, &settings) {
        Ok(p) => {
            note!(
                "needle plan: {:.1} mm in {} pieces ({} waypoints, {} tree samples), {:.2} ms\n  \
                 curvature ≤ {:.2} 1/m used of {:.2} allowed ({} binds), turn {:.0}°, end {:.1e} mm from the target, clearance {:.2} mm",
                p.length_m * 1e3,
                p.segments.len(),
                p.waypoints_m.len(),
                p.iterations,
                p.planning_seconds * 1e3,
                p.max_curvature_per_m,
                p.allowed_curvature_per_m,
                p.binding_limit.name(),
                p.total_turn_rad.to_degrees(),
                p.end_error_m * 1e3,
                p.min_clearance_m.map_or(f64::INFINITY, |c| c * 1e3),
            );
            let mut value = steer::apps::report_json(&p)?;
            value["status"] = "planned".into();
            // the JSON first: a plot that fails must not lose the plan
            crate::write_json(&args.json, &value)?;
            if let Some(file) = &args.plot {
                crate::plot::plan(file, &p)?;
            }
            Ok(())
        }
        Err(e) => {
            crate::write_json(&args.json, &outcome(&e))?;
            Err(anyhow::anyhow!("{e}"))
        }
    }
}

/// The JSON written when planning fails: `status` (`unreachable` or `invalid`), the typed
/// `reason` with its numbers, and a `message`.
fn outcome(e: &PlanError) -> serde_json::Value {
    let mut v = match e {
        PlanError::Unreachable(u) => {
            let mut v = serde_json::to_value(u).unwrap_or_else(|_| serde_json::json!({}));
            v["status"] = "unreachable".into();
            v
        }
        _ => serde_json::json!({"status": "invalid"}),
    };
    v["message"] = e.to_string().into();
    v
}
