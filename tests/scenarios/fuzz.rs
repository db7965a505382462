//! Byte-level fuzzing of every reader a user's file reaches, on stable Rust: valid seeds mutated
//! (bytes flipped, cut, repeated, spliced) and arbitrary bytes, through the recorded CSV, the
//! measurement CSV, the JSON data types, the eMNS and camera calibration YAML, the rig file, plan
//! files and the OpenIGTLink frame reader. A reader may refuse its input; it must not panic, hang or
//! accept a different meaning silently. CI runs 2000 cases per reader (under a second); set
//! `STEER_FUZZ_CASES` for a longer run: `STEER_FUZZ_CASES=300000 cargo test -p steer-cli --test
//! scenarios fuzz` takes about a minute (docs/decisions/0017). Every input that ever broke a
//! reader is kept in `tests/fuzz_corpus/` and replayed here.

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

fn cases() -> u32 {
    std::env::var("STEER_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

/// Mutations of `seed`: flipped bytes, a cut, a repeated run, an inserted run of random bytes.
fn mutated(seed: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
    let n = seed.len().max(1);
    prop_oneof![
        prop::collection::vec((0..n, any::<u8>()), 1..8).prop_map(move |flips| {
            let mut v = seed.to_vec();
            for (i, b) in flips {
                if let Some(x) = v.get_mut(i) {
                    *x = b;
                }
            }
            v
        }),
        (0..n).prop_map(move |cut| seed[..cut].to_vec()),
        (0..n, 0..n, 1usize..4).prop_map(move |(a, b, times)| {
            let (lo, hi) = (a.min(b), a.max(b));
            let mut v = seed[..hi].to_vec();
            for _ in 0..times {
                v.extend_from_slice(&seed[lo..hi]);
            }
            v.extend_from_slice(&seed[hi..]);
            v
        }),
        (0..n, prop::collection::vec(any::<u8>(), 1..32)).prop_map(move |(at, junk)| {
            let mut v = seed[..at].to_vec();
            v.extend(junk);
            v.extend_from_slice(&seed[at..]);
            v
        }),
        prop::collection::vec(any::<u8>(), 0..256),
    ]
}

/// Runs `reader` on mutations of `seed`; a panic fails the test with the input.
fn fuzz(name: &str, seed: &'static [u8], reader: impl Fn(&[u8])) {
    let config = Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    };
    // seeded: the same inputs every run (a longer run draws more of the same stream)
    let rng = proptest::test_runner::TestRng::deterministic_rng(config.rng_algorithm);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let result = runner.run(&mutated(seed), |bytes| {
        reader(&bytes);
        Ok(())
    });
    assert!(result.is_ok(), "{name}: {result:?}");
}

const RECORDED: &[u8] = b"t [s],input.v [m/s],input.wx [rad/s],input.wy [rad/s],input.wz [rad/s],camera.px [mm],camera.py [mm],field.Bx,field.By,field.Bz\n\
0,0.002,0,0,0,,,,,\n0.1,0.002,0,0,0,1.0,2.0,0,-1,0\n0.2,0.002,0.1,0,0,1.1,2.0,0,-1,0\n";

#[test]
fn the_recorded_csv_reader_never_panics() {
    let limits = steer::apps::recorded::RecordedLimits {
        max_bytes: 1 << 16,
        max_rows: 1000,
    };
    fuzz("recorded CSV", RECORDED, |b| {
        let _ = steer::apps::recorded::RecordedData::read(b, "fuzz.csv", &limits);
    });
}

#[test]
fn the_measurement_csv_reader_never_panics() {
    const LOG: &[u8] =
        b"t [s],camera.px [m],camera.py [m],field.Bx\n0,1,2,\n0.5,,,3\n1,1.5,2.5,3\n";
    fuzz("measurement CSV", LOG, |b| {
        let _ = steer::framework::measurement_log::MeasurementLog::read_csv(b);
    });
}

#[test]
fn the_json_data_types_never_panic() {
    const LOG: &[u8] = br#"{"channels": [{"name": "camera", "outputs": [{"name": "px", "unit": "m"}, {"name": "py", "unit": "m"}]}], "records": [{"t": 0.0, "sensor": 0, "value": [1.0, 2.0]}, {"t": 0.5, "sensor": 0, "value": [1.5, 2.5]}]}"#;
    const SCHEDULE: &[u8] =
        br#"{"times": [0.0, 1.0, 2.0], "values": [[1.0, 0.0], [2.0, 0.5], [0.0, 0.0]]}"#;
    const GAUSSIAN: &[u8] = br#"{"mean": [1.0, 2.0], "cov": [2.0, 0.5, 0.5, 1.0]}"#;
    const SUMMARY: &[u8] = br#"{"seed": 1, "trajectories": 2, "points": 20, "points_within_1mm_count": 18, "points_within_5_2mm_count": 20, "final_within_1mm_count": 2, "points_within_1mm": 0.9, "final_within_1mm": 1.0, "points_within_5_2mm": 1.0, "case_counts": [17, 1, 0, 0], "failures": 0, "failure_examples": [], "wall_seconds": 0.1, "shard": [0, 2], "total": 4}"#;
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    use steer::framework::json::from_str;
    fuzz("MeasurementLog JSON", LOG, |b| {
        let _ = from_str::<steer::framework::measurement_log::MeasurementLog>(&text(b));
    });
    fuzz("InputSchedule JSON", SCHEDULE, |b| {
        let _ = from_str::<steer::framework::InputSchedule<2>>(&text(b));
    });
    fuzz(
        "Trajectory JSON",
        b"{\"times\": [0, 1], \"states\": [[1, 2], [3, 4]]}",
        |b| {
            let _ = from_str::<steer::framework::Trajectory<2>>(&text(b));
        },
    );
    fuzz("Gaussian JSON", GAUSSIAN, |b| {
        let _ = from_str::<steer::framework::Gaussian<2>>(&text(b));
    });
    fuzz("Monte Carlo summary JSON", SUMMARY, |b| {
        if let Ok(s) = from_str::<steer::apps::thesis::MonteCarloSummary>(&text(b)) {
            let _ = steer::apps::thesis::MonteCarloSummary::merge(&[s]);
        }
    });
}

#[test]
fn the_calibration_and_rig_files_never_panic() {
    const MPEM: &[u8] = include_bytes!("../../data/emns/octomag.yaml");
    const CAMERA: &[u8] = include_bytes!("../../data/rigs/right_camera.yaml");
    const RIG: &[u8] = include_bytes!("../../data/rigs/catheter_cameras.toml");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    fuzz("MPEM calibration YAML", MPEM, |b| {
        let _ = steer::adapters::emns::Calibration::from_yaml_str(&text(b), "fuzz.yaml");
    });
    fuzz("camera calibration YAML", CAMERA, |b| {
        let _ = steer::adapters::camera::PinholeCamera::from_yaml(
            &text(b),
            "fuzz.yaml",
            nalgebra::Matrix3::identity(),
            nalgebra::Vector3::zeros(),
        );
    });
    fuzz("rig file TOML", RIG, |b| {
        let _ = steer::apps::rig::RigFile::parse(&text(b), "fuzz.toml");
    });
}

#[test]
fn plan_files_never_panic_and_what_they_accept_can_be_tracked() {
    // a plan written by `needle plan` (entry 0, target (5, 0, 40) mm), mutated: the reader and
    // the path it builds must refuse or accept it, never panic; an accepted plan's path has a
    // finite length within the plan's reach
    const PLAN: &[u8] = include_bytes!("../support/plan.json");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    fuzz("plan JSON", PLAN, |b| {
        if let Ok(plan) =
            steer::framework::json::from_str::<steer::controllers::planner::Plan>(&text(b))
            && let Ok(path) = plan.path()
        {
            use steer::controllers::paths::Path as _;
            let length = path.length();
            assert!(length.is_finite() && length > 0.0, "{length}");
            let end = path.at(length).p;
            assert!(
                end.iter().all(
                    |c| c.abs() <= 2.0 * steer::controllers::planner::MAX_PLAN_REACH_M + length
                )
            );
        }
    });
}

#[test]
fn the_openigtlink_frame_reader_never_panics() {
    use steer::adapters::igtl::{Message, Timestamp, Transform, read_frame, write_frame};
    let mut frame = Vec::new();
    let pose = Message::Transform(Transform::from_position_axis(
        [1.0, 2.0, 3.0],
        [0.0, 0.0, 1.0],
    ));
    write_frame(
        &mut frame,
        pose.kind(),
        "Tip",
        Timestamp::from_seconds(1.5),
        &pose.encode().unwrap(),
    )
    .unwrap();
    let seed: &'static [u8] = Box::leak(frame.into_boxed_slice());
    fuzz("OpenIGTLink frame", seed, |b| {
        let mut r = b;
        if let Ok(f) = read_frame(&mut r, 1 << 16) {
            let _ = Message::decode(&f.header.kind, &f.header.device, &f.content);
        }
    });
}

/// Every input that broke a reader once, replayed: `<reader>.<name>` files in
/// `tests/fuzz_corpus/`.
#[test]
fn the_kept_corpus_is_refused_without_a_panic() {
    let dir = std::path::Path::new(crate::WORKSPACE).join("tests/fuzz_corpus");
    let mut replayed = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes).into_owned();
        use steer::framework::json::from_str;
        let refused = match name.split('.').next().unwrap_or("") {
            "log_json" => {
                from_str::<steer::framework::measurement_log::MeasurementLog>(&text).is_err()
            }
            "schedule_json" => from_str::<steer::framework::InputSchedule<1>>(&text).is_err(),
            "trajectory_json" => from_str::<steer::framework::Trajectory<1>>(&text).is_err(),
            "gaussian_json" => from_str::<steer::framework::Gaussian<2>>(&text).is_err(),
            "recorded_csv" => steer::apps::recorded::RecordedData::read(
                bytes.as_slice(),
                &name,
                &steer::apps::recorded::RecordedLimits::default(),
            )
            .is_err(),
            "merge_json" => from_str::<Vec<steer::apps::thesis::MonteCarloSummary>>(&text)
                .map_or(true, |parts| {
                    steer::apps::thesis::MonteCarloSummary::merge(&parts).is_err()
                }),
            _ => continue,
        };
        assert!(refused, "{name} was accepted");
        replayed += 1;
    }
    assert!(replayed >= 8, "{replayed} corpus files");
}
