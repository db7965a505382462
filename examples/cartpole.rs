//! The paper's §IV-D cart-pole swing-up by observed control (Algorithm 2, EKF backend, gradient
//! measurement mode, α = 1e3: decision 0009). Prints a progress line per second of simulated time and, as its last
//! line, a JSON summary. `cargo run --release --example cartpole [-- --ukf]`

use steer::apps::observed::{CartPoleSettings, run_cartpole};
use steer_controllers::observed::Backend;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut config = CartPoleSettings::default();

    if std::env::args().any(|a| a == "--ukf") {
        config.backend = Backend::unscented();
    }
    let report = run_cartpole(&config)?;
    for s in report.samples.iter().step_by((1.0 / config.dt) as usize) {
        eprintln!(
            "t = {:5.2} s: x = {:+.3} m, θ = {:+.3} rad, F = {:+.2} N, horizon {}",
            s.t, s.state[0], s.state[2], s.force, s.horizon
        );
    }
    let summary = serde_json::json!({
        "example": "cartpole",
        "upright_after_s": report.upright_after_s,
        "final_max_angle_rad": report.final_max_angle_rad,
        "final_max_position_m": report.final_max_position_m,
        "max_force_n": report.max_force_n,
        "force_bound_n": config.max_force,
        "mean_horizon": report.mean_horizon,
        "mean_update_ms": report.mean_update_ms,
    });
    println!("{summary}");
    Ok(())
}
