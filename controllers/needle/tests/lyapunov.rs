//! The Lyapunov law against the plant's own derivative: the decrease identity, positive
//! definiteness, V along a closed loop, the Y-turn, and every case reached.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{SVector, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use steer_framework::{Integrator, Plant, Rk4};
use steer_needle_steering::paths::{Circle, Path};
use steer_needle_steering::{
    LyapunovCase, LyapunovController, LyapunovLaw, LyapunovSettings, Reference,
};
use steer_plants::TipNeedle;

const KAPPA: f64 = 455.0;

fn unit(rng: &mut StdRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm() > 0.2 && v.norm() < 1.0 {
            return v.normalize();
        }
    }
}

fn settings(law: LyapunovLaw) -> LyapunovSettings {
    LyapunovSettings {
        law,
        guard: false,
        saturation: None,
        ..LyapunovSettings::for_duration(200.0)
    }
}

/// V̇ from the plant's derivative: aᵀ(v_d h_d − ṗ) + bᵀ(ḣ_d − ḣ).
fn vdot_from_plant(
    ctl: &LyapunovController,
    p: &Vector3<f64>,
    h: &Vector3<f64>,
    r: &Reference,
    v: f64,
    field: &Vector3<f64>,
) -> f64 {
    let (beta, _, _) = ctl.gains();
    let alpha = ctl.settings().alpha;
    let x = SVector::from([p[0], p[1], p[2], h[0], h[1], h[2]]);
    let u = SVector::from([v, field[0], field[1], field[2]]);
    let dx = TipNeedle::default()
        .derivative(&x, &u, &SVector::from([KAPPA]), 0.0)
        .unwrap();
    let (pdot, hdot) = (
        Vector3::new(dx[0], dx[1], dx[2]),
        Vector3::new(dx[3], dx[4], dx[5]),
    );
    let (e_p, e_h) = (r.p - p, r.h - h);
    let a = (e_p * (alpha * beta) + e_h) * beta;
    let b = e_p * beta + e_h;
    a.dot(&(r.h * r.v - pdot)) + b.dot(&(r.h_rate - hdot))
}

fn random_case(
    rng: &mut StdRng,
    force_s_zero: bool,
    beta: f64,
    alpha: f64,
) -> (Vector3<f64>, Vector3<f64>, Reference) {
    let h = unit(rng);
    let hd = unit(rng);
    let side = unit(rng);
    let h_rate = (side - hd * hd.dot(&side)) * rng.random_range(0.0..0.05);
    let mut e_p = Vector3::new(
        rng.random_range(-5e-3..5e-3),
        rng.random_range(-5e-3..5e-3),
        rng.random_range(-5e-3..5e-3),
    );
    if force_s_zero {
        // hᵀ(αβ e_p + e_h) = 0 by choosing the along-heading part of e_p
        let e_h = hd - h;
        let target = -h.dot(&e_h) / (alpha * beta);
        e_p += h * (target - h.dot(&e_p));
    }
    let p = Vector3::new(0.01, -0.02, 0.03);
    (
        p,
        h,
        Reference {
            p: p + e_p,
            h: hd,
            h_rate,
            v: rng.random_range(0.5e-3..2e-3),
        },
    )
}

#[test]
fn decrease_identity_holds_in_cases_1_and_2_with_the_plant_derivative() {
    let mut rng = StdRng::seed_from_u64(42);
    for law in [LyapunovLaw::Literal, LyapunovLaw::Blended] {
        let ctl = LyapunovController::new(settings(law)).unwrap();
        let (beta, gv, gb) = ctl.gains();
        let mut counts = [0usize; 5];
        for k in 0..2000 {
            let (p, h, r) = random_case(&mut rng, k % 4 == 0, beta, ctl.settings().alpha);
            let out = ctl.control(&p, &h, &r, KAPPA, 0.2).unwrap();
            counts[out.case.index()] += 1;
            if !matches!(out.case, LyapunovCase::Case1 | LyapunovCase::Case2) {
                continue;
            }
            let (e_p, e_h) = (r.p - p, r.h - h);
            let a = (e_p * (ctl.settings().alpha * beta) + e_h) * beta;
            let s = h.dot(&a);
            let c = e_p * beta + e_h;
            let c = c - h * h.dot(&c);
            let expected = -gv * s * s - gb * c.norm_squared();
            let got = vdot_from_plant(&ctl, &p, &h, &r, out.v, &out.field);
            let scale = expected.abs().max(1e-300);
            assert!(
                (got - expected).abs() <= 1e-9 * scale,
                "{law:?} {:?}: V̇ {got:e} vs {expected:e}",
                out.case
            );
            // the controller's own prediction agrees too
            assert!((out.lyapunov_rate - expected).abs() <= 1e-9 * scale);
        }
        assert!(
            counts[1] >= 1000 && counts[2] >= 100,
            "{law:?}: cases {counts:?}"
        );
    }
}

