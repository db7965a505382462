//! The planner against independent geometry: every plan ends at its target, keeps its clearance
//! and passes the feasibility check; unreachable targets say why.

use nalgebra::Vector3;
use proptest::prelude::*;
use steer_needle_steering::feasibility::{BindingLimit, check_path};
use steer_needle_steering::paths::Path;
use steer_needle_steering::planner::{
    PlanError, PlanRequest, PlannerSettings, Sphere, Unreachable, plan,
};

fn request(target: [f64; 3], obstacles: Vec<Sphere>) -> PlanRequest {
    PlanRequest {
        entry_m: [0.0; 3],
        direction: [0.0, 0.0, 1.0],
        target_m: target,
        obstacles,
        clearance_m: 0.002,
    }
}

/// Distance from the sampled path to a sphere's surface, by brute force every 0.1 mm (independent
/// of the planner's closed-form distances).
fn sampled_clearance(path: &dyn Path, o: &Sphere) -> f64 {
    let n = (path.length() / 1e-4).ceil() as usize;
    (0..=n)
        .map(|k| {
            let p = path.at(path.length() * k as f64 / n as f64).p;
            (p - Vector3::from(o.center_m)).norm() - o.radius_m
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_target_off_axis_gets_one_gentle_arc() {
    // 10 mm across, 50 mm deep: the single arc through it has R = (l² + f²)/(2l) = 130 mm,
    // gentler than the 63.9 mm the planner allows (0.8 κ B_max = 15.6 1/m)
    let p = plan(
        &request([0.01, 0.0, 0.05], vec![]),
        &PlannerSettings::default(),
    )
    .unwrap();
    assert_eq!(p.segments.len(), 1);
    assert!(
        (p.max_curvature_per_m - 2.0 * 0.01 / (0.01f64.powi(2) + 0.05f64.powi(2))).abs() < 1e-9
    );
    assert!(p.end_error_m < 1e-9 && p.iterations == 0);
    assert!((p.allowed_curvature_per_m - 0.8 * 455.0 * 0.043).abs() < 1e-9);
    assert_eq!(p.binding_limit, BindingLimit::Curvature);
}

#[test]
fn an_obstacle_on_the_way_is_avoided_with_its_clearance() {
    // a 4 mm sphere on the axis halfway to a target 120 mm deep: an S of two 64 mm arcs over
    // 54 mm of depth moves 11.9 mm aside, enough for its 6 mm (radius + clearance)
    let o = Sphere {
        center_m: [0.0, 0.0, 0.06],
        radius_m: 0.004,
    };
    let p = plan(
        &request([0.0, 0.0, 0.12], vec![o]),
        &PlannerSettings::default(),
    )
    .unwrap();
    assert!(
        p.iterations > 0,
        "the straight line is blocked: the tree search ran"
    );
    let path = p.path().unwrap();
    assert!(p.end_error_m < 1e-4);
    let brute = sampled_clearance(&path, &o);
    assert!(brute >= 0.002 - 1e-6, "clearance {brute}");
    assert!(
        p.min_clearance_m.is_some_and(|c| (brute - c).abs() < 1e-5),
        "{brute} vs {:?}",
        p.min_clearance_m
    );
    assert!(p.feasibility.unwrap().feasible);
}

#[test]
fn unreachable_targets_name_the_limit() {
    let settings = PlannerSettings::default();
    // 30 mm to the side and 5 mm deep: the single arc needs R = 92 mm... no: (0.03² + 0.005²)/0.06
    // = 15.4 mm, inside the 64 mm turning circle; every detour would leave the tissue
    let err = plan(&request([0.03, 0.0, 0.005], vec![]), &settings).unwrap_err();
    match err {
        PlanError::Unreachable(Unreachable::TooSharp {
            binding,
            radius_needed_m,
            radius_allowed_m,
        }) => {
            assert_eq!(binding, BindingLimit::Curvature);
            assert!((radius_needed_m - (0.03f64.powi(2) + 0.005f64.powi(2)) / 0.06).abs() < 1e-12);
            assert!((radius_allowed_m - 1.0 / (0.8 * 455.0 * 0.043)).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    let inside = Sphere {
        center_m: [0.0, 0.0, 0.05],
        radius_m: 0.005,
    };
    assert!(matches!(
        plan(&request([0.0, 0.0, 0.052], vec![inside]), &settings),
        Err(PlanError::Unreachable(Unreachable::TargetInObstacle {
            obstacle: 0,
            ..
        }))
    ));
    // a wall of spheres across the whole tissue ahead blocks every path
    let wall: Vec<Sphere> = (-6..=6)
        .flat_map(|i| {
            (-6..=6).map(move |j| Sphere {
                center_m: [f64::from(i) * 0.03, f64::from(j) * 0.03, 0.03],
                radius_m: 0.02,
            })
        })
        .collect();
    let blocked = PlannerSettings {
        max_iterations: 300,
        ..settings
    };
    assert!(matches!(
        plan(&request([0.0, 0.0, 0.06], wall), &blocked),
        Err(PlanError::Unreachable(Unreachable::Blocked { .. }))
    ));
}

#[test]
fn bad_requests_are_typed_errors() {
    let settings = PlannerSettings::default();
    let mut r = request([0.0, 0.0, 0.05], vec![]);
    r.direction = [0.0; 3];
    assert!(matches!(plan(&r, &settings), Err(PlanError::Invalid(_))));
    let mut r = request([f64::NAN, 0.0, 0.05], vec![]);
    assert!(matches!(plan(&r, &settings), Err(PlanError::Invalid(_))));
    r.target_m = [0.0, 0.0, 0.05];
    r.obstacles.push(Sphere {
        center_m: [0.0, 0.01, 0.02],
        radius_m: -1.0,
    });
    assert!(matches!(plan(&r, &settings), Err(PlanError::Invalid(_))));
}

/// Random entries (within 50 mm of the origin) and insertion directions; in the entry's frame
/// targets 40–120 mm deep within 40 mm of the axis, and 0–5 spheres of 3–10 mm radius between.
fn scene() -> impl Strategy<Value = PlanRequest> {
    let target = (-0.04..0.04f64, -0.04..0.04f64, 0.04..0.12f64);
    let sphere = (
        -0.03..0.03f64,
        -0.03..0.03f64,
        0.015..0.09f64,
        0.003..0.01f64,
    );
    let entry = (-0.05..0.05f64, -0.05..0.05f64, -0.05..0.05f64);
    let direction = (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("a direction", |d| Vector3::new(d.0, d.1, d.2).norm() > 0.1);
    (
        entry,
        direction,
        target,
        prop::collection::vec(sphere, 0..=5),
        0.0..0.003f64,
    )
        .prop_map(|(e, d, t, obs, clearance)| {
            let e = Vector3::new(e.0, e.1, e.2);
            let d = Vector3::new(d.0, d.1, d.2).normalize();
            // the rotation taking +z to d (about z × d)
            let frame =
                nalgebra::Rotation3::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
                    nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
            let place = |x: f64, y: f64, z: f64| {
                let p = e + frame * Vector3::new(x, y, z);
                [p[0], p[1], p[2]]
            };
            PlanRequest {
                entry_m: [e[0], e[1], e[2]],
                direction: [d[0], d[1], d[2]],
                target_m: place(t.0, t.1, t.2),
                obstacles: obs
                    .into_iter()
                    .map(|(x, y, z, r)| Sphere {
                        center_m: place(x, y, z),
                        radius_m: r,
                    })
                    .collect(),
                clearance_m: clearance,
            }
        })
}

/// Every plan over 300 random scenes passes the checks; the share that is reachable is
/// reported with the reasons for the rest (and must stay above 70 %).
#[test]
fn every_plan_is_feasible_clear_and_on_target() {
    use proptest::test_runner::{Config, TestCaseError, TestRng, TestRunner};
    use std::cell::Cell;
    let settings = PlannerSettings::default();
    let (planned, unreachable) = (Cell::new(0usize), Cell::new(0usize));
    let reasons = std::cell::RefCell::new(std::collections::BTreeMap::<String, usize>::new());
    let config = Config {
        cases: 300,
        failure_persistence: None,
        ..Config::default()
    };
    // seeded: the same 300 scenes every run
    let rng = TestRng::deterministic_rng(config.rng_algorithm);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let result = runner.run(&scene(), |r| {
        match plan(&r, &settings) {
            Ok(p) => {
                planned.set(planned.get() + 1);
                prop_assert!(p.end_error_m < 1e-4, "end error {}", p.end_error_m);
                let path = p.path().map_err(|e| TestCaseError::fail(e.to_string()))?;
                let f = check_path(&path, &settings.limits)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert!(f.feasible, "{:?}", f.violation());
                for o in &r.obstacles {
                    prop_assert!(sampled_clearance(&path, o) >= r.clearance_m - 1e-6);
                }
                // the path stays in the tissue ahead of the entry plane
                let (e, d) = (Vector3::from(r.entry_m), Vector3::from(r.direction));
                let n = (path.length() / 1e-4).ceil() as usize;
                for k in 0..=n {
                    let p = path.at(path.length() * k as f64 / n as f64).p;
                    prop_assert!((p - e).dot(&d) >= -1e-9);
                }
            }
            Err(PlanError::Unreachable(u)) => {
                unreachable.set(unreachable.get() + 1);
                let name = format!("{u:?}");
                let name = name.split(' ').next().unwrap_or_default().to_string();
                *reasons.borrow_mut().entry(name).or_default() += 1;
            }
            Err(e) => prop_assert!(false, "{e}"),
        }
        Ok(())
    });
    let share = planned.get() as f64 / (planned.get() + unreachable.get()) as f64;
    println!(
        "planned {} of {} random scenes ({:.1} %); unreachable: {:?}",
        planned.get(),
        planned.get() + unreachable.get(),
        100.0 * share,
        reasons.borrow()
    );
    assert!(result.is_ok(), "{result:?}");
    assert!(share > 0.7, "success rate {share}");
}
