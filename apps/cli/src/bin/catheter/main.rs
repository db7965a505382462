//! `catheter`: the quasi-static magnetic catheter (Cosserat rod with a tip magnet).

#[macro_use]
extern crate steer_cli;
mod track;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use nalgebra::Vector3;
use plotters::prelude::*;
use steer::apps::catheter::{CatheterShapeError, CatheterShapeSettings};
use steer::plants::catheter::RodModel;
use steer_cli::font::register_font;
use steer_cli::output::write_json;

/// Magnetic catheter: quasi-static Cosserat-rod model with a tip magnet in a uniform field.
#[derive(Debug, Parser)]
#[command(name = "catheter", version, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Equilibrium shape for a free length and a field; JSON (and an SVG plot) out.
    #[command(allow_negative_numbers = true)]
    Shape(ShapeArgs),
    /// Observed control of the tip along a reference (open or closed loop); JSON and PNG out.
    #[command(allow_negative_numbers = true)]
    Track(track::TrackArgs),
    /// The cube open and closed loop, with plots, in one command.
    #[command(allow_negative_numbers = true)]
    Demo(track::DemoArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ModelArg {
    Kirchhoff,
    Cosserat,
}

/// Options of `catheter shape` (defaults: the default catheter of docs/design/catheter-rod.md).
#[derive(Debug, clap::Args)]
struct ShapeArgs {
    /// Free length, mm.
    #[arg(long, default_value_t = 50.0)]
    length: f64,
    /// Uniform field BX,BY,BZ in mT.
    #[arg(long, default_value = "0,10,10", allow_hyphen_values = true)]
    field: String,
    /// External tip force FX,FY,FZ in N.
    #[arg(long, default_value = "0,0,0", allow_hyphen_values = true)]
    tip_force: String,
    /// External tip moment MX,MY,MZ in N·m.
    #[arg(long, default_value = "0,0,0", allow_hyphen_values = true)]
    tip_moment: String,
    /// Bending stiffness EI, N·m² (default 2.8033e-6).
    #[arg(long)]
    ei: Option<f64>,
    /// Magnet dipole, A·m² (default 3.7312e-3, along the tip).
    #[arg(long)]
    dipole: Option<f64>,
    /// Rigid magnet length, mm (default 0: point magnet).
    #[arg(long, default_value_t = 0.0)]
    magnet_length: f64,
    /// Switch gravity off.
    #[arg(long)]
    no_gravity: bool,
    /// Rod model.
    #[arg(long, value_enum, default_value = "kirchhoff")]
    model: ModelArg,
    /// Insertion direction at the base X,Y,Z (default +x, horizontal).
    #[arg(long, default_value = "1,0,0", allow_hyphen_values = true)]
    base_dir: String,
    /// Write the JSON report here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write an SVG plot of the shape (x-z and x-y projections).
    #[arg(long)]
    plot: Option<PathBuf>,
}

fn triple(name: &str, s: &str) -> anyhow::Result<Vector3<f64>> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        bail!("--{name} {s}: expected three comma-separated numbers");
    }
    let mut v = Vector3::zeros();
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .with_context(|| format!("--{name}: `{p}` is not a number"))?;
        anyhow::ensure!(v[i].is_finite(), "--{name}: `{p}` is not finite");
    }
    Ok(v)
}

fn shape(args: &ShapeArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[
            ("--json", args.json.as_deref(), true),
            ("--plot", args.plot.as_deref(), false),
        ],
        &[],
    )?;
    if let Some(ei) = args.ei {
        // named by its option, as the other checks of this command are
        anyhow::ensure!(
            ei.is_finite() && ei > 0.0,
            "--ei {ei} must be finite and > 0"
        );
    }
    let options = CatheterShapeSettings {
        length_mm: args.length,
        field_mt: triple("field", &args.field)?.into(),
        tip_force_n: triple("tip-force", &args.tip_force)?.into(),
        tip_moment_nm: triple("tip-moment", &args.tip_moment)?.into(),
        ei: args.ei,
        dipole: args.dipole,
        magnet_length_mm: args.magnet_length,
        gravity: !args.no_gravity,
        model: match args.model {
            ModelArg::Kirchhoff => RodModel::Kirchhoff,
            ModelArg::Cosserat => RodModel::Cosserat,
        },
        base_dir: triple("base-dir", &args.base_dir)?.into(),
    };
    let solved = match options.solve() {
        Ok(s) => s,
        Err(CatheterShapeError::Solve { error, outcome }) => {
            if let Some(t) = &args.json {
                write_json(t, &outcome)?;
            }
            bail!("{error}");
        }
        Err(e) => return Err(e.into()),
    };
    let report = solved.report;
    let num = |key: &str, i: usize| report[key][i].as_f64().unwrap_or(f64::NAN);
    note!(
        "catheter shape: L = {} mm, B = {:?} mT: tip at ({:.4}, {:.4}, {:.4}) mm, heading ({:.4}, {:.4}, {:.4}), {} Newton iterations (last ramp step)",
        args.length,
        options.field_mt,
        num("tip_position_mm", 0),
        num("tip_position_mm", 1),
        num("tip_position_mm", 2),
        num("tip_heading", 0),
        num("tip_heading", 1),
        num("tip_heading", 2),
        report["iterations"]
    );
    // the JSON first: a plot that fails must not lose the results
    if let Some(t) = &args.json {
        write_json(t, &report)?;
    }
    if let Some(path) = &args.plot {
        plot(path, &solved.shape)?;
    }
    Ok(())
}

fn plot(path: &PathBuf, shape: &[Vector3<f64>]) -> anyhow::Result<()> {
    register_font()?;
    let root = SVGBackend::new(path, (1000, 450)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(500);
    let pts: Vec<[f64; 3]> = shape
        .iter()
        .map(|p| [p[0] * 1e3, p[1] * 1e3, p[2] * 1e3])
        .collect();
    let span = |i: usize| {
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p[i]), b.max(p[i]))
            });
        (lo - 2.0, hi + 2.0)
    };
    for (area, (a, b), title) in [(&left, (0usize, 2usize), "x-z"), (&right, (0, 1), "x-y")] {
        let (xl, xh) = span(a);
        let (yl, yh) = span(b);
        let names = ["x [mm]", "y [mm]", "z [mm]"];
        let mut chart = ChartBuilder::on(area)
            .caption(format!("catheter shape ({title})"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(xl..xh, yl..yh)?;
        chart
            .configure_mesh()
            .x_desc(names[a])
            .y_desc(names[b])
            .draw()?;
        chart.draw_series(LineSeries::new(
            pts.iter().map(|p| (p[a], p[b])),
            BLUE.stroke_width(3),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Shape(args) => shape(&args),
        Command::Track(args) => track::track(&args),
        Command::Demo(args) => track::demo(&args),
    };
    steer_cli::output::exit("catheter", result)
}
