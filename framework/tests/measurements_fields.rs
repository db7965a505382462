//! A `MeasurementLog` or `InputSchedule` built through its public fields with inconsistent
//! contents is refused with the record named, never a panic (before: index panics in
//! `save_csv`, `samples`, the estimators' grid and `at`).

use nalgebra::SVector;
use steer_framework::measurements::{MeasurementLog, MeasurementRecord, SensorChannel};
use steer_framework::{InputSchedule, Signal};

fn log_with(record: MeasurementRecord) -> MeasurementLog {
    let mut log = MeasurementLog::new(vec![SensorChannel::new(
        "camera",
        &[Signal::new("px", "m"), Signal::new("py", "m")],
    )]);
    log.records.push(record);
    log
}

#[test]
fn inconsistent_logs_are_refused_naming_the_record() {
    let cases = [
        (
            MeasurementRecord {
                t: 0.0,
                sensor: 5,
                value: vec![0.0, 0.0],
            },
            "out of range",
        ),
        (
            MeasurementRecord {
                t: 0.0,
                sensor: 0,
                value: vec![0.0],
            },
            "1 values",
        ),
        (
            MeasurementRecord {
                t: 0.0,
                sensor: 0,
                value: vec![0.0, 0.0, 0.0],
            },
            "3 values",
        ),
        (
            MeasurementRecord {
                t: f64::NAN,
                sensor: 0,
                value: vec![0.0, 0.0],
            },
            "not finite",
        ),
        (
            MeasurementRecord {
                t: 0.0,
                sensor: 0,
                value: vec![f64::INFINITY, 0.0],
            },
            "not finite",
        ),
    ];
    for (record, words) in cases {
        let log = log_with(record);
        let e = log.validate().unwrap_err().to_string();
        assert!(e.contains("record 0") && e.contains(words), "{e}");
        assert!(log.samples::<2>("camera").is_err());
        let mut out = Vec::new();
        assert!(log.write_csv(&mut out).is_err());
    }
}

#[test]
fn a_schedule_with_fewer_values_than_times_is_an_error() {
    let s = InputSchedule::<1> {
        times: vec![0.0, 1.0],
        values: vec![SVector::from([1.0])],
    };
    assert!(s.at(0.5).is_ok());
    assert!(
        s.at(1.5)
            .unwrap_err()
            .to_string()
            .contains("2 times and 1 values")
    );
}
