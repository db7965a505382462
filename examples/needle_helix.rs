//! `TipNeedle` tracking half a helix (radius 60 mm, curvature 13.3 1/m, 1 mm initial offset, no
//! noise, hardware limits on): observed control (output tracking, Algorithm 3) against the
//! Lyapunov-redesign law (`needle track --trajectory helix --saturate`). The last line is a JSON
//! summary. `cargo run --release --example needle_helix`

use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track};
use steer::apps::observed::{NeedleObservedSettings, run_needle_observed};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let observed = run_needle_observed(&NeedleObservedSettings::default())?;
    let lyapunov = run_track(&TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::Helix)
    })?;
    eprintln!(
        "observed control: avg {:.3} mm, converged avg {:?} mm, final {:.4} mm, max {:?} mm, {:.3} ms/update, horizon {:.1}",
        observed.avg_error_mm,
        observed.converged_avg_error_mm,
        observed.final_error_mm,
        observed.max_error_mm,
        observed.mean_update_ms,
        observed.mean_horizon
    );
    eprintln!(
        "Lyapunov law:     avg {:.3} mm, converged avg {:?} mm, final {:.4} mm, max {:?} mm",
        lyapunov.avg_error_mm,
        lyapunov.converged_avg_error_mm,
        lyapunov.final_error_mm,
        lyapunov.max_error_mm
    );
    let summary = serde_json::json!({
        "example": "needle_helix",
        "observed_control": {
            "avg_error_mm": observed.avg_error_mm,
            "converged_avg_error_mm": observed.converged_avg_error_mm,
            "final_error_mm": observed.final_error_mm,
            "max_error_mm": observed.max_error_mm,
            "mean_update_ms": observed.mean_update_ms,
            "mean_horizon": observed.mean_horizon,
        },
        "lyapunov": {
            "avg_error_mm": lyapunov.avg_error_mm,
            "converged_avg_error_mm": lyapunov.converged_avg_error_mm,
            "final_error_mm": lyapunov.final_error_mm,
            "max_error_mm": lyapunov.max_error_mm,
        },
    });
    println!("{summary}");
    Ok(())
}
