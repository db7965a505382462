//! One step of each fixed-step integrator (f64 and with its AD Jacobian), and an adaptive solve.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::SVector;
use std::hint::black_box;
use steer_framework::{
    AdaptiveMethod, AdaptiveSettings, Discretized, Dop853, Dopri5, Euler, Integrator, ModelError,
    Plant, Rk4, Scalar, Signal, integrate_adaptive, linearize,
};

/// Van der Pol with forcing: a small nonlinear test plant.
#[derive(Clone, Copy)]
struct VanDerPol;
impl Plant<2, 1, 1> for VanDerPol {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("x", ""), Signal::new("dx", "")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("force", "")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        u: &SVector<D, 1>,
        p: &SVector<D, 1>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([
            x[1],
            p[0] * (D::one() - x[0] * x[0]) * x[1] - x[0] + u[0],
        ]))
    }
}

fn step_of<I: Integrator + Copy>(c: &mut Criterion, integrator: I) {
    let (x, u, p) = (
        SVector::from([2.0, 0.0]),
        SVector::from([0.1]),
        SVector::from([1.0]),
    );
    let name = integrator.name();
    c.bench_function(&format!("{name}_step_f64"), |b| {
        b.iter(|| {
            integrator.step(
                &VanDerPol,
                black_box(&x),
                black_box(&u),
                black_box(&p),
                0.0,
                0.01,
            )
        })
    });
    let model = Discretized::new(VanDerPol, integrator);
    c.bench_function(&format!("{name}_step_with_jacobian"), |b| {
        b.iter(|| {
            linearize(
                &model,
                black_box(&x),
                black_box(&u),
                black_box(&p),
                0.0,
                0.01,
            )
        })
    });
}

fn bench_integrators(c: &mut Criterion) {
    step_of(c, Euler);
    step_of(c, Rk4);
    step_of(c, Dopri5);
    step_of(c, Dop853);
    let settings = AdaptiveSettings::new(1e-10, 1e-10).unwrap_or_default();
    for method in [AdaptiveMethod::Dopri5, AdaptiveMethod::Dop853] {
        c.bench_function(&format!("adaptive_{method:?}_vdp_0_to_5s"), |b| {
            b.iter(|| {
                integrate_adaptive(
                    method,
                    &VanDerPol,
                    &SVector::from([2.0, 0.0]),
                    &SVector::from([0.3]),
                    &SVector::from([1.0]),
                    0.0,
                    5.0,
                    &settings,
                )
            })
        });
    }
}

criterion_group!(benches, bench_integrators);
criterion_main!(benches);
