//! EM on the Table 2.1 study from random bad starting guesses, as a new user would try it: κ
//! from 1 to 100 1/m, Q and R from 10⁻³ to 10³ of the truth (log-uniform, seeded). Counts how the
//! runs end, and whether any reports `converged` with a noise estimate collapsed below 10⁻³ of
//! the truth (docs/decisions/0010). Prints a JSON summary as its last line.
//!
//! `cargo run --release --example em_bad_guesses [-- RUNS]` (default 1000 runs).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use steer::apps::thesis::{NeedleModelKind, Table21Settings, run_table21};
use steer::framework::Outcome;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: usize = std::env::args().nth(1).map_or(Ok(1000), |s| s.parse())?;
    let mut rng = StdRng::seed_from_u64(2026);
    let mut log_uniform = |lo: f64, hi: f64| 10f64.powf(rng.random_range(lo.log10()..=hi.log10()));
    let configs: Vec<Table21Settings> = (0..runs)
        .map(|_| Table21Settings {
            kappa_guess: log_uniform(1.0, 100.0),
            q_guess_factor: log_uniform(1e-3, 1e3),
            r_guess_factor: log_uniform(1e-3, 1e3),
            ..Table21Settings::default()
        })
        .collect();
    let reports: Vec<_> = configs
        .par_iter()
        .map(|c| run_table21(c, NeedleModelKind::Mnm))
        .collect();
    let (mut converged, mut limit, mut stalled, mut diverged, mut collapsed, mut errors) =
        (0, 0, 0, 0, 0, 0);
    let (mut converged_collapsed, mut non_finite, mut degenerate_any) = (0, 0, 0);
    let mut worst_r_ratio = f64::INFINITY;
    // converged runs whose noise is off by more than a factor of 2 (the thesis's EM lands
    // within a few percent from its own start)
    let (mut converged_off, mut converged_off_guesses) = (0, Vec::new());
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    for r in &reports {
        let Ok(r) = r else {
            errors += 1;
            continue;
        };
        if !(r.parameter.is_finite() && r.q.is_finite() && r.r.is_finite()) {
            non_finite += 1;
        }
        let degenerate = r.r < 1e-3 * r.config.r_true || r.q < 1e-3 * r.config.q_true;
        if degenerate {
            degenerate_any += 1;
        }
        worst_r_ratio = worst_r_ratio.min(r.r / r.config.r_true);
        match &r.status {
            Outcome::Converged => {
                converged += 1;
                if degenerate {
                    converged_collapsed += 1;
                }
                let off = |ratio: f64| !(0.5..=2.0).contains(&ratio);
                if off(r.r / r.config.r_true) || off(r.q / r.config.q_true) {
                    converged_off += 1;
                    converged_off_guesses.push(serde_json::json!({
                        "r_guess_factor": r.config.r_guess_factor,
                        "q_guess_factor": r.config.q_guess_factor,
                        "kappa_guess": r.config.kappa_guess,
                        "r_over_truth": r.r / r.config.r_true,
                        "q_over_truth": r.q / r.config.q_true,
                        "iterations": r.iterations,
                    }));
                }
            }
            Outcome::IterationLimit => limit += 1,
            Outcome::Stalled { .. } => stalled += 1,
            Outcome::Diverged { reason, .. } => {
                diverged += 1;
                if *reason == steer::framework::Reason::CollapsedNoise {
                    collapsed += 1;
                }
                *reasons.entry(format!("{reason:?}")).or_default() += 1;
            }
            _ => {}
        }
    }
    let summary = serde_json::json!({
        "runs": runs,
        "converged": converged,
        "iteration_limit": limit,
        "stalled": stalled,
        "diverged": diverged,
        "diverged_reasons": reasons,
        "collapsed_noise_reported": collapsed,
        "converged_with_noise_below_1e-3_of_truth": converged_collapsed,
        "any_status_with_noise_below_1e-3_of_truth": degenerate_any,
        "smallest_r_over_truth": worst_r_ratio,
        "converged_with_noise_off_by_more_than_2x": converged_off,
        "converged_off_cases": converged_off_guesses,
        "non_finite_estimates": non_finite,
        "errors": errors,
    });
    println!("{summary}");
    Ok(())
}
