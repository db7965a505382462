//! Per plant: derivative in f64 vs dual numbers, and linearization of one RK4 step by AD vs
//! finite differences. Target (docs/decisions/0003): one RK4 step of the magnetic needle with its full
//! 9×(9+4+1) Jacobian ≤ 2 µs.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::SVector;
use num_dual::{Dual64, DualSVec64};
use std::hint::black_box;
use steer_framework::{DiscretePlant, Discretized, Plant, Rk4, linearize, linearize_fd};
use steer_plants::{BicycleNeedle, MagneticNeedle, TipNeedle};

fn x9() -> SVector<f64, 9> {
    let h = SVector::<f64, 3>::from([0.3, -0.9, 0.1]).normalize();
    let b = SVector::<f64, 3>::from([0.6, -0.7, 0.2]).normalize();
    SVector::from([1e-3, -2e-2, 5e-4, h[0], h[1], h[2], b[0], b[1], b[2]])
}

/// The same benches for every needle plant (`dt` is the RK4 step, s).
fn bench_plant<P: Plant<NX, 4, 1> + Copy, const NX: usize>(
    c: &mut Criterion,
    name: &str,
    plant: P,
    (x, u, p): (SVector<f64, NX>, SVector<f64, 4>, SVector<f64, 1>),
    dt: f64,
) {
    let mut g = c.benchmark_group(name);
    g.bench_function("derivative_f64", |b| {
        b.iter(|| plant.derivative(black_box(&x), black_box(&u), black_box(&p), 0.0))
    });
    let (xd, ud, pd) = (
        x.map(Dual64::from_re),
        u.map(Dual64::from_re),
        p.map(Dual64::from_re),
    );
    g.bench_function("derivative_dual64", |b| {
        b.iter(|| plant.derivative(black_box(&xd), black_box(&ud), black_box(&pd), 0.0))
    });
    let (xw, uw, pw) = (
        x.map(DualSVec64::<14>::from_re),
        u.map(DualSVec64::<14>::from_re),
        p.map(DualSVec64::<14>::from_re),
    );
    g.bench_function("derivative_dualsvec14", |b| {
        b.iter(|| plant.derivative(black_box(&xw), black_box(&uw), black_box(&pw), 0.0))
    });
    let model = Discretized::new(plant, Rk4);
    g.bench_function("rk4_step_dual64", |b| {
        b.iter(|| model.transition(black_box(&xd), black_box(&ud), black_box(&pd), 0.0, dt))
    });
    g.bench_function("rk4_step_dualsvec14_full_jacobian", |b| {
        b.iter(|| {
            let xs = x.map_with_location(|i, _, v| DualSVec64::<14>::from_re(v).derivative(i));
            let us = u.map_with_location(|i, _, v| DualSVec64::<14>::from_re(v).derivative(NX + i));
            let ps =
                p.map_with_location(|i, _, v| DualSVec64::<14>::from_re(v).derivative(NX + 4 + i));
            model.transition(black_box(&xs), black_box(&us), black_box(&ps), 0.0, dt)
        })
    });
    g.bench_function("rk4_step_f64", |b| {
        b.iter(|| model.transition(black_box(&x), black_box(&u), black_box(&p), 0.0, dt))
    });
    g.bench_function("rk4_step_with_jacobian_ad", |b| {
        b.iter(|| linearize(&model, black_box(&x), black_box(&u), black_box(&p), 0.0, dt))
    });
    g.bench_function("rk4_step_with_jacobian_fd", |b| {
        b.iter(|| linearize_fd(&model, black_box(&x), black_box(&u), black_box(&p), 0.0, dt))
    });
    g.finish();
}

fn bench_needles(c: &mut Criterion) {
    let u9 = SVector::from([0.002, 0.0, 0.0, 0.1]);
    bench_plant(
        c,
        "magnetic_needle",
        MagneticNeedle::default(),
        (x9(), u9, SVector::from([10.0])),
        0.27,
    );
    bench_plant(
        c,
        "bicycle_needle",
        BicycleNeedle::default(),
        (x9(), u9, SVector::from([5.0])),
        0.27,
    );
    let x6 = SVector::from([1e-3, -2e-2, 5e-4, 0.0, 0.0, 1.0]);
    let u6 = SVector::from([0.001, 0.02, 0.0, 0.0]);
    bench_plant(
        c,
        "tip_needle",
        TipNeedle::default(),
        (x6, u6, SVector::from([455.0])),
        0.2,
    );
}

criterion_group!(benches, bench_needles);
criterion_main!(benches);
