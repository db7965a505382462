//! Needle plants: AD Jacobians against finite differences at random states, physics checks
//! against closed forms, the singularity of the bicycle model, and the sensors' Jacobians.

mod common;
use common::unit;
use nalgebra::{SVector, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use steer_framework::{
    AdaptiveMethod, AdaptiveSettings, Discretized, Dop853, Integrator, ModelError, Plant, Rk4,
    Signal, check_jacobians, check_measurement_jacobians, integrate_adaptive,
};
use steer_plants::{
    BicycleNeedle, FieldSensor, MagneticNeedle, OpacityDepth, PositionCamera, PositionCameraXY,
    TipCamera, TipNeedle,
};

/// A random needle state: position within ±50 mm, headings near unit length (±5 %).
fn random_state9(rng: &mut StdRng) -> SVector<f64, 9> {
    let h = unit(rng) * rng.random_range(0.95..1.05);
    let b = unit(rng) * rng.random_range(0.95..1.05);
    SVector::from_fn(|i, _| match i {
        0..3 => rng.random_range(-0.05..0.05),
        3..6 => h[i - 3],
        _ => b[i - 6],
    })
}

fn random_input9(rng: &mut StdRng) -> SVector<f64, 4> {
    SVector::from([
        rng.random_range(0.0..0.005),
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
    ])
}

#[test]
fn magnetic_needle_jacobians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(0);
    let model = Discretized::new(MagneticNeedle::default(), Rk4);
    for _ in 0..50 {
        let (x, u) = (random_state9(&mut rng), random_input9(&mut rng));
        let p = SVector::from([rng.random_range(1.0..1000.0)]);
        let c = check_jacobians(&model, &x, &u, &p, 0.0, 0.27).unwrap();
        assert!(c.passes(1e-7), "{c:?}");
    }
}

#[test]
fn bicycle_needle_jacobians_match_finite_differences_away_from_the_singularity() {
    let mut rng = StdRng::seed_from_u64(1);
    let model = Discretized::new(BicycleNeedle::default(), Rk4);
    let mut checked = 0;
    while checked < 50 {
        let (x, u) = (random_state9(&mut rng), random_input9(&mut rng));
        let h = Vector3::new(x[3], x[4], x[5]);
        let b = Vector3::new(x[6], x[7], x[8]);
        if h.dot(&b) < 0.3 {
            continue; // stay clear of B ⊥ h within the step
        }
        let p = SVector::from([rng.random_range(1.0..10.0)]);
        let c = check_jacobians(&model, &x, &u, &p, 0.0, 0.27).unwrap();
        assert!(c.passes(1e-7), "{c:?}");
        checked += 1;
    }
}

#[test]
fn tip_needle_jacobians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(2);
    let model = Discretized::new(TipNeedle::default(), Rk4);
    for _ in 0..50 {
        let h = unit(&mut rng);
        let x = SVector::from([
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            h[0],
            h[1],
            h[2],
        ]);
        let u = SVector::from([
            rng.random_range(0.0..0.0056),
            rng.random_range(-0.043..0.043),
            rng.random_range(-0.043..0.043),
            rng.random_range(-0.043..0.043),
        ]);
        let c = check_jacobians(&model, &x, &u, &SVector::from([455.0]), 0.0, 0.2).unwrap();
        assert!(c.passes(1e-7), "{c:?}");
    }
}

#[test]
fn sensor_jacobians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(3);
    let x9 = random_state9(&mut rng);
    let names9 = MagneticNeedle::default().states();
    let inputs = MagneticNeedle::default().inputs();
    let params = [Signal::new("kappa", "1/m")];
    let (u, p) = (SVector::<f64, 4>::zeros(), SVector::<f64, 1>::zeros());
    let checks = [
        check_measurement_jacobians::<_, 9, 4, 1, 3>(
            &PositionCamera,
            &x9,
            &u,
            &p,
            0.0,
            &names9,
            &inputs,
            &params,
        ),
        check_measurement_jacobians::<_, 9, 4, 1, 2>(
            &PositionCameraXY,
            &x9,
            &u,
            &p,
            0.0,
            &names9,
            &inputs,
            &params,
        ),
        check_measurement_jacobians::<_, 9, 4, 1, 3>(
            &FieldSensor,
            &x9,
            &u,
            &p,
            0.0,
            &names9,
            &inputs,
            &params,
        ),
        check_measurement_jacobians::<_, 9, 4, 1, 4>(
            &TipCamera, &x9, &u, &p, 0.0, &names9, &inputs, &params,
        ),
        check_measurement_jacobians::<_, 9, 4, 1, 1>(
            &OpacityDepth::default(),
            &x9,
            &u,
            &p,
            0.0,
            &names9,
            &inputs,
            &params,
        ),
    ];
    for c in checks {
        let c = c.unwrap();
        assert!(c.passes(1e-8), "{c:?}");
    }
}

