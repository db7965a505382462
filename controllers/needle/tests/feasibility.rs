//! The feasibility check against closed forms: the per-axis box's direction-dependent bound, the
//! wire's steady lag `asin(k r_w)` on a circle, and violations located where they are.

use nalgebra::Vector3;
use steer_needle_steering::ControlError;
use steer_needle_steering::feasibility::{
    BindingLimit, NeedleLimits, check_path, least_infinity_norm,
};
use steer_needle_steering::paths::{Circle, Line, Path, Piecewise};

/// `min_t ‖n + t h‖_∞` by brute force over a fine grid of `t` (independent of the candidate
/// enumeration).
fn brute_least_norm(n: &Vector3<f64>, h: &Vector3<f64>) -> f64 {
    (-200_000..=200_000)
        .map(|k| (n + h * (f64::from(k) * 1e-5)).amax())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_box_bound_matches_brute_force_and_its_range() {
    // 200 pseudo-random orthonormal (h, n) pairs from a fixed linear congruential sequence
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..200 {
        let h = Vector3::new(next(), next(), next()).normalize();
        let w = Vector3::new(next(), next(), next());
        let n = (w - h * h.dot(&w)).normalize();
        let (t, g) = least_infinity_norm(&n, &h);
        assert!(((n + h * t).amax() - g).abs() < 1e-12);
        let brute = brute_least_norm(&n, &h);
        // the grid step 1e-5 in t changes the norm by at most 1e-5
        assert!(g <= brute + 1e-12 && brute - g < 1e-5, "{g} vs {brute}");
        // ‖n‖₂ = 1 ⇒ 1/√3 ≤ g ≤ ‖n‖_∞ ≤ 1
        assert!(g >= 1.0 / 3f64.sqrt() - 1e-12 && g <= n.amax() + 1e-15);
    }
    // the cube diagonal is the best direction: n = (1,1,1)/√3 ⊥ h reaches √3 κ B_max
    let l = NeedleLimits::thesis();
    let n = Vector3::new(1.0, 1.0, 1.0).normalize();
    let h = Vector3::new(1.0, -1.0, 0.0).normalize();
    assert!((l.curvature_bound(&h, &n) / l.curvature_floor() - 3f64.sqrt()).abs() < 1e-12);
}

#[test]
fn the_wire_lags_a_circle_by_asin_k_rw() {
    // a full turn at 60 mm radius: after a few relaxation lengths the angle is asin(r_w/R)
    let l = NeedleLimits::thesis();
    let radius = 0.06;
    let c = Circle::new(Vector3::zeros(), radius, Vector3::x(), Vector3::y(), 6.0).unwrap();
    let f = check_path(&c, &l).unwrap();
    let steady = (l.wire_relaxation_length / radius).asin().to_degrees();
    assert!(
        (f.wire_angle.value - steady).abs() < 1e-3,
        "{} vs {steady}",
        f.wire_angle.value
    );
    // the lag approaches from below: never beyond the steady value
    assert!(f.wire_angle.value <= steady + 1e-6);
    assert_eq!(f.wire_angle.limit, BindingLimit::WireAngle);
    assert!(f.feasible);
}

#[test]
fn a_violation_says_which_limit_where_and_by_how_much() {
    let l = NeedleLimits::thesis();
    // 30 mm straight, then a quarter circle of 40 mm radius about the y axis: 25 1/m against
    // κ B_max = 19.565 1/m from σ = 30 mm on
    let line = Line::new(Vector3::zeros(), Vector3::z(), 0.03).unwrap();
    let arc = Circle::new(
        Vector3::new(-0.04, 0.0, 0.03),
        0.04,
        Vector3::x(),
        Vector3::z(),
        std::f64::consts::FRAC_PI_2,
    )
    .unwrap();
    let path = Piecewise::new(vec![Box::new(line), Box::new(arc)]).unwrap();
    let f = check_path(&path, &l).unwrap();
    assert!(!f.feasible);
    let v = f.violation().unwrap();
    assert_eq!(v.limit, BindingLimit::Curvature);
    assert!((v.value - 25.0).abs() < 1e-9);
    assert!((v.ratio - 25.0 / (455.0 * 0.043)).abs() < 1e-9);
    assert!(v.sigma_m >= 0.03 - 1e-9, "{}", v.sigma_m);
    match f.require() {
        Err(ControlError::InfeasiblePath(u)) => assert!(u.to_string().contains("curvature")),
        other => panic!("{other:?}"),
    }
    // the whole straight line is feasible with zero use of either limit
    let f = check_path(
        &Line::new(Vector3::zeros(), Vector3::z(), 0.05).unwrap(),
        &l,
    )
    .unwrap();
    assert!(f.feasible && f.curvature.ratio == 0.0 && f.wire_angle.value < 1e-9);
    assert!((path.length() - (0.03 + 0.02 * std::f64::consts::PI)).abs() < 1e-12);
}

#[test]
fn a_spiral_beyond_the_wire_break_is_caught_by_the_wire_angle() {
    // a stronger field (200 mT per axis) leaves curvature room: a 25 mm circle (40 1/m, within
    // 455 × 0.2 = 91 1/m) leads the wire by asin(0.022/0.025) = 61.6° > 45°
    let l = NeedleLimits {
        b_max: 0.2,
        ..NeedleLimits::thesis()
    };
    let c = Circle::new(Vector3::zeros(), 0.025, Vector3::x(), Vector3::y(), 6.0).unwrap();
    let f = check_path(&c, &l).unwrap();
    let v = f.violation().unwrap();
    assert_eq!(v.limit, BindingLimit::WireAngle);
    assert!(f.curvature.ratio < 1.0 && v.value > 45.0);
}

#[test]
fn bad_limits_are_rejected() {
    let c = Line::new(Vector3::zeros(), Vector3::z(), 0.05).unwrap();
    for bad in [
        NeedleLimits {
            kappa: f64::NAN,
            ..NeedleLimits::thesis()
        },
        NeedleLimits::thesis().with_fractions(1.5, 0.5),
        NeedleLimits::thesis().with_fractions(0.8, 0.0),
    ] {
        assert!(matches!(
            check_path(&c, &bad),
            Err(ControlError::Settings { .. })
        ));
    }
}
