//! The Rust cart-pole example (the problem of `benches/observed.rs`: RK4 in 5 substeps over
//! 0.05 s, the force bounded smoothly in ±10 N, the gradient-mode cost, Algorithm "efficient"
//! with the EKF backend), timed in the calling process, so that `python/bench/bench_peers.py`
//! compares the Python callables against Rust on the same machine at the same moment.

use nalgebra::{SMatrix, SVector};
use pyo3::prelude::*;
use steer::studies::{CartPole, CartPoleCost};
use steer_controllers::observed::{
    Algorithm, Backend, ControlProblem, GradientDescent, HorizonSettings, SmoothBounds, solve,
};
use steer_framework::{Discretized, Rk4, Substeps};

use crate::errors::{invalid, steer_error};

/// `(median seconds, first control)` of `repeats` solves of the Rust cart-pole example over
/// `horizon` steps from the bench's state `[0.1, 0.5, 2.5, 3.0]` with `u_last = 1`.
#[pyfunction]
#[pyo3(signature = (horizon=100, repeats=21))]
pub(crate) fn cartpole_rust_solve(
    py: Python<'_>,
    horizon: usize,
    repeats: usize,
) -> PyResult<(f64, f64)> {
    if repeats == 0 || horizon == 0 {
        return Err(invalid("repeats, horizon", "must be at least 1"));
    }
    let steps = Substeps::new(Rk4, 5).map_err(|e| steer_error(&e))?;
    let model = SmoothBounds {
        plant: Discretized::new(CartPole::default(), steps),
        limit: SVector::from([10.0]),
    };
    let objective = GradientDescent {
        cost: CartPoleCost::default(),
        alpha: 1e3,
    };
    let problem = ControlProblem::new(
        model,
        SVector::zeros(),
        0.05,
        objective,
        SMatrix::from([[20.0]]),
    )
    .and_then(|p| p.with_solver(Algorithm::Efficient, Backend::Ekf))
    .map_err(|e| steer_error(&e))?;
    let x = SVector::from([0.1, 0.5, 2.5, 3.0]);
    let u_last = SVector::from([1.0]);
    let settings = HorizonSettings::fixed(horizon);
    py.detach(|| {
        let mut times = Vec::with_capacity(repeats);
        let mut first = 0.0;
        for _ in 0..repeats {
            let start = std::time::Instant::now();
            let s = solve(&problem, &x, &u_last, 0.0, &[], &settings)?;
            times.push(start.elapsed().as_secs_f64());
            first = s.u[0];
        }
        times.sort_by(f64::total_cmp);
        Ok((times[times.len() / 2], first))
    })
    .map_err(|e: steer_controllers::observed::ObservedControlError| steer_error(&e))
}
