//! Data types: CSV and JSON round trips, malformed input with file/line/column, Gaussians,
//! truth simulation through a zero-order-hold schedule.
#![expect(
    clippy::float_cmp,
    reason = "zero-order hold returns stored values exactly"
)]
#![expect(clippy::panic, reason = "test helper reports an unexpected error kind")]

mod common;

use nalgebra::{SMatrix, SVector};
use steer_framework::gaussian::make_symmetric_psd;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{
    AdaptiveMethod, AdaptiveSettings, CovarianceError, DataError, Gaussian, InputSchedule, Signal,
    Trajectory, json, simulate,
};

const XY: [Signal; 2] = [Signal::new("x", "m"), Signal::new("v", "m/s")];

fn parse_position(e: &DataError) -> (u64, u64) {
    match e {
        DataError::Parse { line, column, .. } => (*line, *column),
        other => panic!("expected a parse error, got {other}"),
    }
}

#[test]
fn trajectory_csv_round_trip_is_exact() {
    let mut tr = Trajectory::<2>::new();
    for k in 0..50 {
        let t = k as f64 * 0.1;
        tr.push(t, SVector::from([t.sin() * 1e-3, 1.0 / 3.0 + t]))
            .unwrap();
    }
    let mut buf = Vec::new();
    tr.write_csv(&mut buf, &XY).unwrap();
    let back = Trajectory::<2>::read_csv(buf.as_slice(), &XY).unwrap();
    assert_eq!(back, tr); // `{:e}` formatting round-trips f64 exactly
}

#[test]
fn malformed_trajectory_csv_names_line_and_column() {
    let cases: [(&str, (u64, u64)); 6] = [
        ("t [s],x [m]\n0,1\n", (1, 3)),                    // missing column
        ("t [s],x [m],v [m/s]\n0,1,2\n1,2,NaN\n", (3, 3)), // non-finite
        ("t [s],x [m],v [m/s]\n0,1,2\n0,2,3\n", (3, 1)),   // time not increasing
        ("t [s],x [mm],v [m/s]\n0,1,2\n", (1, 2)),         // wrong unit
        ("t [s],x [m],v [m/s]\n0,1,2\n1,2\n", (3, 0)),     // short row
        ("t [s],x [m],v [m/s]\n0,1,2\n1,2,x3\n", (3, 3)),  // not a number
    ];
    for (text, expected) in cases {
        let err = Trajectory::<2>::read_csv(text.as_bytes(), &XY).unwrap_err();
        assert_eq!(parse_position(&err), expected, "{text:?}: {err}");
    }
}

#[test]
fn file_errors_name_the_file() {
    let path = std::env::temp_dir().join("steer_test_missing_dir/none.csv");
    let err = Trajectory::<2>::load_csv(&path, &XY).unwrap_err();
    assert!(err.to_string().contains("none.csv"), "{err}");
    let bad = std::env::temp_dir().join("steer_test_bad.csv");
    std::fs::write(&bad, "t [s],x [m],v [m/s]\n0,1,oops\n").unwrap();
    let err = Trajectory::<2>::load_csv(&bad, &XY).unwrap_err();
    assert!(
        err.to_string()
            .ends_with("steer_test_bad.csv:2:3: `oops` is not a number"),
        "{err}"
    );
}

#[test]
fn multirate_log_round_trips_and_keeps_order() {
    // camera at 6 Hz, field at 18 Hz over 1 s, as in the thesis's Chapter 2 rig
    let mut log = MeasurementLog::new(vec![
        SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")]),
        SensorChannel::new(
            "field",
            &[
                Signal::new("Bx", ""),
                Signal::new("By", ""),
                Signal::new("Bz", ""),
            ],
        ),
    ])
    .expect("distinct, named sensors");
    for k in 0..=18 {
        let t = k as f64 / 18.0;
        if k % 3 == 0 {
            log.push(t, 0, vec![t * 1e-3, -t * 2e-3]).unwrap();
        }
        log.push(t, 1, vec![t.cos(), t.sin(), 0.0]).unwrap();
    }
    let mut buf = Vec::new();
    log.write_csv(&mut buf).unwrap();
    let text = String::from_utf8(buf.clone()).unwrap();
    assert_eq!(text.lines().count(), 1 + 19); // one row per distinct time
    let back = MeasurementLog::read_csv(buf.as_slice()).unwrap();
    assert_eq!(back, log);
    assert_eq!(back.samples::<2>("camera").unwrap().len(), 7);
    assert_eq!(back.samples::<3>("field").unwrap().len(), 19);
    assert!(back.samples::<2>("field").is_err()); // wrong dimension is an error, not a truncation
    // JSON round trip too (exact: serde_json's float_roundtrip feature)
    let json_text = serde_json::to_string(&log).unwrap();
    assert_eq!(json::from_str::<MeasurementLog>(&json_text).unwrap(), log);
}

