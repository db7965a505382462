//! Camera tip detection on a 640 × 480 frame (target: ≥ 200 frames/s on one core,
//! docs/decisions/0015-camera-tracking.md).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;
use steer_cameras::{DetectSettings, PinholeCamera, RenderSettings, detect_tip, render_needle};

fn bench_camera(c: &mut Criterion) {
    let cam = PinholeCamera::ideal(
        1200.0,
        640,
        480,
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, 0.25),
    );
    let tip = Vector3::new(0.01, 0.003, 0.0);
    let h = Vector3::new(1.0, 0.2, 0.1).normalize();
    let line: Vec<_> = (0..=10)
        .map(|k| tip - h * (0.03 * f64::from(10 - k) / 10.0))
        .collect();
    let (frame, _) = render_needle(&cam, &line, &RenderSettings::default());
    let settings = DetectSettings::default();
    c.bench_function("detect_tip_640x480", |b| {
        b.iter(|| detect_tip(black_box(&frame), &settings))
    });
    let raw = DetectSettings {
        opening: false,
        ..settings
    };
    c.bench_function("detect_tip_640x480_without_opening", |b| {
        b.iter(|| detect_tip(black_box(&frame), &raw))
    });
}

criterion_group!(benches, bench_camera);
criterion_main!(benches);
