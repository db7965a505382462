//! `needle identify`: EM identification of the needle model's parameter, Q and R.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use steer::apps::recorded::RecordedFitSettings;
use steer::apps::thesis::{NeedleModelKind, Table21Settings, run_table21_with_progress};

/// Options of `needle identify`.
#[derive(Debug, Args)]
pub(crate) struct IdentifyArgs {
    /// Simulate the thesis's Table 2.1 study (identity measurement of all 9 states).
    #[arg(long, conflicts_with = "data")]
    simulate: bool,
    /// Identify from a recorded CSV file (schema in docs/guides/needle.md: `t [s]`, `input.*`, sensor columns).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Model to fit.
    #[arg(long, default_value = "mnm", value_parser = steer_cli::choices::named::<NeedleModelKind>())]
    model: NeedleModelKind,
    /// True κ of the simulation, 1/m.
    #[arg(long, default_value_t = 10.0, conflicts_with = "data")]
    kappa_true: f64,
    /// Initial guess of the parameter (κ or 1/ℓ), 1/m, within [1e-6, 1e6].
    #[arg(long, default_value_t = 15.0)]
    kappa_guess: f64,
    /// True Q (per second) and R of the simulation (the thesis sets R = Q).
    #[arg(long, default_value_t = 5e-7, conflicts_with = "data")]
    q_true: f64,
    /// Q guess as a multiple of Q_true.
    #[arg(long, default_value_t = 0.1, conflicts_with = "data")]
    q_guess_factor: f64,
    /// R guess as a multiple of R_true.
    #[arg(long, default_value_t = 10.0, conflicts_with = "data")]
    r_guess_factor: f64,
    /// Number of samples N over the 27 s insertion.
    #[arg(long, default_value_t = 100, conflicts_with = "data")]
    n: usize,
    /// Random seed of the simulated data.
    #[arg(long, default_value_t = 1, conflicts_with = "data")]
    seed: u64,
    /// EM iteration limit.
    #[arg(long, default_value_t = 100)]
    max_iterations: usize,
    /// EM tolerance: largest relative change of the parameter, Q and R between iterations.
    #[arg(long, default_value_t = 1e-3)]
    tolerance: f64,
    /// E-step: stop the IEKS when x₀ moves less than this many prior standard deviations.
    #[arg(long, default_value_t = 1e-2)]
    ieks_tolerance: f64,
    /// E-step: at most this many EKS passes per EM iteration (1 = plain EM).
    #[arg(long, default_value_t = 20)]
    ieks_passes: usize,
    /// Write the JSON report here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(crate) fn run(args: &IdentifyArgs) -> anyhow::Result<()> {
    let inputs: Vec<&std::path::Path> = args.data.iter().map(PathBuf::as_path).collect();
    steer_cli::output::check_outputs(&[("--json", args.json.as_deref(), true)], &inputs)?;
    let fit = RecordedFitSettings {
        model: args.model,
        parameter_guess: args.kappa_guess,
        max_iterations: args.max_iterations,
        tolerance: args.tolerance,
        ieks_tolerance: args.ieks_tolerance,
        ieks_passes: args.ieks_passes,
    };
    // the same checks for both paths: the EM settings are the same
    fit.validate()?;
    if let Some(path) = &args.data {
        return crate::recorded::identify(path, &fit, args.json.as_ref());
    }
    anyhow::ensure!(args.simulate, "give --simulate or --data FILE.csv");
    let cfg = Table21Settings {
        kappa_true: args.kappa_true,
        kappa_guess: args.kappa_guess,
        q_true: args.q_true,
        r_true: args.q_true,
        q_guess_factor: args.q_guess_factor,
        r_guess_factor: args.r_guess_factor,
        samples: args.n,
        seed: args.seed,
        max_iterations: args.max_iterations,
        tolerance: args.tolerance,
        ieks_tolerance: args.ieks_tolerance,
        ieks_max_passes: args.ieks_passes,
        ..Table21Settings::default()
    };
    let (bar, progress) = em_bar(
        &format!("EM on {} simulated samples", cfg.samples),
        cfg.max_iterations,
    );
    let report = run_table21_with_progress(&cfg, args.model, &progress);
    bar.finish_and_clear();
    let report = report.context("identification study")?;
    note!(
        "needle identify: {:?} fit, {} = {:.4} 1/m (true {}, error {:.3} %), Q = {:.3e} ({:.1} %), R = {:.3e} ({:.1} %)\n  \
         RMS position error {:.3} mm (raw measurements {:.3} mm), {} iterations, status {:?}, EM {:.1} ms",
        args.model,
        args.model.parameter_name(),
        report.parameter,
        cfg.kappa_true,
        report.parameter_error_percent,
        report.q,
        report.q_error_percent,
        report.r,
        report.r_error_percent,
        report.rms_position_error_mm,
        report.rms_measurement_error_mm,
        report.iterations,
        report.status,
        report.em_wall_seconds * 1e3
    );
    if let Some(target) = &args.json {
        crate::write_json(target, &report.to_json()?)?;
    }
    Ok(())
}

/// A bar on stderr over EM's iterations (up to `max_iterations`) with the last log-likelihood,
/// and the hook that advances it.
pub(crate) fn em_bar(
    message: &str,
    max_iterations: usize,
) -> (indicatif::ProgressBar, steer::observers::EmProgress) {
    let bar = indicatif::ProgressBar::new(max_iterations as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} {msg} [{bar:30}] {pos}/{len} iterations ({elapsed})",
    ) {
        bar.set_style(style);
    }
    bar.set_message(message.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    let hook_bar = bar.clone();
    let base = message.to_string();
    let progress = steer::observers::EmProgress::new(move |iteration, record| {
        hook_bar.set_position(iteration as u64);
        hook_bar.set_message(format!(
            "{base}, log-likelihood {:.6e}",
            record.log_likelihood
        ));
    });
    (bar, progress)
}
