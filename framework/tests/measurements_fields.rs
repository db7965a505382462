//! `MeasurementLog` and `InputSchedule` keep their contents behind constructors that check them:
//! an inconsistent log or schedule cannot be built, neither through `push` nor from a file, so
//! the readers, writers and estimators that index into them never see one.

use nalgebra::SVector;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{InputSchedule, Signal};

fn camera() -> SensorChannel {
    SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")])
}

/// A record as `push` takes it: time, sensor index, values.
type Record = (f64, usize, Vec<f64>);

/// Each bad record with the words its refusal must contain.
fn bad_records() -> Vec<(Record, &'static str)> {
    vec![
        ((0.0, 5, vec![0.0, 0.0]), "out of range"),
        ((0.0, 0, vec![0.0]), "1 values given"),
        ((0.0, 0, vec![0.0, 0.0, 0.0]), "3 values given"),
        ((f64::NAN, 0, vec![0.0, 0.0]), "not finite"),
        ((0.0, 0, vec![f64::INFINITY, 0.0]), "not finite"),
        ((-1.0, 0, vec![0.0, 0.0]), "precedes"),
    ]
}

#[test]
fn push_refuses_every_inconsistent_record_and_keeps_the_log() {
    for ((t, sensor, value), words) in bad_records() {
        let mut log = MeasurementLog::new(vec![camera()]).expect("one named sensor");
        log.push(0.0, 0, vec![1e-3, 2e-3]).expect("a good record");
        let e = log.push(t, sensor, value).unwrap_err().to_string();
        assert!(e.contains(words), "{e}");
        assert_eq!(log.records().len(), 1, "the refused record was not kept");
    }
}

#[test]
fn a_log_read_from_json_is_checked_record_by_record() {
    // JSON has no NaN or infinity: the cases it can carry
    for ((t, sensor, value), words) in bad_records()
        .into_iter()
        .filter(|((t, _, v), _)| t.is_finite() && v.iter().all(|x| x.is_finite()))
    {
        let value = serde_json::to_string(&value).expect("a vector");
        let text = format!(
            r#"{{"channels":[{{"name":"camera","outputs":[{{"name":"px","unit":"m"}},{{"name":"py","unit":"m"}}]}}],
                "records":[{{"t":0.0,"sensor":0,"value":[0.0,0.0]}},{{"t":{t:?},"sensor":{sensor},"value":{value}}}]}}"#
        );
        let e = serde_json::from_str::<MeasurementLog>(&text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("record 1") && e.contains(words), "{e}");
    }
}

#[test]
fn a_log_needs_distinct_named_sensors_with_outputs() {
    let cases = [
        (vec![camera(), camera()], "listed twice"),
        (
            vec![SensorChannel::new("", &[Signal::new("x", "m")])],
            "needs a name",
        ),
        (vec![SensorChannel::new("cam", &[])], "at least one output"),
        (
            vec![SensorChannel::new("cam.left", &[Signal::new("x", "m")])],
            "`.`",
        ),
    ];
    for (channels, words) in cases {
        let e = MeasurementLog::new(channels).unwrap_err().to_string();
        assert!(e.contains(words), "{e}");
    }
}

#[test]
fn a_schedule_from_json_with_fewer_values_than_times_is_refused() {
    let e = serde_json::from_str::<InputSchedule<1>>(r#"{"times":[0.0,1.0],"values":[[1.0]]}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("2") && e.contains("1"), "{e}");
    let mut s = InputSchedule::<1>::new();
    s.push(0.0, SVector::from([1.0])).expect("first entry");
    assert!(
        s.push(0.0, SVector::from([2.0])).is_err(),
        "times must increase"
    );
    assert_eq!((s.len(), s.values().len()), (1, 1));
    assert_eq!(s.at(1.5).expect("held from 0 s"), SVector::from([1.0]));
}
