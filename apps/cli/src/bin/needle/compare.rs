//! `needle compare`: EM with the magnetic and the bicycle needle models (thesis §2.8.2).

use std::path::PathBuf;

use clap::Args;
use steer::apps::thesis::{CompareSettings, CompareTrajectory, run_compare};

/// Options of `needle compare`.
#[derive(Debug, Args)]
pub(crate) struct CompareArgs {
    /// Trajectory: `t2` (constant turn) or `t2-naive` (crosses hᵀB = 0).
    #[arg(long, default_value = "t2", value_parser = steer_cli::choices::named::<CompareTrajectory>())]
    trajectory: CompareTrajectory,
    /// True κ of the simulated magnetic needle, 1/m.
    #[arg(long, default_value_t = 10.0)]
    kappa_true: f64,
    /// Seed of the simulated data.
    #[arg(long, default_value_t = 2)]
    seed: u64,
    /// Write the JSON report here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(crate) fn run(args: &CompareArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(&[("--json", args.json.as_deref(), true)], &[])?;
    let report = run_compare(&CompareSettings {
        trajectory: args.trajectory,
        seed: args.seed,
        kappa_true: args.kappa_true,
        ..CompareSettings::default()
    })?;
    let show = |f: &steer::apps::thesis::ModelFit| {
        format!(
            "{:?}: parameter {:.4} 1/m, tr(Q_p)/3 {:.3e}, tr(Q_h)/3 {:.3e}, tr(Q_B)/3 {:.3e}, log-likelihood {:.1}, status {}, {} iterations",
            f.model,
            f.parameter,
            f.q_block_traces[0],
            f.q_block_traces[1],
            f.q_block_traces[2],
            f.log_likelihood.unwrap_or(f64::NAN),
            serde_json::to_value(&f.status)
                .ok()
                .and_then(|v| v["status"].as_str().map(String::from))
                .unwrap_or_default(),
            f.iterations
        )
    };
    note!(
        "needle compare {:?}: min |hᵀB| along the truth {:.3}\n  {}\n  {}",
        args.trajectory,
        report.min_abs_h_dot_b,
        show(&report.mnm),
        show(&report.binm)
    );
    if let Some(target) = &args.json {
        crate::write_json(target, &steer::apps::report_json(&report)?)?;
    }
    Ok(())
}