#[test]
fn sensors_reject_states_that_are_too_short() {
    use steer_framework::Measurement;
    let x = SVector::<f64, 6>::zeros();
    let err = Measurement::<6, 4, 1, 3>::observe(
        &FieldSensor,
        &x,
        &SVector::zeros(),
        &SVector::zeros(),
        0.0,
    );
    assert!(matches!(
        err,
        Err(ModelError::Dimension {
            expected: 9,
            got: 6,
            ..
        })
    ));
}

#[test]
fn magnetic_needle_goes_straight_when_the_field_is_along_the_heading() {
    // h = B = −y, v = 2 mm/s for 27 s: p(t) = p0 + h v t exactly, h and B unchanged.
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    let u = SVector::from([0.002, 0.0, 0.0, 0.0]);
    let (x, _) = integrate_adaptive(
        AdaptiveMethod::Dop853,
        &MagneticNeedle::default(),
        &x0,
        &u,
        &SVector::from([10.0]),
        0.0,
        27.0,
        &AdaptiveSettings::new(1e-12, 1e-14).unwrap(),
    )
    .unwrap();
    assert!((x[1] + 0.054).abs() < 1e-12, "{x}");
    assert!(x[0].abs() < 1e-15 && x[2].abs() < 1e-15);
    assert!((x[4] + 1.0).abs() < 1e-12 && (x[7] + 1.0).abs() < 1e-12);
}

#[test]
fn magnetic_needle_field_rotates_at_omega() {
    // With |B| = 1 the stabilizing term vanishes: B(t) = Rz(ω t) B0.
    let x0 = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let w = 0.05; // rad/s about z
    let u = SVector::from([0.0, 0.0, 0.0, w]);
    let (x, _) = integrate_adaptive(
        AdaptiveMethod::Dop853,
        &MagneticNeedle::default(),
        &x0,
        &u,
        &SVector::from([10.0]),
        0.0,
        20.0,
        &AdaptiveSettings::new(1e-12, 1e-14).unwrap(),
    )
    .unwrap();
    assert!((x[6] - (w * 20.0).cos()).abs() < 1e-10 && (x[7] - (w * 20.0).sin()).abs() < 1e-10);
    assert!((x[3] - 1.0).abs() < 1e-12); // v = 0: no insertion, no turning
}

#[test]
fn magnetic_needle_wire_heading_relaxes_toward_a_fixed_field() {
    // Planar, |h| = |B| = 1: ḣ = κ v sin θ (toward B), i.e. θ̇ = −κ v sin θ with θ the angle
    // from h to B. Closed form: tan(θ/2) = tan(θ0/2) e^{−κ v t}.
    let theta0: f64 = 1.2;
    let x0 = SVector::from([
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        theta0.cos(),
        theta0.sin(),
        0.0,
    ]);
    let (kappa, v, t) = (10.0, 0.002, 27.0);
    let (x, _) = integrate_adaptive(
        AdaptiveMethod::Dop853,
        &MagneticNeedle::default(),
        &x0,
        &SVector::from([v, 0.0, 0.0, 0.0]),
        &SVector::from([kappa]),
        0.0,
        t,
        &AdaptiveSettings::new(1e-12, 1e-14).unwrap(),
    )
    .unwrap();
    let phi_h = x[4].atan2(x[3]); // heading angle from +x
    let theta = theta0 - phi_h;
    let expected = 2.0 * ((theta0 / 2.0).tan() * (-kappa * v * t).exp()).atan();
    assert!((theta - expected).abs() < 1e-10, "{theta} vs {expected}");
    assert!((x[3].hypot(x[4]) - 1.0).abs() < 1e-12);
}

#[test]
fn unit_norm_attracts_even_against_the_field() {
    // The cross-product form keeps (h × B) × h ⊥ h, so d|h|²/dt = 2λ|h|²(1 − |h|²) whatever κ v
    // hᵀB: here h is anti-parallel to B with κ v |B| = 50 ≫ 1 (where the (I − hhᵀ)B form would
    // push |h| away from 1; docs/decisions/0002-needle-normalization.md).
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 1.2, 0.0, 0.0, -1.0, 0.0]);
    let u = SVector::from([0.005, 0.0, 0.0, 0.0]);
    let (x, _) = integrate_adaptive(
        AdaptiveMethod::Dop853,
        &MagneticNeedle::default(),
        &x0,
        &u,
        &SVector::from([10_000.0]),
        0.0,
        3.0,
        &AdaptiveSettings::new(1e-12, 1e-14).unwrap(),
    )
    .unwrap();
    let r2 = x[3] * x[3] + x[4] * x[4] + x[5] * x[5];
    // logistic closed form: r²(t) = 1 / (1 + (1/r0² − 1) e^{−2λt})
    let expected = 1.0 / (1.0 + (1.0 / 1.44 - 1.0) * (-2.0 * 3.0f64).exp());
    assert!((r2 - expected).abs() < 1e-10, "{r2} vs {expected}");
}

