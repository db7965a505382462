//! `emns`: electromagnetic navigation systems from their MPEM calibration files — the field and
//! gradient for given currents, the currents for a desired field, and maps of the field.
//!
//! mm, mT and A on the command line; SI units in the JSON, named in the keys.

#[macro_use]
extern crate steer_cli;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use nalgebra::Vector3;
use plotters::prelude::*;
use serde_json::json;
use steer::adapters::emns::{
    AllocationSettings, Calibration, CoilLimits, FieldFit, GradientRequest, allocate, minimum_norm,
};
use steer_cli::font::register_font;
use steer_cli::output::write_json;

/// Electromagnetic navigation systems: field, allocation and maps from a calibration file.
#[derive(Debug, Parser)]
#[command(
    name = "emns",
    version,
    about = "Electromagnetic navigation systems from their MPEM calibration files: field, current allocation, maps (mm, mT, A in; SI JSON out)",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Field, gradient and actuation matrix for given currents at a point.
    #[command(allow_negative_numbers = true)]
    Field(FieldArgs),
    /// Coil currents for a desired field (and gradient) at a point, within limits.
    #[command(allow_negative_numbers = true)]
    Allocate(AllocateArgs),
    /// Field magnitude and direction over a slice of the workspace (PNG, and JSON).
    #[command(allow_negative_numbers = true)]
    Map(MapArgs),
}

/// Comma-separated numbers (one command-line value).
#[derive(Debug, Clone, PartialEq)]
struct Numbers(Vec<f64>);

fn list(text: &str) -> Result<Numbers, String> {
    numbers(text).map(Numbers)
}

fn numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|v| {
            let x: f64 = v
                .trim()
                .parse()
                .map_err(|e| format!("{v:?} is not a number ({e})"))?;
            if x.is_finite() {
                Ok(x)
            } else {
                Err(format!("{v:?} is not finite"))
            }
        })
        .collect()
}

fn triple(text: &str) -> Result<[f64; 3], String> {
    let v = numbers(text)?;
    <[f64; 3]>::try_from(v.as_slice()).map_err(|_| format!("expected X,Y,Z, got {text:?}"))
}

#[derive(Debug, Args)]
struct FieldArgs {
    /// MPEM calibration file (YAML).
    #[arg(long)]
    calibration: PathBuf,
    /// Currents I1,…,IK, A (one per coil, in the file's order).
    #[arg(long, value_parser = list, allow_hyphen_values = true)]
    currents: Numbers,
    /// Point X,Y,Z, mm.
    #[arg(long, value_parser = triple, allow_hyphen_values = true)]
    at: [f64; 3],
    /// Leave the file's zero-current offset field out.
    #[arg(long)]
    no_offset: bool,
    /// Magnetic moment MX,MY,MZ of a dipole at the point, A·m² (adds force and torque).
    #[arg(long, value_parser = triple, allow_hyphen_values = true)]
    moment: Option<[f64; 3]>,
    /// Write the JSON here (`-` = stdout).
    #[arg(long)]
    json: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FitArg {
    /// The field (and gradient) as equalities; the best fit when out of reach.
    Exact,
    /// Weighted least squares of the field against the currents' size.
    Lsq,
    /// Minimum-norm least squares, no limits.
    MinNorm,
}

#[derive(Debug, Args)]
struct AllocateArgs {
    /// MPEM calibration file (YAML).
    #[arg(long)]
    calibration: PathBuf,
    /// Desired field BX,BY,BZ, mT.
    #[arg(long, value_parser = triple, allow_hyphen_values = true)]
    field: [f64; 3],
    /// Point X,Y,Z, mm.
    #[arg(long, value_parser = triple, allow_hyphen_values = true)]
    at: [f64; 3],
    /// Gradient: zero, free, or G1,…,G5 in T/m ([dBx/dx, dBx/dy, dBx/dz, dBy/dy, dBy/dz]).
    #[arg(long, default_value = "zero", allow_hyphen_values = true)]
    gradient: String,
    /// Largest current per coil, A.
    #[arg(long, default_value_t = 20.0)]
    max_current: f64,
    /// Largest total power Σ R I², W (needs --resistance).
    #[arg(long, requires = "resistance")]
    max_power: Option<f64>,
    /// Coil resistance, Ω (one value for all coils, or one per coil).
    #[arg(long, value_parser = list)]
    resistance: Option<Numbers>,
    /// How to treat the field.
    #[arg(long, value_enum, default_value = "exact")]
    fit: FitArg,
    /// Weight of the field fit for `--fit lsq`.
    #[arg(long, default_value_t = 1e4)]
    weight: f64,
    /// Write the JSON here (`-` = stdout).
    #[arg(long)]
    json: PathBuf,
}

#[derive(Debug, Args)]
struct MapArgs {
    /// MPEM calibration file (YAML).
    #[arg(long)]
    calibration: PathBuf,
    /// Currents I1,…,IK, A.
    #[arg(long, value_parser = list, allow_hyphen_values = true)]
    currents: Numbers,
    /// The slice: x=V, y=V or z=V (mm).
    #[arg(long, default_value = "z=0")]
    plane: String,
    /// Half-width of the slice when the file states no workspace, mm.
    #[arg(long, default_value_t = 10.0)]
    half_width: f64,
    /// Grid points per side.
    #[arg(long, default_value_t = 41)]
    points: usize,
    /// Write the PNG here.
    #[arg(long)]
    plot: PathBuf,
    /// Also write the grid as JSON here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
}

fn load(path: &std::path::Path) -> anyhow::Result<Calibration> {
    let c = Calibration::load(path)?;
    for r in &c.repairs {
        note!("emns: repaired {r}");
    }
    Ok(c)
}

fn mm(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2]) * 1e-3
}

