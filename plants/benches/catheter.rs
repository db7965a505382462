//! Catheter solves (targets, docs/decisions/0008: warm-started reduced solve ≤ 50 µs at N = 20; full 6-unknown
//! solve ≤ 150 µs at N = 50; the Jacobian adds ≤ 10 µs).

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