#[test]
fn lyapunov_function_is_positive_definite_exactly_when_alpha_above_1_and_beta_nonzero() {
    // V = ½ eᵀ(M ⊗ I)e with M = [[αβ², β], [β, 1]]: PD ⇔ αβ² > 0 and det M = β²(α − 1) > 0.
    for (alpha, beta) in [
        (3.0, 4.0),
        (1.01, 0.5),
        (1.0, 4.0),
        (0.5, 4.0),
        (3.0, 0.0),
        (2.0, -3.0),
    ] {
        let m11 = alpha * beta * beta;
        let det = m11 - beta * beta;
        let pd = m11 > 0.0 && det > 0.0;
        let accepted = LyapunovController::new(LyapunovSettings {
            alpha,
            beta_tilde: beta,
            ..LyapunovSettings::for_duration(10.0)
        })
        .is_ok();
        assert_eq!(pd, accepted, "α = {alpha}, β̃ = {beta}");
        // along e_h = −β̃ e_p the form is V = ½β̃²‖e_p‖²(α − 1): the controller's V must match
        // it wherever the settings are accepted (β = β̃/ℓ with the length scale ℓ)
        if let Ok(ctl) = LyapunovController::new(LyapunovSettings {
            alpha,
            beta_tilde: beta,
            ..LyapunovSettings::for_duration(10.0)
        }) {
            let e_p = Vector3::new(1e-3, -2e-3, 0.5e-3);
            let b = ctl.beta();
            let e_h = -e_p * b;
            let expected = 0.5 * b * b * e_p.norm_squared() * (alpha - 1.0);
            let v = ctl.lyapunov(&e_p, &e_h);
            assert!(
                (v - expected).abs() <= 1e-12 * expected.abs(),
                "α = {alpha}, β̃ = {beta}: V = {v}, formula {expected}"
            );
        }
    }
    // and V > 0 at random nonzero errors for the defaults
    let ctl = LyapunovController::new(LyapunovSettings::for_duration(10.0)).unwrap();
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..1000 {
        let e_p = unit(&mut rng) * rng.random_range(1e-6..1e-2);
        let e_h = unit(&mut rng) * rng.random_range(0.0..2.0);
        assert!(ctl.lyapunov(&e_p, &e_h) > 0.0);
    }
}

#[test]
fn lyapunov_function_does_not_increase_along_a_fine_unsaturated_closed_loop() {
    // circle of 50 mm radius at 1 mm/s, 3 mm / 20° initial error, control and RK4 at 0.1 ms for 5 s
    let circle = Circle::new(
        Vector3::new(-0.05, 0.0, 0.0),
        0.05,
        Vector3::x(),
        Vector3::z(),
        1.0,
    )
    .unwrap();
    let total = circle.length() / 1e-3;
    // (The literal law fails this even at 0.1 ms: V jumps by 2e-4 at step 127 as v = γ_v s + N/s
    // swings; docs/decisions/0007.)
    for law in [LyapunovLaw::Blended] {
        let ctl = LyapunovController::new(LyapunovSettings {
            law,
            saturation: None,
            ..LyapunovSettings::for_duration(total)
        })
        .unwrap();
        let h0 = Vector3::new(20f64.to_radians().sin(), 0.0, 20f64.to_radians().cos());
        let mut x = SVector::<f64, 6>::from([0.0, 0.003, 0.0, h0[0], h0[1], h0[2]]);
        let dt = 1e-4;
        let mut prev = f64::INFINITY;
        let steps = (5.0 / dt) as usize;
        for k in 0..steps {
            let t = k as f64 * dt;
            let r = circle.reference(t, 1e-3);
            let (p, h) = (
                Vector3::new(x[0], x[1], x[2]),
                Vector3::new(x[3], x[4], x[5]),
            );
            let out = ctl.control(&p, &h, &r, KAPPA, dt).unwrap();
            assert!(
                out.lyapunov <= prev * (1.0 + 1e-6) + 1e-12,
                "{law:?} step {k}: V rose {prev} -> {}",
                out.lyapunov
            );
            prev = out.lyapunov;
            let u = SVector::from([out.v, out.field[0], out.field[1], out.field[2]]);
            x = Rk4
                .step(
                    &TipNeedle::default(),
                    &x,
                    &u,
                    &SVector::from([KAPPA]),
                    t,
                    dt,
                )
                .unwrap();
        }
    }
}