/// The farthest point from a calibration's origin these commands take, mm: an eMNS's
/// workspace is well under a metre, and past this the multipole expansion is meaningless.
const MAX_DISTANCE_MM: f64 = 10_000.0;
/// The largest current or field component these commands take (A, mT).
const MAX_CURRENT_A: f64 = 10_000.0;
const MAX_FIELD_MT: f64 = 10_000.0;
/// Grid points per side of `emns map` at most.
const MAX_MAP_POINTS: usize = 1001;

/// `v` (mm) as a point, refused when not finite or farther than [`MAX_DISTANCE_MM`].
fn point(option: &str, v: [f64; 3]) -> anyhow::Result<Vector3<f64>> {
    if v.iter()
        .any(|c| !(c.is_finite() && c.abs() <= MAX_DISTANCE_MM))
    {
        bail!(
            "{option} {v:?} mm: every coordinate must be finite and within ±{MAX_DISTANCE_MM} mm of the calibration's origin"
        );
    }
    Ok(mm(v))
}

/// Refuses currents that are not finite or over [`MAX_CURRENT_A`].
fn currents(option: &str, i: &[f64]) -> anyhow::Result<()> {
    if let Some(bad) = i
        .iter()
        .find(|c| !(c.is_finite() && c.abs() <= MAX_CURRENT_A))
    {
        bail!("{option}: {bad} A must be finite and within ±{MAX_CURRENT_A} A");
    }
    Ok(())
}

/// Refuses a result that is not finite (a source at the query point, coefficients beyond the
/// range of f64): JSON would write it as null, which reads as "absent".
fn finite(what: &str, values: &[f64], at: [f64; 3]) -> anyhow::Result<()> {
    if values.iter().any(|v| !v.is_finite()) {
        bail!(
            "the {what} at {at:?} mm is not finite: a coil's source sits at the point, or the calibration's coefficients overflow there"
        );
    }
    Ok(())
}

fn field(args: &FieldArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[("--json", Some(args.json.as_path()), true)],
        &[args.calibration.as_path()],
    )?;
    let p = point("--at", args.at)?;
    currents("--currents", &args.currents.0)?;
    let c = load(&args.calibration)?;
    let with_offset = !args.no_offset;
    let at = c.field_and_gradient(&args.currents.0, &p, with_offset)?;
    let actuation = c.actuation(&p);
    finite("field", at.field.as_slice(), args.at)?;
    finite("gradient", at.gradient.as_slice(), args.at)?;
    finite("actuation matrix", actuation.as_slice(), args.at)?;
    let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, k: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..k).map(|j| m(i, j)).collect()).collect()
    };
    let mut out = json!({
        "system_name": c.system_name,
        "position_m": [p.x, p.y, p.z],
        "currents_a": args.currents.0,
        "field_t": [at.field.x, at.field.y, at.field.z],
        "gradient_t_per_m": rows(&|i, j| at.gradient[(i, j)], 3, 3),
        "actuation": rows(&|i, j| actuation[(i, j)], 8, c.coils.len()),
        "actuation_rows": ["Bx [T/A]", "By [T/A]", "Bz [T/A]", "dBx/dx [T/(m·A)]", "dBx/dy [T/(m·A)]", "dBx/dz [T/(m·A)]", "dBy/dy [T/(m·A)]", "dBy/dz [T/(m·A)]"],
        "in_workspace": c.in_workspace(&p),
        "offset_included": with_offset && c.offset.is_some(),
    });
    if let Some(m) = args.moment {
        let m = Vector3::from(m);
        let (f, t) = (at.force(&m), at.torque(&m));
        out["force_n"] = json!([f.x, f.y, f.z]);
        out["torque_n_m"] = json!([t.x, t.y, t.z]);
    }
    note!(
        "emns field: |B| = {:.3} mT at ({:.1}, {:.1}, {:.1}) mm{}",
        at.field.norm() * 1e3,
        args.at[0],
        args.at[1],
        args.at[2],
        if c.in_workspace(&p) {
            ""
        } else {
            " (outside the calibrated workspace)"
        }
    );
    write_json(&args.json, &out)
}

