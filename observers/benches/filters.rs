//! The inference core's hot paths against the targets of docs/decisions/0010: one predict +
//! correct of the EKF and of the UKF on a 4-state constant-velocity model in the plane with a
//! position sensor (the EKF also with a step that never repeats, so that no update is reused), the square-root EKF on the same, and 10 EM iterations (Q and R) on a 2-state
//! constant-velocity model over T = 10⁴ steps.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, Matrix2, SMatrix, SVector, Vector2, Vector4};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use std::hint::black_box;
use steer_framework::Gaussian;
use steer_observers::{
    Ekf, EkfSettings, EmVariables, Filter, LinearGaussian, ProcessNoise, SensorModel,
    SquareRootEkf, StateSpaceModel, Ukf,
};
use steer_plants::{ConstantVelocityPlane, PlanePosition};

fn bench_step(c: &mut Criterion) {
    let Ok(model) = StateSpaceModel::new(
        ConstantVelocityPlane,
        SVector::zeros(),
        ProcessNoise::PerSecond(SMatrix::<f64, 4, 4>::identity() * 0.1),
    )
    .and_then(|m| {
        m.with_sensor(
            SensorModel::<_, 2>::new("position", PlanePosition),
            DMatrix::identity(2, 2) * 0.01,
        )
    }) else {
        return;
    };
    let Ok(prior) = Gaussian::new(
        Vector4::new(0.0, 0.0, 1.0, 0.5),
        SMatrix::<f64, 4, 4>::identity(),
    ) else {
        return;
    };
    let u = SVector::<f64, 0>::zeros();
    let y = [0.1, 0.05];
    let mut group = c.benchmark_group("cv4_predict_correct");
    group.bench_function("ekf", |b| {
        let Ok(mut f) = Ekf::new(&model, prior, 0.0, EkfSettings::default()) else {
            return;
        };
        b.iter(|| {
            let _ = f.predict(&u, black_box(0.1));
            f.correct(0, black_box(&y), &u)
        })
    });
    // the same with a step that never repeats (timestamps with jitter): the covariance never
    // settles, so every update is computed (docs/design/inference-core.md, "Repeated updates")
    group.bench_function("ekf_varying_interval", |b| {
        let Ok(mut f) = Ekf::new(&model, prior, 0.0, EkfSettings::default()) else {
            return;
        };
        let mut k = 0_u32;
        b.iter(|| {
            k = k.wrapping_add(1);
            let _ = f.predict(&u, black_box(0.1 + 1e-3 * f64::from(k).sin()));
            f.correct(0, black_box(&y), &u)
        })
    });
    group.bench_function("ukf", |b| {
        let Ok(mut f) = Ukf::new(&model, prior, 0.0, EkfSettings::default()) else {
            return;
        };
        b.iter(|| {
            let _ = f.predict(&u, black_box(0.1));
            f.correct(0, black_box(&y), &u)
        })
    });
    if let Ok(mut f) = SquareRootEkf::new(&model, prior, 0.0, EkfSettings::default()) {
        group.bench_function("square_root_ekf", |b| {
            b.iter(|| {
                let _ = f.predict(&u, black_box(0.1));
                f.correct(0, black_box(&y), &u)
            })
        });
    }
    group.finish();
}

fn bench_em(c: &mut Criterion) {
    let a = Matrix2::new(1.0, 1.0, 0.0, 1.0);
    let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
    let Ok(prior) = Gaussian::new(Vector2::zeros(), Matrix2::identity()) else {
        return;
    };
    let truth: Result<LinearGaussian<2, 1>, _> = LinearGaussian::new(
        a,
        h,
        Matrix2::new(0.02, 0.005, 0.005, 0.01),
        SMatrix::<f64, 1, 1>::new(0.3),
        prior,
    );
    let start: Result<LinearGaussian<2, 1>, _> = LinearGaussian::new(
        a,
        h,
        Matrix2::identity() * 0.1,
        SMatrix::<f64, 1, 1>::new(1.5),
        prior,
    );
    let (Ok(truth), Ok(start)) = (truth, start) else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(1);
    let Ok((_, ys)) = truth.sample(10_000, &[], || rng.sample::<f64, _>(StandardNormal)) else {
        return;
    };
    let ys: Vec<Option<SVector<f64, 1>>> = ys.into_iter().map(Some).collect();
    let vars = EmVariables {
        parameters: false,
        initial_mean: false,
        ..EmVariables::default()
    };
    let mut group = c.benchmark_group("em_cv2");
    group.sample_size(10);
    group.bench_function("q_r_10_iterations_t10000", |b| {
        b.iter(|| start.em(black_box(&ys), &[], vars, 10))
    });
    group.finish();
}

/// The definiteness check every covariance operation ends with (docs/decisions/0010), alone, on
/// the 4-state covariance the step benches carry.
fn bench_check(c: &mut Criterion) {
    let p = SMatrix::<f64, 4, 4>::new(
        1.02, 0.0, 0.11, 0.0, 0.0, 1.02, 0.0, 0.11, 0.11, 0.0, 1.01, 0.0, 0.0, 0.11, 0.0, 1.01,
    );
    c.bench_function("definiteness_check/4", |b| {
        b.iter(|| steer_observers::inference::check_definiteness(black_box(&p), "P"))
    });
}

criterion_group!(benches, bench_step, bench_em, bench_check);
criterion_main!(benches);
