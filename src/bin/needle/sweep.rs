//! `needle sweep`: the Table 2.1 parameter sweeps (thesis Figs 2.3–2.5), as CSV, JSON and PNG.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use steer::studies::{NeedleModelKind, Table21Config, Table21Report, run_table21};

/// Which variable to sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum SweepParam {
    /// κ_true ∈ {10, 30, 100, 300, 1000} with κ_guess = 100 (thesis Fig 2.3).
    KappaTrue,
    /// N ∈ {100, 250, 500, 1000, 2000}.
    N,
    /// Q_true = R_true ∈ {5e-10, 5e-9, 5e-8, 5e-7}.
    QTrue,
    /// Q_guess × R_guess factors ∈ {0.001, 0.1, 10, 100} × {0.001, 0.1, 10, 1000}.
    Guess,
}

/// Options of `needle sweep`.
#[derive(Debug, Args)]
pub(crate) struct SweepArgs {
    /// Variable to sweep.
    #[arg(long, value_enum)]
    param: SweepParam,
    /// Output folder (`sweep_<param>.csv`, `.json`, `.png`).
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Random seed of the simulated data.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn configs(param: SweepParam, seed: u64) -> Vec<(String, Table21Config)> {
    let base = Table21Config {
        seed,
        ..Table21Config::default()
    };
    match param {
        SweepParam::KappaTrue => [10.0, 30.0, 100.0, 300.0, 1000.0]
            .iter()
            .map(|&k| {
                (
                    format!("{k}"),
                    Table21Config {
                        kappa_true: k,
                        kappa_guess: 100.0,
                        ..base
                    },
                )
            })
            .collect(),
        SweepParam::N => [100, 250, 500, 1000, 2000]
            .iter()
            .map(|&n| (format!("{n}"), Table21Config { samples: n, ..base }))
            .collect(),
        SweepParam::QTrue => [5e-10, 5e-9, 5e-8, 5e-7]
            .iter()
            .map(|&q| {
                (
                    format!("{q:e}"),
                    Table21Config {
                        q_true: q,
                        r_true: q,
                        ..base
                    },
                )
            })
            .collect(),
        SweepParam::Guess => {
            let mut v = Vec::new();
            for &qf in &[0.001, 0.1, 10.0, 100.0] {
                for &rf in &[0.001, 0.1, 10.0, 1000.0] {
                    v.push((
                        format!("{qf}x{rf}"),
                        Table21Config {
                            q_guess_factor: qf,
                            r_guess_factor: rf,
                            ..base
                        },
                    ));
                }
            }
            v
        }
    }
}

pub(crate) fn run(args: &SweepArgs) -> anyhow::Result<()> {
    let runs = configs(args.param, args.seed);
    let bar = ProgressBar::new(runs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} runs, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut reports: Vec<(String, Table21Report)> = Vec::with_capacity(runs.len());
    for (label, cfg) in &runs {
        bar.set_message(label.clone());
        let r = run_table21(cfg, NeedleModelKind::Mnm)
            .with_context(|| format!("sweep point {label}"))?;
        reports.push((label.clone(), r));
        bar.inc(1);
    }
    bar.finish_and_clear();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let name = format!("{:?}", args.param).to_lowercase();
    let csv_path = args.out.join(format!("sweep_{name}.csv"));
    let mut f = std::fs::File::create(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    writeln!(
        f,
        "point,kappa_true [1/m],kappa_guess [1/m],n,q_true [1/s],q_guess_factor,r_guess_factor,kappa [1/m],kappa_error [%],\
         q_error [%],r_error [%],total_qr_error [%],rms_position_error [mm],iterations,status,em_wall [s]"
    )?;
    for (label, r) in &reports {
        let c = &r.config;
        let status = serde_json::to_value(&r.status)?["status"]
            .as_str()
            .unwrap_or("unknown")
            .to_string();
        writeln!(
            f,
            "{label},{},{},{},{:e},{},{},{},{},{},{},{},{},{},{status},{}",
            c.kappa_true,
            c.kappa_guess,
            c.samples,
            c.q_true,
            c.q_guess_factor,
            c.r_guess_factor,
            r.parameter,
            r.parameter_error_percent,
            r.q_error_percent,
            r.r_error_percent,
            r.total_qr_error_percent,
            r.rms_position_error_mm,
            r.iterations,
            r.em_wall_seconds
        )?;
    }
    let json_path = args.out.join(format!("sweep_{name}.json"));
    let value = serde_json::json!({
        "param": name,
        "points": reports.iter().map(|(l, r)| serde_json::json!({"point": l, "report": r})).collect::<Vec<_>>(),
    });
    crate::write_json(&json_path, &value)?;
    let png = args.out.join(format!("sweep_{name}.png"));
    crate::plot::sweep(&png, &name, &reports)?;
    let worst = reports
        .iter()
        .map(|(_, r)| r.parameter_error_percent)
        .fold(0.0, f64::max);
    note!(
        "needle sweep {name}: {} runs, worst κ error {:.3} % (thesis: within 0.62 %); wrote {}, {}, {}",
        reports.len(),
        worst,
        csv_path.display(),
        json_path.display(),
        png.display()
    );
    Ok(())
}
