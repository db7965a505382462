//! EM identification scenarios (thesis §2.5 and §2.8.2), through the library and the CLI.

use std::process::Command;

use steer::apps::thesis::{
    CompareSettings, CompareTrajectory, NeedleModelKind, Table21Settings, run_compare, run_table21,
};
use steer::framework::{Outcome, Reason};

#[test]
fn table21_default_run_reaches_the_thesis_accuracy() {
    // Thesis §2.5 (Table 2.1 defaults, N = 100): κ within 0.62 % of κ_true = 10 and RMS position
    // error ≈ 0.81 mm. The reference is the simulation's own truth (κ_true, the true states).
    let r = run_table21(&Table21Settings::default(), NeedleModelKind::Mnm).unwrap();
    assert!(
        r.parameter_error_percent < 0.62,
        "κ = {} ({} %)",
        r.parameter,
        r.parameter_error_percent
    );
    assert!(
        r.rms_position_error_mm < 0.81,
        "RMS {} mm",
        r.rms_position_error_mm
    );
    // the smoother must beat the raw measurements it was given
    assert!(r.rms_position_error_mm < r.rms_measurement_error_mm);
    assert!(r.status.is_converged(), "{:?}", r.status);
    // Q and R recovered from 10× and 0.1× wrong guesses (thesis: total error 157 % → 26 % with N)
    assert!(
        r.total_qr_error_percent < 30.0,
        "{} %",
        r.total_qr_error_percent
    );
}

#[test]
fn em_does_not_report_convergence_at_a_saddle_where_r_stays_at_a_tiny_guess() {
    // One of the seeded bad starts of `examples/em_bad_guesses.rs`: R guessed at 1.5 % of the
    // truth, Q at 866×. Plain EM met its convergence test after 4 iterations with R still at
    // 1.47 % of the truth and Q at 7.7× (a saddle: R ×10 raises the likelihood). The reference
    // is the simulation's own truth: a fit that converges must land within a factor of 2.
    let start = Table21Settings {
        kappa_guess: 20.080476847888075,
        q_guess_factor: 866.3702907149834,
        r_guess_factor: 0.014744949092757037,
        ..Table21Settings::default()
    };
    let r = run_table21(&start, NeedleModelKind::Mnm).unwrap();
    let (r_ratio, q_ratio) = (r.r / r.config.r_true, r.q / r.config.q_true);
    assert!(
        r.status.is_converged() && (0.5..=2.0).contains(&r_ratio) && (0.5..=2.0).contains(&q_ratio),
        "{:?} after {} iterations with R at {r_ratio:.4} and Q at {q_ratio:.4} of the truth",
        r.status,
        r.iterations
    );
}

#[test]
fn bicycle_model_reports_its_singularity_on_t2_naive() {
    let r = run_compare(&CompareSettings {
        trajectory: CompareTrajectory::T2Naive,
        ..CompareSettings::default()
    })
    .unwrap();
    assert!(
        r.min_abs_h_dot_b < 0.01,
        "the truth must cross hᵀB = 0 ({})",
        r.min_abs_h_dot_b
    );
    assert_eq!(
        r.binm.status.reason(),
        Some(Reason::SingularModel),
        "{:?}",
        r.binm.status
    );
    assert!(
        !matches!(r.mnm.status, Outcome::Diverged { .. }),
        "{:?}",
        r.mnm.status
    );
    assert!(r.binm.parameter.is_finite() && r.binm.q_block_traces.iter().all(|v| v.is_finite()));
}

#[test]
fn simulate_then_identify_from_the_csv_file() {
    let dir = std::env::temp_dir().join(format!("steer_identify_{}", std::process::id()));
    let data = dir.join("needle.csv");
    crate::recorded::simulate_into(&data);
    let out = Command::new(env!("CARGO_BIN_EXE_needle"))
        .args([
            "identify",
            "--model",
            "mnm",
            "--max-iterations",
            "3",
            "--json",
            "-",
            "--data",
        ])
        .arg(&data)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["iterations"], 3);
    assert!(v["parameter"].as_f64().unwrap().is_finite());
    assert_eq!(v["r"].as_array().unwrap().len(), 2); // camera and field
    assert_eq!(v["status"]["status"], "iteration_limit");
    // a malformed file is reported with its line
    std::fs::write(
        dir.join("bad.csv"),
        "t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s]\n0,oops,0,0,0\n",
    )
    .unwrap();
    let bad = Command::new(env!("CARGO_BIN_EXE_needle"))
        .args(["identify", "--data"])
        .arg(dir.join("bad.csv"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("bad.csv:2:2"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
