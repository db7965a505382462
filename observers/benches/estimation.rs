//! EKF step and EKS pass for the magnetic needle (targets, docs/decisions/0005: EKF predict + update ≤ 5 µs;
//! one EKS pass at N = 100 ≤ 1 ms).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, SMatrix, SVector};
use std::hint::black_box;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{Discretized, Gaussian, InputSchedule, Plant, Rk4};
use steer_observers::{
    Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel, filter, smooth,
};
use steer_plants::{FieldSensor, FullState, MagneticNeedle, PositionCameraXY};

fn x0() -> SVector<f64, 9> {
    SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0])
}

fn bench_ekf(c: &mut Criterion) {
    let model = StateSpaceModel::new(
        Discretized::new(MagneticNeedle::default(), Rk4),
        SVector::from([10.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-7),
    )
    .and_then(|m| {
        m.with_sensor(
            SensorModel::<_, 2>::new("camera", PositionCameraXY),
            DMatrix::identity(2, 2) * 2.7e-9,
        )
    })
    .and_then(|m| {
        m.with_sensor(
            SensorModel::<_, 3>::new("field", FieldSensor),
            DMatrix::identity(3, 3) * 5.6e-12,
        )
    });
    let Ok(model) = model else { return };
    let Ok(prior) = Gaussian::new(x0(), SMatrix::identity() * 1e-6) else {
        return;
    };
    let u = SVector::from([0.002, 0.0, 0.0, 0.05]);
    c.bench_function("ekf_needle_predict_18hz_plus_field_update", |b| {
        b.iter(|| {
            let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).ok()?;
            let _ = ekf.predict(black_box(&u), 1.0 / 18.0);
            ekf.correct(1, black_box(&[0.0, -1.0, 0.0]), &u).ok()
        })
    });
    c.bench_function("ekf_needle_predict_plus_camera_update", |b| {
        b.iter(|| {
            let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).ok()?;
            let _ = ekf.predict(black_box(&u), 1.0 / 18.0);
            ekf.correct(0, black_box(&[0.0, -1e-4]), &u).ok()
        })
    });
}

fn bench_eks(c: &mut Criterion) {
    // Table 2.1 setting: identity measurement of the 9 states, N = 100 over 27 s
    let plant = MagneticNeedle::default();
    let model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([10.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 5e-7),
    )
    .and_then(|m| {
        m.with_sensor(
            SensorModel::<_, 9>::new("state", FullState::new(plant.states())),
            DMatrix::identity(9, 9) * 5e-7,
        )
    });
    let Ok(model) = model else { return };
    let mut inputs = InputSchedule::new();
    let Ok(mut log) = MeasurementLog::new(vec![SensorChannel::new("state", &plant.states())])
    else {
        return;
    };
    let dt = 27.0 / 99.0;
    let mut x = x0();
    for n in 0..100 {
        let t = n as f64 * dt;
        let u = SVector::from([0.002, 0.0, 0.0, 0.2 * (t / 4.3).cos()]);
        let _ = inputs.push(t, u);
        let _ = log.push(t, 0, x.iter().copied().collect());
        if let Ok(next) = steer_framework::DiscretePlant::transition(
            &model.transition,
            &x,
            &u,
            &model.params,
            t,
            dt,
        ) {
            x = next;
        }
    }
    let Ok(prior) = Gaussian::new(x0(), SMatrix::identity() * 1e-6) else {
        return;
    };
    c.bench_function("eks_pass_needle_n100", |b| {
        b.iter(|| {
            let pass = filter(
                &model,
                black_box(&prior),
                0.0,
                &inputs,
                &log,
                &EkfSettings::default(),
            );
            pass.map(|p| smooth(&p))
        })
    });
}

criterion_group!(benches, bench_ekf, bench_eks);
criterion_main!(benches);
