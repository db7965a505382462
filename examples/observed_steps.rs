//! Repeated observed-control updates of the cart-pole (Algorithm 3, EKF backend, N = 100: the
//! model and state of the `cartpole_update` bench), for profilers and instruction counters:
//! `valgrind --tool=callgrind` or `perf record` on this binary sees the update and little else.
//! Prints a JSON line with the time per update and the first control.
//!
//! `cargo run --profile bench --example observed_steps [-- UPDATES [N]]` (default: 2000 updates,
//! N = 100).

use nalgebra::SVector;
use steer::apps::observed::{CartPoleSettings, cartpole_problem};
use steer_controllers::observed::{Algorithm, Backend, HorizonSettings, solve};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let updates: usize = std::env::args().nth(1).map_or(Ok(2000), |s| s.parse())?;
    let horizon: usize = std::env::args().nth(2).map_or(Ok(100), |s| s.parse())?;
    let problem = cartpole_problem(&CartPoleSettings::default())?
        .with_solver(Algorithm::Efficient, Backend::Ekf)?;
    // the bench's state, on the way up
    let x = SVector::from([0.1, 0.5, 2.5, 3.0]);
    let settings = HorizonSettings::fixed(horizon);
    let start = std::time::Instant::now();
    let mut u = 0.0;
    for _ in 0..updates {
        let s = solve(&problem, &x, &SVector::from([1.0]), 0.0, &[], &settings)?;
        u = s.u[0];
    }
    let per_update = start.elapsed().as_secs_f64() / updates as f64;
    println!(
        "{}",
        serde_json::json!({"updates": updates, "horizon": horizon, "us_per_update": per_update * 1e6, "u0": u})
    );
    Ok(())
}
