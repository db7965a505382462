//! The whole Table 2.1 EM run (target ≤ 20 ms, docs/decisions/0010; earlier 100 ms, 0005), and
//! the data simulation it includes (subtract it to get the EM time; `needle identify` also
//! prints the EM time alone).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{SMatrix, SVector};
use std::hint::black_box;
use steer::apps::thesis::{
    NeedleModelKind, SensorPlan, Table21Settings, run_table21, s_turn, simulate_needle_data,
};

fn bench_table21(c: &mut Criterion) {
    let cfg = Table21Settings::default();
    let mut g = c.benchmark_group("table21");
    g.sample_size(10);
    g.bench_function("simulate_data_n100", |b| {
        b.iter(|| {
            let dt = cfg.duration / (cfg.samples - 1) as f64;
            let u = s_turn(cfg.speed, cfg.duration, dt, cfg.omega_peak);
            let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
            u.map(|u| {
                simulate_needle_data(
                    &x0,
                    cfg.kappa_true,
                    &u,
                    dt,
                    cfg.samples,
                    &(SMatrix::<f64, 9, 9>::identity() * cfg.q_true),
                    &[SensorPlan::FullState {
                        every: 1,
                        variance: cfg.r_true,
                    }],
                    black_box(1),
                )
            })
        })
    });
    g.bench_function("simulate_and_em_mnm_n100", |b| {
        b.iter(|| run_table21(black_box(&cfg), NeedleModelKind::Mnm))
    });
    g.finish();
}

criterion_group!(benches, bench_table21);
criterion_main!(benches);