#[test]
fn bicycle_needle_turns_at_v_tan_phi_over_l_and_reports_its_singularity() {
    let plant = BicycleNeedle::default();
    let p = SVector::from([4.0]);
    for phi in [0.1f64, 0.5, 1.0, 1.4] {
        let x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, phi.cos(), phi.sin(), 0.0]);
        let dx = plant
            .derivative(&x, &SVector::from([0.002, 0.0, 0.0, 0.0]), &p, 0.0)
            .unwrap();
        let yaw_rate = dx[4]; // h = +x, turning toward +y
        assert!(
            (yaw_rate - 0.002 * phi.tan() * 4.0).abs() < 1e-15,
            "φ = {phi}"
        );
    }
    // B ⊥ h: typed error, never NaN or infinity
    let x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let err = plant
        .derivative(&x, &SVector::from([0.002, 0.0, 0.0, 0.0]), &p, 1.5)
        .unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::Singular {
                what: "B·h_t",
                t: 1.5,
                ..
            }
        ),
        "{err}"
    );
    // a NaN state is reported the same way rather than propagating
    let mut nan = x;
    nan[6] = f64::NAN;
    assert!(plant.derivative(&nan, &SVector::zeros(), &p, 0.0).is_err());
    // and the integrators pass it through
    let err = Dop853
        .step(
            &plant,
            &x,
            &SVector::from([0.002, 0.0, 0.0, 0.0]),
            &p,
            0.0,
            0.1,
        )
        .unwrap_err();
    assert!(matches!(err, ModelError::Singular { .. }));
}

#[test]
fn bicycle_and_magnetic_needles_agree_for_small_steering_angles() {
    // For small φ: tan φ ≈ sin φ, so with 1/ℓ = κ the models coincide to O(φ³).
    let phi: f64 = 1e-3;
    let x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, phi.cos(), phi.sin(), 0.0]);
    let u = SVector::from([0.002, 0.0, 0.0, 0.0]);
    let p = SVector::from([10.0]);
    let a = MagneticNeedle::default()
        .derivative(&x, &u, &p, 0.0)
        .unwrap();
    let b = BicycleNeedle::default()
        .derivative(&x, &u, &p, 0.0)
        .unwrap();
    assert!((a - b).norm() < 0.002 * 10.0 * phi.powi(3));
}

#[test]
fn tip_needle_curvature_under_a_perpendicular_field_is_kappa_b() {
    // Field held perpendicular to the heading (rotating with it, in the xy plane): the tip runs on
    // a circle of radius 1/(κ|B|). Closed loop with the field updated every 10 ms (ZOH, RK4):
    // after a quarter turn the heading has rotated by π/2 and the tip is at (R, R) from the start
    // to within the ZOH lag.
    let plant = TipNeedle::default();
    let (kappa, b_mag, v) = (455.0, 0.02, 0.001);
    let radius = 1.0 / (kappa * b_mag); // 0.1099 m
    let mut x = SVector::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let quarter = std::f64::consts::FRAC_PI_2 * radius / v;
    let steps = (quarter / 0.01).round() as usize;
    let dt = quarter / steps as f64;
    for k in 0..steps {
        let h = Vector3::new(x[3], x[4], x[5]).normalize();
        let side = Vector3::z().cross(&h) * b_mag; // perpendicular, in-plane
        let u = SVector::from([v, side[0], side[1], side[2]]);
        // instantaneous curvature |ḣ|/v = κ|B| exactly
        let dx = plant
            .derivative(&x, &u, &SVector::from([kappa]), 0.0)
            .unwrap();
        if k == 0 {
            assert!((dx[4] / v - kappa * b_mag).abs() < 1e-12);
        }
        x = Rk4
            .step(&plant, &x, &u, &SVector::from([kappa]), k as f64 * dt, dt)
            .unwrap();
    }
    assert!(
        (x[0] - radius).abs() < 1e-4 * radius,
        "x = {} vs {radius}",
        x[0]
    );
    assert!(
        (x[1] - radius).abs() < 1e-4 * radius,
        "y = {} vs {radius}",
        x[1]
    );
    assert!(x[3].abs() < 1e-3 && (x[4] - 1.0).abs() < 1e-6);
}

#[test]
fn tip_needle_goes_straight_without_a_transverse_field() {
    let plant = TipNeedle::default();
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let u = SVector::from([0.001, 0.0, 0.0, 0.043]); // field along the heading: no torque
    let (x, _) = integrate_adaptive(
        AdaptiveMethod::Dopri5,
        &plant,
        &x0,
        &u,
        &SVector::from([455.0]),
        0.0,
        10.0,
        &AdaptiveSettings::new(1e-12, 1e-14).unwrap(),
    )
    .unwrap();
    assert!((x[2] - 0.01).abs() < 1e-13 && x[0].abs() < 1e-15 && x[1].abs() < 1e-15);
}
