//! The planner and plan files refuse what has no right answer: targets kilometres away or at
//! the entry, searches without bound, plan pieces whose directions are not unit vectors or whose
//! points are beyond any insertion (each was accepted before: a 10 km plan, a `[0, 0, 2]` line
//! tracked as a 20 mm gap, 1e300 m tracked as "error 0.000 mm").

use steer_needle_steering::planner::{PlanRequest, PlannerSettings, Segment, plan};

fn request(target_m: [f64; 3]) -> PlanRequest {
    PlanRequest {
        entry_m: [0.0; 3],
        direction: [0.0, 0.0, 1.0],
        target_m,
        obstacles: Vec::new(),
        clearance_m: 0.0,
    }
}

#[test]
fn requests_beyond_any_insertion_are_refused_with_their_limit() {
    let settings = PlannerSettings::default();
    let far = plan(&request([0.0, 0.0, 1e4]), &settings)
        .unwrap_err()
        .to_string();
    assert!(far.contains("±10 m"), "{far}");
    let here = plan(&request([0.0, 0.0, 1e-12]), &settings)
        .unwrap_err()
        .to_string();
    assert!(
        here.contains("nothing to plan") && !here.contains("obstacle"),
        "{here}"
    );
    let endless = PlannerSettings {
        max_iterations: 100_000_000,
        ..PlannerSettings::default()
    };
    let e = plan(&request([0.0, 0.0, 0.05]), &endless)
        .unwrap_err()
        .to_string();
    assert!(e.contains("max_iterations") && e.contains("1000000"), "{e}");
    // a direction of 1e300 is a direction (it was "the zero vector")
    let huge = PlanRequest {
        direction: [0.0, 0.0, 1e300],
        ..request([0.0, 0.0, 0.05])
    };
    let p = plan(&huge, &settings).unwrap();
    assert!((p.length_m - 0.05).abs() < 1e-12, "{}", p.length_m);
}

#[test]
fn plan_files_with_broken_pieces_are_refused() {
    let good = plan(&request([0.0, 0.0, 0.05]), &PlannerSettings::default()).unwrap();
    good.path().unwrap();
    let mut doubled = good.clone();
    if let Segment::Line(l) = &mut doubled.segments[0] {
        l.direction = [0.0, 0.0, 2.0];
    }
    let e = doubled.path().unwrap_err().to_string();
    assert!(e.contains("not a unit vector"), "{e}");
    let mut far = good.clone();
    far.entry_m = [1e300, 0.0, 0.0];
    let e = far.path().unwrap_err().to_string();
    assert!(e.contains("±10 m"), "{e}");
    let mut far = good;
    if let Segment::Line(l) = &mut far.segments[0] {
        l.start_m = [1e300, 0.0, 0.0];
    }
    assert!(far.path().is_err());
}