#[test]
fn malformed_measurement_csv_is_rejected_with_position() {
    let cases: [(&str, (u64, u64)); 5] = [
        ("time,cam.px\n0,1\n", (1, 1)),           // first column not t
        ("t [s],px\n0,1\n", (1, 2)),              // not sensor.output
        ("t [s],a.x,b.y,a.z\n0,1,2,3\n", (1, 4)), // sensor columns not adjacent
        ("t [s],cam.px,cam.py\n0,1,\n", (2, 3)),  // half-filled sensor
        ("t [s],cam.px,cam.py\n1,1,2\n0.5,1,2\n", (3, 1)), // time going backwards
    ];
    for (text, expected) in cases {
        let err = MeasurementLog::read_csv(text.as_bytes()).unwrap_err();
        assert_eq!(parse_position(&err), expected, "{text:?}: {err}");
    }
    let mut log = MeasurementLog::new(vec![SensorChannel::new("cam", &[Signal::new("px", "m")])])
        .expect("distinct, named sensors");
    assert!(log.push(0.0, 1, vec![1.0]).is_err());
    assert!(log.push(0.0, 0, vec![1.0, 2.0]).is_err());
    assert!(log.push(0.0, 0, vec![f64::INFINITY]).is_err());
}

#[test]
fn input_schedule_is_zero_order_hold() {
    let mut s = InputSchedule::<1>::new();
    s.push(0.0, SVector::from([1.0])).unwrap();
    s.push(1.0, SVector::from([2.0])).unwrap();
    s.push(3.0, SVector::from([3.0])).unwrap();
    assert_eq!(s.at(0.0).unwrap()[0], 1.0);
    assert_eq!(s.at(0.999_999).unwrap()[0], 1.0);
    assert_eq!(s.at(1.0).unwrap()[0], 2.0);
    assert_eq!(s.at(100.0).unwrap()[0], 3.0);
    assert!(s.at(f64::NAN).is_err());
    assert!(s.push(2.0, SVector::from([0.0])).is_err());
    assert!(InputSchedule::<1>::new().at(0.0).is_err());
}

#[test]
fn simulate_through_switches_is_exact_for_piecewise_linear_motion() {
    // ẋ = v with v switching: x is piecewise linear; samples straddle the switches.
    let mut u = InputSchedule::<1>::new();
    for (t, v) in [(0.0, 1.0), (0.25, -1.0), (0.6, 0.5)] {
        u.push(t, SVector::from([v])).unwrap();
    }
    let samples: Vec<f64> = (0..=10).map(|k| k as f64 * 0.1).collect();
    let (traj, _) = simulate(
        AdaptiveMethod::Dop853,
        &common::Integrator1,
        &SVector::from([0.0]),
        &u,
        &SVector::zeros(),
        &samples,
        &AdaptiveSettings::default(),
    )
    .unwrap();
    for (t, x) in traj.times.iter().zip(&traj.states) {
        let exact = if *t <= 0.25 {
            *t
        } else if *t <= 0.6 {
            0.25 - (t - 0.25)
        } else {
            -0.1 + 0.5 * (t - 0.6)
        };
        assert!((x[0] - exact).abs() < 1e-12, "t = {t}: {} vs {exact}", x[0]);
    }
    let err = simulate(
        AdaptiveMethod::Dop853,
        &common::Integrator1,
        &SVector::from([0.0]),
        &u,
        &SVector::zeros(),
        &[0.5, 0.4],
        &AdaptiveSettings::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("does not follow"), "{err}");
}