#[test]
fn y_turn_for_a_stationary_target_behind_the_tip() {
    // The law's Case (iv) (docs/decisions/0007): v_d = 0, target 5 mm behind, no saturation: the first v is negative
    let r = Reference {
        p: Vector3::new(0.0, 0.0, -5e-3),
        h: Vector3::z(),
        h_rate: Vector3::zeros(),
        v: 0.0,
    };
    for law in [LyapunovLaw::Literal, LyapunovLaw::Blended] {
        let ctl = LyapunovController::new(settings(law)).unwrap();
        let out = ctl
            .control(&Vector3::zeros(), &Vector3::z(), &r, KAPPA, 0.2)
            .unwrap();
        assert!(out.v < 0.0, "{law:?}: v = {}", out.v);
    }
}

#[test]
fn every_case_is_reached() {
    let ctl = LyapunovController::new(settings(LyapunovLaw::Blended)).unwrap();
    let (beta, _, _) = ctl.gains();
    let alpha = ctl.settings().alpha;
    let h = Vector3::z();
    let p = Vector3::zeros();
    // Case 1: generic
    let r1 = Reference {
        p: Vector3::new(1e-3, 0.0, 2e-3),
        h,
        h_rate: Vector3::zeros(),
        v: 1e-3,
    };
    // Case 2: s = 0 but c ≠ 0 (lateral error, no along-heading error)
    let r2 = Reference {
        p: Vector3::new(1e-3, 0.0, 0.0),
        h,
        h_rate: Vector3::zeros(),
        v: 1e-3,
    };
    // Case 3: e_p = (2/(αβ)) h, h_d = −h: s = 0 and c = 0 off the equilibrium
    let r3 = Reference {
        p: h * (2.0 / (alpha * beta)),
        h: -h,
        h_rate: Vector3::zeros(),
        v: 1e-3,
    };
    // Case 4: on the target
    let r4 = Reference {
        p,
        h,
        h_rate: Vector3::zeros(),
        v: 1e-3,
    };
    let cases: Vec<LyapunovCase> = [r1, r2, r3, r4]
        .iter()
        .map(|r| ctl.control(&p, &h, r, KAPPA, 0.2).unwrap().case)
        .collect();
    assert_eq!(
        cases,
        [
            LyapunovCase::Case1,
            LyapunovCase::Case2,
            LyapunovCase::Case3,
            LyapunovCase::Case4
        ]
    );
    // Case 3 moves along the heading toward the target, with a finite command
    let out3 = ctl.control(&p, &h, &r3, KAPPA, 0.2).unwrap();
    assert!(out3.v > 0.0 && out3.field.iter().all(|v| v.is_finite()));
}

#[test]
fn saturation_keeps_limits_and_field_direction() {
    let sat = steer_needle_steering::SteeringLimits::thesis();
    let ctl = LyapunovController::new(LyapunovSettings {
        saturation: Some(sat),
        ..LyapunovSettings::for_duration(100.0)
    })
    .unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let unsat = LyapunovController::new(LyapunovSettings {
        saturation: None,
        guard: false,
        ..LyapunovSettings::for_duration(100.0)
    })
    .unwrap();
    for _ in 0..500 {
        let (p, h, r) = random_case(&mut rng, false, ctl.gains().0, 3.0);
        let out = ctl.control(&p, &h, &r, KAPPA, 0.2).unwrap();
        assert!(out.v >= sat.v_min && out.v <= sat.v_max);
        assert!(out.field.amax() <= sat.b_max * (1.0 + 1e-12));
        let along = out.field.dot(&h);
        let steering = out.field - h * along;
        if along.abs() > 1e-12 * out.field.norm() {
            // a field along h (which does not steer) only where the steering part alone
            // would break the box (docs/decisions/0011)
            assert!(steering.amax() > sat.b_max, "{steering:?}");
        }
        if out.field.amax() >= sat.b_max * (1.0 - 1e-9) && along.abs() > 0.0 {
            // scaled at the box: the steering part is as large as the box allows in its
            // direction, min_t ‖P_h B + t h‖_∞ = B_max
            let (_, g) = steer_needle_steering::feasibility::least_infinity_norm(&steering, &h);
            assert!((g - sat.b_max).abs() <= 1e-9 * sat.b_max, "{g}");
        }
        let free = unsat.control(&p, &h, &r, KAPPA, 0.2).unwrap();
        if !out.saturated && !out.guarded {
            assert!((out.v - free.v).abs() <= 1e-12 * free.v.abs());
        }
    }
}
