//! The needle through an eMNS and the `emns` command line.

use std::process::Command;

use steer::adapters::emns::Calibration;
use steer::apps::coils::{EmnsSettings, run_track_emns};
use steer::apps::needle::{TrackSettings, TrackTrajectory};

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(crate::WORKSPACE)
        .join("data/emns")
        .join(name)
}

#[test]
fn the_needle_through_the_octomag_tracks_like_the_uniform_field() {
    // the straight line placed in the OctoMag's ±10 mm box: 19.2 mm of its 60 mm fit
    let cal = Calibration::load(&data("octomag.yaml")).unwrap();
    let cfg = TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::StraightOffset)
    };
    let settings = EmnsSettings {
        max_current_a: 20.0,
        ..EmnsSettings::default()
    };
    let r = run_track_emns(&cfg, &cal, &settings).unwrap();
    assert!(
        (r.tracked_length_m - 0.0192).abs() < 2e-4,
        "{}",
        r.tracked_length_m
    );
    // measured 2.723 mm through the coils against 2.737 mm with the uniform field
    assert!(
        (r.emns.avg_error_mm - r.uniform.avg_error_mm).abs() < 0.1,
        "{} vs {}",
        r.emns.avg_error_mm,
        r.uniform.avg_error_mm
    );
    assert!(r.peak_current_a <= 20.0 + 1e-9);
    assert_eq!(r.saturated_commands, 0);
    // the driver's 50 ms lag and the allocation at the estimate: well below a millitesla on
    // average (measured 0.68 mT against commands of tens of mT)
    assert!(r.mean_field_error_t < 1e-3, "{}", r.mean_field_error_t);
    // the OctoMag's gradients pull on the 5.7e-3 A·m² tip magnet: millinewtons
    assert!(
        r.max_force_n > 1e-3 && r.max_force_n < 2e-2,
        "{}",
        r.max_force_n
    );
    // a calibration without 8 coils is refused
    let mut three = cal.clone();
    three.coils.truncate(3);
    assert!(run_track_emns(&cfg, &three, &settings).is_err());
}

fn emns(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_emns"))
        .args(args)
        .output()
        .unwrap()
}

