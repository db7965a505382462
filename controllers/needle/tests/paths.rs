//! Reference paths against closed forms: arc length, unit tangents, curvature.

use nalgebra::Vector3;
use steer_needle_steering::paths::{Circle, Path, Spline, rounded_cube};

/// The arc-length parametrization, checked without the spline's own quadrature: on splines
/// through 60 points of a helix (radius 40 mm, rise 20 mm per turn, two turns) and of a half
/// circle, each chord between the points at σ and σ + Δσ, Δσ = L/20000, is the chord of an arc
/// of length Δσ and the path's curvature κ there, `Δσ (1 − κ²Δσ²/24)`, to 1e-10 relative (measured 8.5e-12).
#[test]
fn spline_points_are_spaced_by_their_arc_length() {
    let helix: Vec<Vector3<f64>> = (0..60)
        .map(|k| {
            let th = 4.0 * std::f64::consts::PI * k as f64 / 59.0;
            Vector3::new(
                0.04 * th.cos(),
                0.04 * th.sin(),
                0.02 * th / (2.0 * std::f64::consts::PI),
            )
        })
        .collect();
    let circle: Vec<Vector3<f64>> = (0..60)
        .map(|k| {
            let th = std::f64::consts::PI * k as f64 / 59.0;
            Vector3::new(0.05 * th.cos(), 0.05 * th.sin(), 0.0)
        })
        .collect();
    let mut worst = 0.0f64;
    for points in [helix, circle] {
        let spline = Spline::through(&points).unwrap();
        let steps = 20_000;
        let ds = spline.length() / steps as f64;
        let mut previous = spline.at(0.0).p;
        for k in 1..=steps {
            let p = spline.at(ds * k as f64).p;
            let chord = (p - previous).norm();
            let kappa = spline.at(ds * (k as f64 - 0.5)).curvature.norm();
            let arc = 1.0 - (kappa * ds).powi(2) / 24.0;
            worst = worst.max((chord / ds - arc).abs());
            previous = p;
        }
    }
    eprintln!("worst relative chord deviation {worst:e}");
    assert!(worst < 1e-10, "{worst:e}");
}

#[test]
fn spline_through_points_on_a_circle_recovers_its_radius_and_length() {
    // 49 points on a half circle of radius 50 mm: the spline's length is π R to 1e-5 relative and
    // its curvature 1/R to 1e-3 away from the free ends (natural end conditions).
    let r = 0.05;
    let pts: Vec<Vector3<f64>> = (0..49)
        .map(|k| {
            let th = std::f64::consts::PI * k as f64 / 48.0;
            Vector3::new(r * th.cos(), r * th.sin(), 0.0)
        })
        .collect();
    let s = Spline::through(&pts).unwrap();
    assert!(
        (s.length() - std::f64::consts::PI * r).abs() < 1e-5 * std::f64::consts::PI * r,
        "{}",
        s.length()
    );
    for k in 5..45 {
        let sigma = s.length() * k as f64 / 50.0;
        let pt = s.at(sigma);
        assert!((pt.h.norm() - 1.0).abs() < 1e-12);
        assert!(pt.h.dot(&pt.curvature).abs() < 1e-9);
        assert!(
            (pt.curvature.norm() * r - 1.0).abs() < 1e-3,
            "curvature {} at σ = {sigma}",
            pt.curvature.norm()
        );
        // arc-length parametrization: the point lies at angle σ/R
        let th = sigma / r;
        assert!((pt.p - Vector3::new(r * th.cos(), r * th.sin(), 0.0)).norm() < 1e-6);
    }
}

#[test]
fn reference_follows_the_path_at_the_desired_speed() {
    let c = Circle::new(Vector3::zeros(), 0.05, Vector3::x(), Vector3::y(), 1.0).unwrap();
    let a = c.reference(10.0, 1e-3);
    let b = c.reference(10.001, 1e-3);
    // ṗ_d = v_d h_d and ḣ_d = v_d c″ (forward differences over 1 ms)
    assert!(((b.p - a.p) / 1e-3 - a.h * 1e-3).norm() < 2e-8); // forward difference: ½ v² κ Δt = 1e-8
    assert!(((b.h - a.h) / 1e-3 - a.h_rate).norm() < 5e-7); // ½ v² κ² Δt = 2e-7
    // after the end the target stops
    let end = c.reference(1e6, 1e-3);
    assert!(end.v == 0.0 && (end.p - c.at(c.length()).p).norm() < 1e-15);
}

#[test]
fn rounded_cube_is_continuous_with_bounded_curvature() {
    let c = rounded_cube(Vector3::zeros(), 0.12, 0.055).unwrap();
    let n = 20_000;
    let mut prev = c.at(0.0);
    for k in 1..=n {
        let pt = c.at(c.length() * k as f64 / n as f64);
        let ds = c.length() / n as f64;
        assert!((pt.p - prev.p).norm() <= ds * (1.0 + 1e-9), "jump at {k}");
        assert!(
            (pt.h - prev.h).norm() <= ds / 0.055 * 1.01 + 1e-12,
            "heading jump at {k}"
        );
        assert!(pt.curvature.norm() <= 1.0 / 0.055 + 1e-9);
        prev = pt;
    }
    assert!((c.at(c.length()).p).norm() < 1e-12); // the tour closes at the origin
}

#[test]
fn a_nan_arc_length_is_refused_by_the_path_and_by_the_control_law() {
    use steer_needle_steering::{ControlError, LyapunovController, LyapunovSettings};
    let s = Spline::through(&[
        Vector3::zeros(),
        Vector3::new(0.0, 0.01, 0.02),
        Vector3::new(0.0, 0.0, 0.04),
    ])
    .unwrap();
    for sigma in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(
            matches!(
                s.point(sigma),
                Err(ControlError::Input {
                    what: "arc length",
                    ..
                })
            ),
            "σ = {sigma}"
        );
    }
    // the unchecked point is NaN, and the control law refuses a NaN reference by name
    let reference = s.reference(f64::NAN, 1e-3);
    assert!(reference.p.x.is_nan());
    let law = LyapunovController::new(LyapunovSettings::for_duration(40.0)).unwrap();
    let e = law
        .control(&Vector3::zeros(), &Vector3::z(), &reference, 10.0, 0.01)
        .unwrap_err();
    assert!(e.to_string().contains("reference position"), "{e}");
}
