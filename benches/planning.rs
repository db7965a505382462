//! Path planning and feasibility (target, docs/decisions/0011: a path to a target around five
//! obstacles in ≤ 50 ms median on one core).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use steer::controllers::feasibility::{NeedleLimits, check_path};
use steer::controllers::planner::{PlanRequest, PlannerSettings, Sphere, plan};

fn sphere(x: f64, y: f64, z: f64, r: f64) -> Sphere {
    Sphere {
        center_m: [x * 1e-3, y * 1e-3, z * 1e-3],
        radius_m: r * 1e-3,
    }
}

fn bench_planning(c: &mut Criterion) {
    // five spheres about the way to a target 110 mm deep: the direct arc is blocked
    let request = PlanRequest {
        entry_m: [0.0; 3],
        direction: [0.0, 0.0, 1.0],
        target_m: [0.010, 0.005, 0.110],
        obstacles: vec![
            sphere(2.0, 1.0, 55.0, 5.0),
            sphere(12.0, 2.0, 70.0, 4.0),
            sphere(-9.0, 6.0, 60.0, 3.0),
            sphere(6.0, -8.0, 80.0, 4.0),
            sphere(4.0, 8.0, 88.0, 3.0),
        ],
        clearance_m: 0.002,
    };
    for seed in [1u64, 3] {
        let settings = PlannerSettings {
            seed,
            ..PlannerSettings::default()
        };
        c.bench_function(&format!("plan_around_5_spheres_seed_{seed}"), |b| {
            b.iter(|| plan(black_box(&request), &settings))
        });
    }
    let settings = PlannerSettings::default();
    let direct = PlanRequest {
        obstacles: Vec::new(),
        ..request.clone()
    };
    c.bench_function("plan_direct_arc", |b| {
        b.iter(|| plan(black_box(&direct), &settings))
    });
    let Ok(planned) = plan(&request, &settings) else {
        return;
    };
    let Ok(path) = planned.path() else {
        return;
    };
    let limits = NeedleLimits::thesis();
    c.bench_function("feasibility_check_planned_path", |b| {
        b.iter(|| check_path(black_box(&path), &limits))
    });
}

criterion_group!(benches, bench_planning);
criterion_main!(benches);
