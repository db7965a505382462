//! The Rust cart-pole example (`steer_apps::observed::cartpole_problem` with its defaults, as
//! `benches/observed.rs` times it: Algorithm "efficient" with the EKF backend), timed in the
//! calling process, so that `python/bench/bench_peers.py` compares the Python callables
//! against Rust on the same machine at the same moment.

use nalgebra::SVector;
use pyo3::prelude::*;
use steer_apps::observed::{CartPoleSettings, cartpole_problem};
use steer_controllers::observed::{Algorithm, Backend, HorizonSettings, solve};

use crate::errors::{invalid, steer_error};

/// `(median seconds, first control)` of `repeats` solves of the Rust cart-pole example over
/// `horizon` steps from the bench's state `[0.1, 0.5, 2.5, 3.0]` with `u_last = 1`.
#[pyfunction]
#[pyo3(signature = (horizon=100, repeats=21))]
pub(crate) fn cartpole_rust_solve(
    py: Python<'_>,
    #[pyo3(from_py_with = crate::conversions::counts::horizon)] horizon: usize,
    #[pyo3(from_py_with = crate::conversions::counts::repeats)] repeats: usize,
) -> PyResult<(f64, f64)> {
    if repeats == 0 || horizon == 0 {
        return Err(invalid("repeats, horizon", "must be at least 1"));
    }
    let problem = cartpole_problem(&CartPoleSettings::default())
        .map_err(|e| steer_error(&e))?
        .with_solver(Algorithm::Efficient, Backend::Ekf)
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
