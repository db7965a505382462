//! `needle demo` end to end: exit status, JSON summary, CSV files readable by the library, PNG.

use std::path::PathBuf;
use std::process::Command;

use steer::framework::{Plant, Trajectory};
use steer::plants::MagneticNeedle;

fn run_demo(out: &PathBuf, extra: &[&str]) -> serde_json::Value {
    let output = Command::new(env!("CARGO_BIN_EXE_needle"))
        .args(["demo", "--out"])
        .arg(out)
        .args(["--json", "-"])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

#[test]
fn demo_writes_consistent_outputs() {
    let out = std::env::temp_dir().join(format!("steer_demo_{}", std::process::id()));
    let summary = run_demo(&out, &[]);
    // 2 mm/s for 27 s: the path is 54 mm long (constant speed, |h| = 1); the sum of chords
    // between 0.1 s samples falls short of the arc by O(κ² Δs²), far below 1e-4 mm
    let length = summary["path_length_mm"].as_f64().unwrap();
    assert!((length - 54.0).abs() < 1e-4, "{length}");
    assert!(summary["max_unit_norm_drift"].as_f64().unwrap() < 1e-9);
    // the fixed-step RK4 map and the adaptive truth agree far below a camera pixel (0.1 mm)
    assert!(
        summary["max_rk4_vs_dop853_position_gap_mm"]
            .as_f64()
            .unwrap()
            < 1e-4
    );
    // the trajectory CSV loads back with the plant's own signal names and units
    let traj = Trajectory::<9>::load_csv(
        &out.join("needle_s_turn.csv"),
        &MagneticNeedle::default().states(),
    )
    .unwrap();
    assert_eq!(traj.len(), summary["samples"].as_u64().unwrap() as usize);
    let last = traj.states.last().unwrap();
    let final_mm = summary["final_position_mm"].as_array().unwrap();
    assert!((last[0] * 1e3 - final_mm[0].as_f64().unwrap()).abs() < 1e-12);
    // the plot is a real PNG
    let png = std::fs::read(out.join("needle_s_turn.png")).unwrap();
    assert!(png.len() > 10_000 && png.starts_with(b"\x89PNG"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn demo_rejects_bad_arguments_with_a_message() {
    let output = Command::new(env!("CARGO_BIN_EXE_needle"))
        .args(["demo", "--no-plot", "--kappa=-3", "--out"])
        .arg(std::env::temp_dir().join("steer_demo_bad"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("--kappa"));
}

#[test]
fn catheter_shape_reports_the_default_catheter() {
    // docs/design/catheter-rod.md, regression values: horizontal base, L = 50 mm, B = (0, 10, 10) mT → p(L) = (46.8471, 12.7913, 7.3423) mm
    let output = Command::new(env!("CARGO_BIN_EXE_catheter"))
        .args([
            "shape", "--length", "50", "--field", "0,10,10", "--json", "-",
        ])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let tip: Vec<f64> = v["tip_position_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (got, want) in tip.iter().zip([46.8471, 12.7913, 7.3423]) {
        assert!((got - want).abs() < 1e-4, "{tip:?}");
    }
    assert_eq!(v["status"], "converged");
    assert_eq!(v["shape_mm"].as_array().unwrap().len(), 51);
    // bad input is an error with a message, never a pose
    let bad = Command::new(env!("CARGO_BIN_EXE_catheter"))
        .args(["shape", "--length=-5"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("free length"));
}
