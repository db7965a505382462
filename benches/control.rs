//! Lyapunov control (targets, docs/decisions/0007: one control-law evaluation ≤ 1 µs; one 5 Hz control period
//! with its six 30 Hz EKF updates ≤ 20 µs) and Monte Carlo throughput.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, SMatrix, SVector, Vector3};
use std::hint::black_box;
use steer::apps::thesis::run_montecarlo;
use steer::controllers::paths::{Path, rounded_cube};
use steer::controllers::{LyapunovController, LyapunovSettings, Reference};
use steer::framework::{Discretized, Gaussian, Rk4};
use steer::observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
use steer::plants::{PositionCamera, TipNeedle};

fn bench_control(c: &mut Criterion) {
    let Ok(ctl) = LyapunovController::new(LyapunovSettings {
        length_scale: 0.03,
        const_v: 5.0,
        const_b: 300.0,
        ..LyapunovSettings::for_duration(900.0)
    }) else {
        return;
    };
    let r = Reference {
        p: Vector3::new(1e-3, -5e-4, 2e-3),
        h: Vector3::z(),
        h_rate: Vector3::new(0.01, 0.0, 0.0),
        v: 1e-3,
    };
    let (p, h) = (Vector3::zeros(), Vector3::new(0.1, 0.0, 1.0).normalize());
    c.bench_function("lyapunov_control_evaluation", |b| {
        b.iter(|| ctl.control(black_box(&p), black_box(&h), &r, 455.0, 0.2))
    });

    let Ok(path) = rounded_cube(Vector3::zeros(), 0.12, 0.055) else {
        return;
    };
    c.bench_function("path_reference_rounded_cube", |b| {
        b.iter(|| path.reference(black_box(123.4), 1e-3))
    });

    let model = StateSpaceModel::new(
        Discretized::new(TipNeedle::default(), Rk4),
        SVector::from([455.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::from_diagonal(&SVector::from([
            1.1e-7, 1.1e-7, 1.1e-7, 6.65e-4, 6.65e-4, 6.65e-4,
        ]))),
    )
    .and_then(|m| {
        m.with_sensor(
            SensorModel::<_, 3>::new("camera", PositionCamera),
            DMatrix::identity(3, 3) * 2.7e-9,
        )
    });
    let Ok(model) = model else { return };
    let Ok(prior) = Gaussian::new(
        SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        SMatrix::identity() * 1e-8,
    ) else {
        return;
    };
    c.bench_function("control_period_5hz_with_six_ekf_updates", |b| {
        b.iter(|| {
            let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).ok()?;
            let u = SVector::from([1e-3, 0.0, 0.01, 0.0]);
            for k in 1..=6 {
                let _ = ekf.predict(&u, 1.0 / 30.0);
                let _ = ekf.correct(0, &[0.0, 0.0, 1e-3 * k as f64 / 30.0], &u);
            }
            let x = ekf.belief().mean;
            let r = path.reference(ekf.time(), 1e-3);
            ctl.control(
                &Vector3::new(x[0], x[1], x[2]),
                &Vector3::new(x[3], x[4], x[5]),
                &r,
                455.0,
                0.2,
            )
            .ok()
        })
    });
    let mut g = c.benchmark_group("montecarlo");
    g.sample_size(10);
    g.bench_function("eight_trajectories", |b| {
        b.iter(|| run_montecarlo(8, black_box(3), 0, 1, &|| {}))
    });
    g.finish();
}

criterion_group!(benches, bench_control);
criterion_main!(benches);
