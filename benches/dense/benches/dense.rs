//! nalgebra's `DMatrix` against faer's `Mat` for the run-time-sized work of steer: the product
//! `A B`, the covariance prediction `A P Aᵀ + Q`, and a Cholesky solve with `n` right-hand sides,
//! at `n` from observed control's per-step augmented state (5–10) to EM's largest models
//! (20–400), and nalgebra's compile-time-sized product at 5 and 10 for scale. One thread for both
//! (faer's parallelism off), as steer's estimators run.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::linalg::solvers::Solve;
use faer::{Mat, Par, Side};
use nalgebra::{DMatrix, SMatrix};
use steer_dense_bench::{general_entry, spd_entry};

const SIZES: [usize; 7] = [5, 10, 20, 50, 100, 200, 400];

fn products(c: &mut Criterion) {
    faer::set_global_parallelism(Par::Seq);
    let mut group = c.benchmark_group("product");
    for n in SIZES {
        let (a, b) = (
            DMatrix::from_fn(n, n, general_entry),
            DMatrix::from_fn(n, n, |i, j| general_entry(j, i)),
        );
        let (fa, fb) = (
            Mat::from_fn(n, n, general_entry),
            Mat::from_fn(n, n, |i, j| general_entry(j, i)),
        );
        group.bench_with_input(BenchmarkId::new("nalgebra", n), &n, |bench, _| {
            bench.iter(|| black_box(&a) * black_box(&b));
        });
        group.bench_with_input(BenchmarkId::new("faer", n), &n, |bench, _| {
            bench.iter(|| black_box(&fa) * black_box(&fb));
        });
    }
    group.finish();
}

fn covariance_prediction(c: &mut Criterion) {
    faer::set_global_parallelism(Par::Seq);
    let mut group = c.benchmark_group("predict_covariance");
    for n in SIZES {
        let a = DMatrix::from_fn(n, n, general_entry);
        let p = DMatrix::from_fn(n, n, |i, j| spd_entry(n, i, j));
        let q = DMatrix::<f64>::identity(n, n) * 1e-3;
        let fa = Mat::from_fn(n, n, general_entry);
        let fp = Mat::from_fn(n, n, |i, j| spd_entry(n, i, j));
        let fq = Mat::from_fn(n, n, |i, j| if i == j { 1e-3 } else { 0.0 });
        group.bench_with_input(BenchmarkId::new("nalgebra", n), &n, |bench, _| {
            bench.iter(|| black_box(&a) * black_box(&p) * a.transpose() + &q);
        });
        group.bench_with_input(BenchmarkId::new("faer", n), &n, |bench, _| {
            bench.iter(|| black_box(&fa) * black_box(&fp) * fa.transpose() + &fq);
        });
    }
    group.finish();
}

fn cholesky_solves(c: &mut Criterion) {
    faer::set_global_parallelism(Par::Seq);
    let mut group = c.benchmark_group("cholesky_solve");
    for n in SIZES {
        let s = DMatrix::from_fn(n, n, |i, j| spd_entry(n, i, j));
        let b = DMatrix::from_fn(n, n, general_entry);
        let fs = Mat::from_fn(n, n, |i, j| spd_entry(n, i, j));
        let fb = Mat::from_fn(n, n, general_entry);
        group.bench_with_input(BenchmarkId::new("nalgebra", n), &n, |bench, _| {
            bench.iter(|| {
                black_box(&s)
                    .clone()
                    .cholesky()
                    .map(|chol| chol.solve(black_box(&b)))
            });
        });
        group.bench_with_input(BenchmarkId::new("faer", n), &n, |bench, _| {
            bench.iter(|| {
                black_box(&fs)
                    .llt(Side::Lower)
                    .map(|llt| llt.solve(black_box(&fb)))
            });
        });
    }
    group.finish();
}

fn fixed_size_products(c: &mut Criterion) {
    let mut group = c.benchmark_group("product_fixed_size");
    let a5 = SMatrix::<f64, 5, 5>::from_fn(general_entry);
    let b5 = SMatrix::<f64, 5, 5>::from_fn(|i, j| general_entry(j, i));
    group.bench_function("nalgebra/5", |bench| {
        bench.iter(|| black_box(&a5) * black_box(&b5));
    });
    let a10 = SMatrix::<f64, 10, 10>::from_fn(general_entry);
    let b10 = SMatrix::<f64, 10, 10>::from_fn(|i, j| general_entry(j, i));
    group.bench_function("nalgebra/10", |bench| {
        bench.iter(|| black_box(&a10) * black_box(&b10));
    });
    group.finish();
}

criterion_group!(
    benches,
    products,
    covariance_prediction,
    cholesky_solves,
    fixed_size_products
);
criterion_main!(benches);
