//! Catheter solves (targets: docs/decisions/0012, warm-started reduced solve ≤ 15 µs at N = 20 and full
//! 6-unknown solve ≤ 50 µs at N = 50, with an eMNS field gradient; the Jacobian adds ≤ 10 µs, decision 0008).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::hint::black_box;
use steer_plants::catheter::{
    CatheterInput, CatheterParams, SolveSettings, control_jacobian, solve, solve_with_continuation,
    tip_jacobian,
};

fn bench_catheter(c: &mut Criterion) {
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let settings = SolveSettings::default();
    let p20 = CatheterParams {
        steps: 20,
        ..CatheterParams::default_catheter()
    };
    let Ok(base20) = solve_with_continuation(&p20, &input, 10, &settings) else {
        return;
    };
    // warm start from a nearby solution (0.1 mT away), as in a control loop
    let nearby = CatheterInput::new(0.05, Vector3::new(0.0, 0.0101, 0.01));
    c.bench_function("reduced_solve_warm_n20", |b| {
        b.iter(|| solve(&p20, black_box(&nearby), Some(&base20), &settings))
    });
    let p50 = CatheterParams::default_catheter();
    let full = SolveSettings {
        full_wrench: true,
        ..settings
    };
    let Ok(base50) = solve_with_continuation(&p50, &input, 10, &full) else {
        return;
    };
    c.bench_function("full_solve_warm_n50", |b| {
        b.iter(|| solve(&p50, black_box(&nearby), Some(&base50), &full))
    });
    // with an eMNS field gradient (the OctoMag's order of magnitude, 0.3 T/m): the magnet is
    // pulled, and the solver shoots on the full wrench
    let gradient = nalgebra::Matrix3::new(0.1, 0.2, 0.0, 0.2, -0.3, 0.05, 0.0, 0.05, 0.2);
    let with_gradient = CatheterInput {
        field_gradient: gradient,
        ..input
    };
    let nearby_gradient = CatheterInput {
        field_gradient: gradient,
        ..nearby
    };
    for (name, params) in [("n20", &p20), ("n50", &p50)] {
        let Ok(base) = solve_with_continuation(params, &with_gradient, 10, &settings) else {
            return;
        };
        c.bench_function(&format!("full_solve_warm_{name}_gradient"), |b| {
            b.iter(|| solve(params, black_box(&nearby_gradient), Some(&base), &settings))
        });
    }
    // the Jacobians at a warm-started solution, as a control loop would use them
    let Ok(warm20) = solve(&p20, &nearby, Some(&base20), &settings) else {
        return;
    };
    let Ok(warm50) = solve(&p50, &nearby, Some(&base50), &full) else {
        return;
    };
    c.bench_function("tip_jacobian_n20", |b| {
        b.iter(|| tip_jacobian(&p20, black_box(&nearby), &warm20))
    });
    c.bench_function("control_jacobian_n20", |b| {
        b.iter(|| control_jacobian(&p20, black_box(&nearby), &warm20))
    });
    c.bench_function("tip_jacobian_full_n50", |b| {
        b.iter(|| tip_jacobian(&p50, black_box(&nearby), &warm50))
    });
}

criterion_group!(benches, bench_catheter);
criterion_main!(benches);
