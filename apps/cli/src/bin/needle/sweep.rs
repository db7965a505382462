//! `needle sweep`: the Table 2.1 parameter sweeps (thesis Figs 2.3–2.5), as CSV, JSON and PNG.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use steer::apps::thesis::{NeedleModelKind, Table21Report, Table21Settings, run_table21};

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
    /// Run only shard K of N (`K/N`, 0-based): points K, K+N, …; writes
    /// `sweep_<param>.shard-K-of-N.json` for `--merge` (a job array's task, docs/cluster.md).
    #[arg(long, value_name = "K/N", conflicts_with = "merge")]
    shard: Option<String>,
    /// Assemble the shards' JSON files of one sweep into its CSV, JSON and plot, as one run
    /// writes them.
    #[arg(long, value_name = "SHARD.json", num_args = 1..)]
    merge: Vec<PathBuf>,
}

/// One shard's points, as `--shard` writes them.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct SweepShard {
    param: String,
    seed: u64,
    shard: (usize, usize),
    total_points: usize,
    points: Vec<ShardPoint>,
}

/// A point of a shard: its index in the sweep, label and report.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct ShardPoint {
    index: usize,
    point: String,
    report: Table21Report,
}

fn configs(param: SweepParam, seed: u64) -> Vec<(String, Table21Settings)> {
    let base = Table21Settings {
        seed,
        ..Table21Settings::default()
    };
    match param {
        SweepParam::KappaTrue => [10.0, 30.0, 100.0, 300.0, 1000.0]
            .iter()
            .map(|&k| {
                (
                    format!("{k}"),
                    Table21Settings {
                        kappa_true: k,
                        kappa_guess: 100.0,
                        ..base
                    },
                )
            })
            .collect(),
        SweepParam::N => [100, 250, 500, 1000, 2000]
            .iter()
            .map(|&n| (format!("{n}"), Table21Settings { samples: n, ..base }))
            .collect(),
        SweepParam::QTrue => [5e-10, 5e-9, 5e-8, 5e-7]
            .iter()
            .map(|&q| {
                (
                    format!("{q:e}"),
                    Table21Settings {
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
                        Table21Settings {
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

fn param_name(param: SweepParam) -> String {
    format!("{param:?}").to_lowercase()
}

/// The points `indices` of the sweep, run in order with a bar.
fn compute(
    runs: &[(String, Table21Settings)],
    indices: &[usize],
) -> anyhow::Result<Vec<(String, Table21Report)>> {
    let bar = ProgressBar::new(indices.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} runs, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut reports: Vec<(String, Table21Report)> = Vec::with_capacity(indices.len());
    for &i in indices {
        let (label, cfg) = &runs[i];
        bar.set_message(label.clone());
        let r = run_table21(cfg, NeedleModelKind::Mnm)
            .with_context(|| format!("sweep point {label}"))?;
        reports.push((label.clone(), r));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(reports)
}

pub(crate) fn run(args: &SweepArgs) -> anyhow::Result<()> {
    let runs = configs(args.param, args.seed);
    let name = param_name(args.param);
    if !args.merge.is_empty() {
        let reports = merge(args, &name, runs.len())?;
        return write_outputs(args, &name, &reports);
    }
    if let Some(shard) = &args.shard {
        let (k, n) = crate::montecarlo::parse_shard(shard)?;
        let (k, n) = (usize::try_from(k)?, usize::try_from(n)?);
        anyhow::ensure!(n > 0 && k < n, "--shard {shard}: need 0 ≤ K < N");
        let indices: Vec<usize> = (k..runs.len()).step_by(n).collect();
        let reports = compute(&runs, &indices)?;
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let path = args.out.join(format!("sweep_{name}.shard-{k}-of-{n}.json"));
        let shard = SweepShard {
            param: name.clone(),
            seed: args.seed,
            shard: (k, n),
            total_points: runs.len(),
            points: indices
                .iter()
                .zip(reports)
                .map(|(&index, (point, report))| ShardPoint {
                    index,
                    point,
                    report,
                })
                .collect(),
        };
        crate::write_json(&path, &serde_json::to_value(&shard)?)?;
        note!(
            "needle sweep {name} shard {k}/{n}: {} of {} points; wrote {} (assemble with --merge)",
            shard.points.len(),
            runs.len(),
            path.display()
        );
        return Ok(());
    }
    let all: Vec<usize> = (0..runs.len()).collect();
    let reports = compute(&runs, &all)?;
    write_outputs(args, &name, &reports)
}

/// The shards of one sweep, checked to hold every point once, in the sweep's order.
fn merge(
    args: &SweepArgs,
    name: &str,
    total: usize,
) -> anyhow::Result<Vec<(String, Table21Report)>> {
    let mut slots: Vec<Option<(String, Table21Report)>> = (0..total).map(|_| None).collect();
    let mut shards_seen: Option<(usize, Vec<bool>)> = None;
    for path in &args.merge {
        let shard: SweepShard = steer::framework::json::load(path)?;
        let what = path.display();
        anyhow::ensure!(
            shard.param == name && shard.seed == args.seed && shard.total_points == total,
            "{what}: a shard of sweep `{}` seed {} ({} points), not of `{name}` seed {} ({total} points)",
            shard.param,
            shard.seed,
            shard.total_points,
            args.seed
        );
        let (k, n) = shard.shard;
        let (count, seen) = shards_seen.get_or_insert_with(|| (n, vec![false; n]));
        anyhow::ensure!(
            n == *count && k < n,
            "{what}: shard {k}/{n}, but the first shard is of {count}"
        );
        anyhow::ensure!(!seen[k], "{what}: shard {k}/{n} is given twice");
        seen[k] = true;
        for p in shard.points {
            anyhow::ensure!(
                p.index < total && p.index % n == k,
                "{what}: point {} does not belong to shard {k}/{n}",
                p.index
            );
            let slot = &mut slots[p.index];
            anyhow::ensure!(slot.is_none(), "{what}: point {} twice", p.index);
            *slot = Some((p.point, p.report));
        }
    }
    if let Some((n, seen)) = &shards_seen {
        let missing: Vec<String> = seen
            .iter()
            .enumerate()
            .filter(|(_, s)| !**s)
            .map(|(k, _)| format!("{k}/{n}"))
            .collect();
        anyhow::ensure!(missing.is_empty(), "shards missing: {}", missing.join(", "));
    }
    slots
        .into_iter()
        .enumerate()
        .map(|(i, s)| s.with_context(|| format!("point {i} is in no shard")))
        .collect()
}

fn write_outputs(
    args: &SweepArgs,
    name: &str,
    reports: &[(String, Table21Report)],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let csv_path = args.out.join(format!("sweep_{name}.csv"));
    let mut f = std::fs::File::create(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    writeln!(
        f,
        "point,kappa_true [1/m],kappa_guess [1/m],n,q_true [1/s],q_guess_factor,r_guess_factor,kappa [1/m],kappa_error [%],\
         q_error [%],r_error [%],total_qr_error [%],rms_position_error [mm],iterations,status,em_wall [s]"
    )?;
    for (label, r) in reports {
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
    crate::plot::sweep(&png, name, reports)?;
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