fn allocate_cmd(args: &AllocateArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[("--json", Some(args.json.as_path()), true)],
        &[args.calibration.as_path()],
    )?;
    let p = point("--at", args.at)?;
    if args
        .field
        .iter()
        .any(|b| !(b.is_finite() && b.abs() <= MAX_FIELD_MT))
    {
        bail!(
            "--field {:?} mT: every component must be finite and within ±{MAX_FIELD_MT} mT",
            args.field
        );
    }
    if !(args.max_current.is_finite()
        && args.max_current > 0.0
        && args.max_current <= MAX_CURRENT_A)
    {
        bail!(
            "--max-current {} A must be finite, positive and at most {MAX_CURRENT_A} A",
            args.max_current
        );
    }
    let c = load(&args.calibration)?;
    let k = c.coils.len();
    finite("actuation matrix", c.actuation(&p).as_slice(), args.at)?;
    let b = mm(args.field); // mT → T is the same factor as mm → m
    let gradient = GradientRequest::parse(&args.gradient).map_err(anyhow::Error::msg)?;
    let resistances = match args.resistance.as_ref().map(|r| &r.0) {
        Some(r) if r.len() == 1 => Some(vec![r[0]; k]),
        Some(r) if r.len() == k => Some(r.clone()),
        Some(r) => bail!("--resistance needs 1 or {k} values, got {}", r.len()),
        None => None,
    };
    let limits = CoilLimits {
        max_current_a: vec![args.max_current; k],
        max_power: args.max_power.zip(resistances),
    };
    let a = match args.fit {
        FitArg::MinNorm => minimum_norm(&c, &b, &gradient, &p)?,
        FitArg::Exact | FitArg::Lsq => {
            let fit = if args.fit == FitArg::Exact {
                FieldFit::Exact
            } else {
                FieldFit::WeightedLeastSquares {
                    weight: args.weight,
                }
            };
            allocate(&c, &b, &gradient, &p, &AllocationSettings { limits, fit })?
        }
    };
    let mut out = steer::apps::report_json(&a)?;
    out["in_workspace"] = c.in_workspace(&p).into();
    out["position_m"] = json!([p.x, p.y, p.z]);
    out["asked_field_t"] = json!([b.x, b.y, b.z]);
    note!(
        "emns allocate: {:?}, max |I| {:.3} A, miss {:.3e} mT ({})",
        a.status,
        a.currents_a.iter().fold(0.0f64, |m, i| m.max(i.abs())),
        a.miss_t * 1e3,
        a.solver
    );
    write_json(&args.json, &out)?;
    if let steer::adapters::emns::AllocationStatus::SolverFailed { solver_status } = &a.status {
        // the JSON says what the solver said; no currents are an answer
        bail!("the allocation failed ({solver_status}): no currents to apply");
    }
    Ok(())
}