/// Runs `emns` with `args`, which succeeds, and reads the JSON it prints.
fn emns_json(args: &[&str]) -> serde_json::Value {
    let out = emns(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_emns_command_line_composes_with_json() {
    let octomag = data("octomag.yaml");
    let cal = octomag.to_str().unwrap();
    let v = emns_json(&[
        "field",
        "--calibration",
        cal,
        "--currents",
        "1,0,0,0,0,0,0,0",
        "--at",
        "0,0,0",
        "--json",
        "-",
    ]);
    // coil 0 at the centre, from the independent reference (adapters/emns/tests/reference)
    let bx = v["field_t"][0].as_f64().unwrap();
    assert!((bx + 0.001353061539547324).abs() < 1e-15, "{bx}");
    assert_eq!(v["actuation"].as_array().unwrap().len(), 8);
    assert_eq!(v["actuation"][0].as_array().unwrap().len(), 8);
    assert_eq!(v["in_workspace"], true);
    let g = &v["gradient_t_per_m"];
    let trace: f64 = (0..3).map(|i| g[i][i].as_f64().unwrap()).sum();
    assert!(trace.abs() < 1e-12);
    let v = emns_json(&[
        "allocate",
        "--calibration",
        cal,
        "--field",
        "0,20,0",
        "--at",
        "1,2,3",
        "--json",
        "-",
    ]);
    assert_eq!(v["status"]["status"], "exact");
    assert!((v["achieved_field_t"][1].as_f64().unwrap() - 0.02).abs() < 1e-11);
    assert!(v["miss_t"].as_f64().unwrap() < 1e-11);
    for key in ["currents_a", "achieved_gradient5_t_per_m", "solver"] {
        assert!(v.get(key).is_some(), "{key}");
    }
    let out = emns(&[
        "allocate",
        "--calibration",
        cal,
        "--field",
        "0,0,200",
        "--at",
        "0,0,0",
        "--max-current",
        "5",
        "--json",
        "-",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"]["status"], "out_of_reach");
    let dir = std::env::temp_dir().join(format!("steer_emns_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("map.png");
    let out = emns(&[
        "map",
        "--calibration",
        cal,
        "--currents",
        "5,0,0,0,-5,0,0,0",
        "--plane",
        "z=0",
        "--points",
        "11",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // a malformed file names the key
    let bad = dir.join("bad.yaml");
    std::fs::write(
        &bad,
        "Coil_List: [Coil_0]\nCoil_0: {Source_List: [Src_0]}\n",
    )
    .unwrap();
    let out = emns(&[
        "field",
        "--calibration",
        bad.to_str().unwrap(),
        "--currents",
        "1",
        "--at",
        "0,0,0",
        "--json",
        "-",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("Coil_0: missing key Src_0"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_clinical_array_is_what_its_script_says() {
    // 8 point dipoles at the corners of a 0.7 m cube pointing at the centre, 1 mT/A on axis:
    // at the centre coil k gives 1 mT along its own direction
    let cal = Calibration::load(&data("clinical_cube8.yaml")).unwrap();
    assert_eq!(cal.coils.len(), 8);
    for (k, coil) in cal.coils.iter().enumerate() {
        let mut currents = [0.0; 8];
        currents[k] = 1.0;
        let b = cal
            .field(&currents, &nalgebra::Vector3::zeros(), true)
            .unwrap();
        let d = coil.sources[0].direction;
        assert!((b - d * 1e-3).norm() < 1e-15, "coil {k}: {b}");
    }
}

#[test]
fn the_catheter_through_the_octomag_keeps_the_closed_loop_accuracy() {
    // the cube's centre at the OctoMag's; the gradient pulls on the tip magnet (a tip force in
    // the rod). Measured: 0.186 mm closed loop (0.136 mm with the uniform field), forces up to
    // 0.6 mN, every frame's fixed point settled
    let cal = Calibration::load(&data("octomag.yaml")).unwrap();
    let settings = steer::apps::catheter::CatheterEmnsSettings {
        max_current_a: 20.0,
        ..Default::default()
    };
    let r = steer::apps::catheter::run_catheter_track_emns(
        &steer::apps::catheter::CatheterTrackSettings::default(),
        &cal,
        &settings,
    )
    .unwrap();
    assert!(r.emns.mean_error_mm < 0.33, "{}", r.emns.mean_error_mm); // the thesis's closed loop
    assert!((r.uniform.mean_error_mm - 0.136).abs() < 0.01);
    assert_eq!(r.unsettled_frames, 0);
    assert!(
        r.max_force_n > 1e-4 && r.max_force_n < 2e-3,
        "{}",
        r.max_force_n
    );
    assert!(r.peak_current_a <= 20.0);
}

#[test]
fn the_emns_command_line_refuses_what_has_no_right_answer() {
    // each of these exited 0 with nulls in the JSON, spun for ever, or aborted; now each exits
    // non-zero naming what is wrong, and writes nothing
    let octomag = data("octomag.yaml");
    let cal = octomag.to_str().unwrap();
    let dir = std::env::temp_dir().join(format!("steer-emns-refusals-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bomb = dir.join("bomb.yaml");
    std::fs::write(
        &bomb,
        "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nc: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n",
    )
    .unwrap();
    let png = dir.join("map.png");
    let png = png.to_str().unwrap();
    let bomb = bomb.to_str().unwrap();
    let field = |at: &str, calibration: &str| {
        vec![
            "field",
            "--calibration",
            calibration,
            "--currents",
            "1,0,0,0,0,0,0,0",
            "--at",
            at,
            "--json",
            "-",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (field("1e300,0,0", cal), "--at"),
        (field("0,0,0", bomb), "alias"),
        (field("0,0,0", "/dev/zero"), "limit"),
        (
            [
                "allocate",
                "--calibration",
                cal,
                "--field",
                "10,0,0",
                "--at",
                "1e300,0,0",
                "--json",
                "-",
            ]
            .map(String::from)
            .to_vec(),
            "--at",
        ),
        (
            [
                "allocate",
                "--calibration",
                cal,
                "--field",
                "10,0,0",
                "--at",
                "0,0,0",
                "--max-current",
                "1e308",
                "--json",
                "-",
            ]
            .map(String::from)
            .to_vec(),
            "--max-current",
        ),
        (
            [
                "map",
                "--calibration",
                cal,
                "--currents",
                "1,0,0,0,0,0,0,0",
                "--plane",
                "z=nan",
                "--plot",
                png,
            ]
            .map(String::from)
            .to_vec(),
            "--plane",
        ),
        (
            [
                "map",
                "--calibration",
                cal,
                "--currents",
                "1,0,0,0,0,0,0,0",
                "--points",
                "2000",
                "--plot",
                png,
            ]
            .map(String::from)
            .to_vec(),
            "--points",
        ),
    ];
    for (args, needle) in cases {
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = emns(&argv);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{argv:?}: {err}");
        assert!(err.contains(needle), "{argv:?}: {err}");
        assert!(
            out.stdout.is_empty(),
            "{argv:?}: wrote {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
