//! Feasible paths: the Table 3.2 scenarios against the thesis's hardware numbers, infeasible
//! paths refused with where and by how much, and planned paths tracked to their targets.

use std::process::Command;

use nalgebra::{SVector, Vector3};
use steer::apps::StudyError;
use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track_path};
use steer::apps::thesis::{PlanStudySettings, Table32Settings, run_plan_study, run_table32};
use steer::controllers::feasibility::BindingLimit;
use steer::controllers::paths::Spline;

#[test]
fn table_3_2_averages_are_within_0_2_mm_of_the_thesis() {
    // Thesis Table 3.2 (hardware, after convergence): circle 0.56, S-turn 0.57, straight offset
    // 0.44 mm. Ten seeds each with noise (Table 2.2 × 0.05, docs/decisions/0007) and saturation;
    // measured 0.37, 0.46 and 0.30 mm (docs/decisions/0011).
    let r = run_table32(&Table32Settings::default()).unwrap();
    for row in &r.rows {
        assert_eq!(row.never_converged, 0, "{:?}", row.trajectory);
        assert!(
            row.avg_difference_mm.abs() < 0.2,
            "{}: {:.3} mm against the thesis's {:.2}",
            row.trajectory.name(),
            row.avg_mm.mean,
            row.thesis_mm[0]
        );
        // every scenario is feasible, the circle and S-turn at the curvature bound
        assert!(row.curvature_use <= 1.0 + 1e-6);
        // the estimator contributes little: the camera's 0.052 mm noise, filtered
        assert!(row.estimation_mm.mean < 0.1);
    }
}

#[test]
fn an_infeasible_path_is_refused_with_where_and_by_how_much() {
    // the earlier S-turn: ±8 mm over 20 mm of depth, turning radius near 5 mm against the
    // 51 mm that κ·B_max = 455 × 0.043 allows
    let path = Spline::through(&[
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.01),
        Vector3::new(0.008, 0.0, 0.03),
        Vector3::new(-0.008, 0.0, 0.05),
        Vector3::new(0.0, 0.0, 0.07),
        Vector3::new(0.0, 0.0, 0.08),
    ])
    .unwrap();
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let cfg = TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::Planned)
    };
    match run_track_path(&cfg, &path, x0) {
        Err(StudyError::Infeasible(v)) => {
            assert_eq!(v.limit, BindingLimit::Curvature);
            assert!(v.ratio > 5.0, "{v}");
            assert!(v.sigma_m > 0.01 && v.sigma_m < 0.08, "{v}");
            assert!(v.to_string().contains("σ ="), "{v}");
        }
        other => panic!("{:?}", other.map(|r| r.avg_error_mm)),
    }
    let r = run_track_path(
        &TrackSettings {
            allow_infeasible: true,
            ..cfg
        },
        &path,
        x0,
    )
    .unwrap();
    assert!(!r.feasibility.feasible && r.feasibility.violation().is_some());
}

#[test]
fn planned_insertions_end_within_the_clinical_target() {
    // 20 random scenes of 5 spheres: each plan is tracked with noise and saturation
    let r = run_plan_study(&PlanStudySettings {
        insertions: 20,
        ..PlanStudySettings::default()
    })
    .unwrap();
    assert!(
        r.planned >= 10,
        "{} planned, {:?}",
        r.planned,
        r.unreachable
    );
    assert_eq!(r.tracking_failures, 0);
    assert_eq!(r.final_below_2mm, Some(1.0));
    assert!(r.planning_ms.unwrap().median < 50.0);
}

/// `needle plan` from the origin along +z to `target` (mm), writing `json`.
fn plan_to(target: &str, json: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "plan",
        "--entry",
        "0,0,0",
        "--direction",
        "0,0,1",
        "--target",
        target,
        "--json",
        json.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    needle(&args)
}

/// Asserts that a command succeeded, showing its stderr otherwise.
fn succeeded(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn needle(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_needle"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn plan_then_track_from_the_command_line() {
    let dir = std::env::temp_dir().join(format!("steer_plan_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan = dir.join("plan.json");
    let png = dir.join("plan.png");
    let out = plan_to(
        "0,0,120",
        &plan,
        &[
            "--obstacle",
            "sphere:0,0,60,4",
            "--clearance",
            "2",
            "--plot",
            png.to_str().unwrap(),
        ],
    );
    succeeded(&out);
    let p: serde_json::Value = serde_json::from_slice(&std::fs::read(&plan).unwrap()).unwrap();
    assert_eq!(p["status"], "planned");
    assert!(p["end_error_m"].as_f64().unwrap() < 1e-4);
    assert!(p["min_clearance_m"].as_f64().unwrap() >= 0.002);
    assert_eq!(p["feasibility"]["feasible"], true);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let track = dir.join("track.json");
    let out = needle(&[
        "track",
        "--path",
        plan.to_str().unwrap(),
        "--noise",
        "--saturate",
        "--process-noise-scale",
        "0.05",
        "--json",
        track.to_str().unwrap(),
    ]);
    succeeded(&out);
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&track).unwrap()).unwrap();
    assert!(t["final_error_mm"].as_f64().unwrap() < 2.0);
    assert_eq!(t["config"]["trajectory"], "planned");
    // a target 5 mm deep and 30 mm aside is unreachable: a typed outcome and a failing status
    let bad = dir.join("bad.json");
    let out = plan_to("30,0,5", &bad, &[]);
    assert!(!out.status.success());
    let b: serde_json::Value = serde_json::from_slice(&std::fs::read(&bad).unwrap()).unwrap();
    assert_eq!(b["status"], "unreachable");
    assert_eq!(b["reason"], "too_sharp");
    assert_eq!(b["binding"], "curvature");
    // a hand-edited plan whose arc is too tight is refused by track, and runs when allowed
    let mut tight = p.clone();
    tight["segments"] = serde_json::json!([{
        "kind": "arc", "center_m": [-0.03, 0.0, 0.0], "radius_m": 0.03,
        "start_dir": [1.0, 0.0, 0.0], "heading": [0.0, 0.0, 1.0], "angle_rad": 1.0
    }]);
    let tight_file = dir.join("tight.json");
    std::fs::write(&tight_file, tight.to_string()).unwrap();
    let out = needle(&["track", "--path", tight_file.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("curvature") && err.contains("--allow-infeasible"),
        "{err}"
    );
    let out = needle(&[
        "track",
        "--path",
        tight_file.to_str().unwrap(),
        "--allow-infeasible",
        "--json",
        "-",
    ]);
    succeeded(&out);
    let t: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(t["feasibility"]["feasible"], false);
    // a plan whose pieces do not join is rejected with the piece named
    tight["segments"][0]["center_m"] = serde_json::json!([-0.03, 0.0, 0.01]);
    std::fs::write(&tight_file, tight.to_string()).unwrap();
    let out = needle(&["track", "--path", tight_file.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("segment 0"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