#[test]
fn gaussian_validation_and_repair() {
    let mean = SVector::from([0.0, 0.0]);
    assert!(matches!(
        Gaussian::new(mean, SMatrix::<f64, 2, 2>::new(1.0, 0.5, 0.4, 1.0)),
        Err(CovarianceError::NotSymmetric { row: 0, col: 1, .. })
    ));
    assert!(matches!(
        Gaussian::new(SVector::from([f64::NAN, 0.0]), SMatrix::identity()),
        Err(CovarianceError::NonFinite {
            which: "mean",
            row: 0,
            ..
        })
    ));
    let g = Gaussian::new(mean, SMatrix::<f64, 2, 2>::new(2.0, 1.0, 1.0, 2.0)).unwrap();
    // log density at (1, 1): Σ⁻¹ = [[2, −1], [−1, 2]]/3, quadratic form = 2/3, det = 3
    let expected = -0.5 * (2.0 / 3.0 + 3.0f64.ln() + 2.0 * (2.0 * std::f64::consts::PI).ln());
    assert!((g.log_pdf(&SVector::from([1.0, 1.0])).unwrap() - expected).abs() < 1e-14);
    let json_text = serde_json::to_string(&g).unwrap();
    assert_eq!(json::from_str::<Gaussian<2>>(&json_text).unwrap(), g);
    // repair reports what it changed
    let mut p = SMatrix::<f64, 2, 2>::new(1.0, 0.0, 1e-3, -1e-6);
    let repair = make_symmetric_psd(&mut p, 0.0).unwrap();
    assert_eq!(repair.clipped, 1);
    assert!((repair.asymmetry - 1e-3).abs() < 1e-15);
    assert!((p - p.transpose()).abs().max() < 1e-18);
}

/// Every deserialized data type goes through its constructor's checks: what a hand-edited or
/// corrupted JSON file holds is refused with what is wrong, never accepted to panic later.
#[test]
fn json_data_are_validated_as_their_constructors_validate() {
    let channel = r#"{"name": "camera", "outputs": [{"name": "px", "unit": "m"}]}"#;
    for (text, needle) in [
        // a record of sensor 5 of 1
        (
            format!(
                r#"{{"channels": [{channel}], "records": [{{"t": 0.0, "sensor": 5, "value": [1.0]}}]}}"#
            ),
            "record 0: sensor index 5 out of range",
        ),
        // the wrong number of values
        (
            format!(
                r#"{{"channels": [{channel}], "records": [{{"t": 0.0, "sensor": 0, "value": [1.0, 2.0]}}]}}"#
            ),
            "2 values given, the sensor has 1 outputs",
        ),
        // out of time order
        (
            format!(
                r#"{{"channels": [{channel}], "records": [{{"t": 1.0, "sensor": 0, "value": [1.0]}}, {{"t": 0.5, "sensor": 0, "value": [1.0]}}]}}"#
            ),
            "record 1: camera: time 0.5 s precedes",
        ),
        // one sensor twice
        (
            format!(r#"{{"channels": [{channel}, {channel}], "records": []}}"#),
            "listed twice",
        ),
    ] {
        let err = json::from_str::<MeasurementLog>(&text)
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{needle}\n  got: {err}");
    }
    // a schedule with 3 times and 1 value, or times that go back
    let err = json::from_str::<InputSchedule<1>>(r#"{"times": [0, 1, 2], "values": [[1.0]]}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("3 times and 1 values"), "{err}");
    let err = json::from_str::<InputSchedule<1>>(r#"{"times": [1, 0], "values": [[1.0], [2.0]]}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("does not follow"), "{err}");
    // a trajectory of mismatched lengths
    let err = json::from_str::<Trajectory<1>>(r#"{"times": [0, 1], "states": [[1.0]]}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("2 times and 1 states"), "{err}");
    // an indefinite covariance (eigenvalues 3 and −1)
    let err = json::from_str::<Gaussian<2>>(r#"{"mean": [0, 0], "cov": [1, 2, 2, 1]}"#)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("semidefinite") || err.contains("eigenvalue"),
        "{err}"
    );
    // and the valid ones still round-trip exactly
    let g = Gaussian::new(
        SVector::from([1.0, 2.0]),
        SMatrix::<f64, 2, 2>::new(2.0, 0.5, 0.5, 1.0),
    )
    .unwrap();
    let back: Gaussian<2> = json::from_str(&serde_json::to_string(&g).unwrap()).unwrap();
    assert_eq!(back, g);
    let mut log = MeasurementLog::new(vec![SensorChannel::new(
        "camera",
        &[Signal::new("px", "m")],
    )])
    .expect("distinct, named sensors");
    log.push(0.0, 0, vec![1.0]).unwrap();
    log.push(0.1, 0, vec![2.0]).unwrap();
    let back: MeasurementLog = json::from_str(&serde_json::to_string(&log).unwrap()).unwrap();
    assert_eq!(back, log);
}

#[test]
fn a_trajectory_of_mismatched_lengths_is_not_saved_truncated() {
    let tr = Trajectory::<1> {
        times: vec![0.0, 1.0, 2.0],
        states: vec![SVector::from([1.0])],
    };
    let mut out = Vec::new();
    let err = tr
        .write_csv(&mut out, &[Signal::new("x", "m")])
        .unwrap_err()
        .to_string();
    assert!(err.contains("3 times and 1 values"), "{err}");
    assert!(out.is_empty());
}
