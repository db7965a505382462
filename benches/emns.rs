//! eMNS hot paths (targets, docs/decisions/0012-emns-actuation.md): the OctoMag's actuation
//! matrix at a point ≤ 2 µs, minimum-norm allocation ≤ 5 µs, clarabel allocation with limits
//! ≤ 200 µs.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::hint::black_box;
use steer::adapters::emns::{
    AllocationSettings, Calibration, CoilLimits, FieldFit, GradientRequest, allocate, minimum_norm,
};

fn bench_emns(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/emns/octomag.yaml");
    let Ok(cal) = Calibration::load(path.as_ref()) else {
        return;
    };
    let p = Vector3::new(0.002, -0.001, 0.003);
    c.bench_function("emns_octomag_actuation_matrix", |b| {
        b.iter(|| cal.actuation(black_box(&p)))
    });
    let field = Vector3::new(0.0, 0.02, 0.005);
    c.bench_function("emns_minimum_norm_allocation", |b| {
        b.iter(|| minimum_norm(&cal, black_box(&field), &GradientRequest::Zero, &p))
    });
    let settings = AllocationSettings {
        limits: CoilLimits::uniform(8, 20.0),
        fit: FieldFit::Exact,
    };
    c.bench_function("emns_clarabel_allocation_limits_inactive", |b| {
        b.iter(|| {
            allocate(
                &cal,
                black_box(&field),
                &GradientRequest::Zero,
                &p,
                &settings,
            )
        })
    });
    let tight = AllocationSettings {
        limits: CoilLimits::uniform(8, 3.0),
        fit: FieldFit::Exact,
    };
    let strong = Vector3::new(0.0, 0.03, 0.0);
    c.bench_function("emns_clarabel_allocation_limits_active", |b| {
        b.iter(|| allocate(&cal, black_box(&strong), &GradientRequest::Zero, &p, &tight))
    });
    let powered = AllocationSettings {
        limits: CoilLimits {
            max_current_a: vec![20.0; 8],
            max_power: Some((60.0, vec![1.0; 8])),
        },
        fit: FieldFit::Exact,
    };
    c.bench_function("emns_clarabel_allocation_power_cone", |b| {
        b.iter(|| {
            allocate(
                &cal,
                black_box(&strong),
                &GradientRequest::Free,
                &p,
                &powered,
            )
        })
    });
}

criterion_group!(benches, bench_emns);
criterion_main!(benches);