fn map(args: &MapArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[
            ("--plot", Some(args.plot.as_path()), false),
            ("--json", args.json.as_deref(), true),
        ],
        &[args.calibration.as_path()],
    )?;
    let c = load(&args.calibration)?;
    let (axis, value) = args
        .plane
        .split_once('=')
        .and_then(|(a, v)| {
            Some((
                ["x", "y", "z"].iter().position(|n| *n == a)?,
                v.parse::<f64>().ok()?,
            ))
        })
        .context("--plane must be x=V, y=V or z=V (mm)")?;
    if !(2..=MAX_MAP_POINTS).contains(&args.points) {
        bail!("--points {} must be 2–{MAX_MAP_POINTS}", args.points);
    }
    if !(value.is_finite() && value.abs() <= MAX_DISTANCE_MM) {
        bail!(
            "--plane {}: the value must be finite and within ±{MAX_DISTANCE_MM} mm",
            args.plane
        );
    }
    if !(args.half_width.is_finite() && args.half_width > 0.0 && args.half_width <= MAX_DISTANCE_MM)
    {
        bail!(
            "--half-width {} mm must be finite, positive and at most {MAX_DISTANCE_MM} mm",
            args.half_width
        );
    }
    currents("--currents", &args.currents.0)?;
    let (u, v) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let range = |i: usize| match c.workspace {
        Some(w) => (w[i][0] * 1e3, w[i][1] * 1e3),
        None => (-args.half_width, args.half_width),
    };
    let ((u0, u1), (v0, v1)) = (range(u), range(v));
    let n = args.points;
    let mut grid = Vec::with_capacity(n * n);
    let (mut top, mut low) = (0.0f64, f64::INFINITY);
    for iu in 0..n {
        for iv in 0..n {
            let mut q = [0.0; 3];
            q[axis] = value;
            q[u] = u0 + (u1 - u0) * iu as f64 / (n - 1) as f64;
            q[v] = v0 + (v1 - v0) * iv as f64 / (n - 1) as f64;
            let b = c.field(&args.currents.0, &mm(q), true)?;
            finite("field", b.as_slice(), q)?;
            top = top.max(b.norm());
            low = low.min(b.norm());
            grid.push((q, b));
        }
    }
    register_font()?;
    let root = BitMapBackend::new(&args.plot, (760, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let names = ["x", "y", "z"];
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: |B| on {}, {:.2} (blue) to {:.2} mT (red)",
                c.system_name,
                args.plane,
                low * 1e3,
                top * 1e3
            ),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(u0..u1, v0..v1)?;
    chart
        .configure_mesh()
        .x_desc(format!("{} [mm]", names[u]))
        .y_desc(format!("{} [mm]", names[v]))
        .draw()?;
    let du = (u1 - u0) / (n - 1) as f64;
    let dv = (v1 - v0) / (n - 1) as f64;
    chart.draw_series(grid.iter().map(|(q, b)| {
        let s = if top > low {
            (b.norm() - low) / (top - low)
        } else {
            0.5
        };
        let colour = HSLColor(0.66 * (1.0 - s), 0.9, 0.5);
        Rectangle::new(
            [
                (q[u] - du / 2.0, q[v] - dv / 2.0),
                (q[u] + du / 2.0, q[v] + dv / 2.0),
            ],
            colour.filled(),
        )
    }))?;
    // the in-plane direction on a coarser grid (a dot marks the head)
    let step = (n / 10).max(1);
    for (idx, (q, b)) in grid.iter().enumerate() {
        let (iu, iv) = (idx / n, idx % n);
        if iu % step != 0 || iv % step != 0 {
            continue;
        }
        let (bu, bv) = (b[u], b[v]);
        let len = bu.hypot(bv);
        if len <= 0.0 {
            continue;
        }
        let scale = 0.8 * du * step as f64 / 2.0;
        let tip = (q[u] + bu / len * scale, q[v] + bv / len * scale);
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(q[u], q[v]), tip],
            BLACK.stroke_width(2),
        )))?;
        chart.draw_series(std::iter::once(Circle::new(tip, 2, BLACK.filled())))?;
    }
    root.present()?;
    if let Some(target) = &args.json {
        let points: Vec<_> = grid
            .iter()
            .map(|(q, b)| json!({"position_m": [q[0] * 1e-3, q[1] * 1e-3, q[2] * 1e-3], "field_t": [b.x, b.y, b.z]}))
            .collect();
        write_json(
            target,
            &json!({"system_name": c.system_name, "plane": args.plane, "currents_a": args.currents.0, "max_field_t": top, "min_field_t": low, "points": points}),
        )?;
    }
    note!(
        "emns map: {} points, max |B| {:.2} mT, {}",
        n * n,
        top * 1e3,
        args.plot.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Field(a) => field(a),
        Command::Allocate(a) => allocate_cmd(a),
        Command::Map(a) => map(a),
    };
    steer_cli::output::exit("emns", result)
}
