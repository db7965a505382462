//! Observed control (targets: the cart-pole update with the EKF backend at N = 100 ≤ 0.15 ms on
//! one thread, docs/decisions/0010, and linear in N; the catheter update fast enough for
//! ≥ 50 Hz, i.e. ≤ 20 ms, docs/decisions/0009).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{SMatrix, SVector};
use std::hint::black_box;
use steer::apps::catheter::{CatheterTrackSettings, cube_target};
use steer::apps::observed::{CartPoleSettings, cartpole_problem};
use steer_controllers::observed::{
    Algorithm, Backend, ControlProblem, HorizonSettings, OutputTracking, solve,
};
use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};

fn bench_cartpole(c: &mut Criterion) {
    let Ok(problem) = cartpole_problem(&CartPoleSettings::default()) else {
        return;
    };
    // a state on the way up
    let x = SVector::from([0.1, 0.5, 2.5, 3.0]);
    let mut group = c.benchmark_group("cartpole_update");
    for n in [10usize, 30, 100, 300, 1000] {
        for (alg, name) in [
            (Algorithm::Efficient, "efficient"),
            (Algorithm::ForwardOnly, "forward_only"),
        ] {
            let Ok(problem) = problem.clone().with_solver(alg, Backend::Ekf) else {
                return;
            };
            group.bench_with_input(BenchmarkId::new(name, n), &n, |b, &n| {
                b.iter(|| {
                    solve(
                        &problem,
                        black_box(&x),
                        &SVector::from([1.0]),
                        0.0,
                        &[],
                        &HorizonSettings::fixed(n),
                    )
                })
            });
        }
    }
    let Ok(ukf) = problem.with_solver(Algorithm::ForwardOnly, Backend::unscented()) else {
        return;
    };
    group.bench_function("ukf_forward_only/100", |b| {
        b.iter(|| {
            solve(
                &ukf,
                black_box(&x),
                &SVector::from([1.0]),
                0.0,
                &[],
                &HorizonSettings::fixed(100),
            )
        })
    });
    group.finish();
}

fn bench_catheter(c: &mut Criterion) {
    let config = CatheterTrackSettings::default();
    let mut params = CatheterParams::default_catheter();
    params.weight_per_length = nalgebra::Vector3::zeros();
    params.magnet_weight = nalgebra::Vector3::zeros();
    params.steps = 20;
    let Ok(tracking) = OutputTracking::new(
        CatheterTip::new(params, Disturbance::TipOffset),
        SMatrix::<f64, 3, 3>::identity() / 1e-8,
        move |_, t| cube_target(&config, t),
    ) else {
        return;
    };
    let walk = steer::apps::catheter::catheter_disturbance_walk();
    let rate = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::from([1e6, 2.5e5, 2.5e5, 2.5e5]));
    let Ok(problem) = ControlProblem::new(walk, SVector::<f64, 0>::zeros(), 0.1, tracking, rate)
    else {
        return;
    };
    let (d, u) = (
        SVector::from([0.0, 0.0, -2e-3]),
        SVector::from([0.046, 0.0, 0.01, 0.01]),
    );
    c.bench_function("catheter_update_n10", |b| {
        b.iter(|| {
            solve(
                &problem,
                black_box(&d),
                &u,
                5.0,
                &[],
                &HorizonSettings::fixed(10),
            )
        })
    });
}

criterion_group!(benches, bench_cartpole, bench_catheter);
criterion_main!(benches);
