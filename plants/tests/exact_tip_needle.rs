//! The exact step of the tip-heading needle (`ExactTipNeedle`) against RK4 with fine sub-steps
//! of the continuous model (`TipNeedle`, an independent integration), its closed-form limits
//! (equilibria along ±B, a straight line without field, the turn's end state after a fast turn),
//! its AD Jacobians against RK4's, and its typed errors.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

mod common;
use common::unit;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use steer_framework::{DiscretePlant, Discretized, ModelError, Rk4, Substeps, linearize};
use steer_plants::tip_needle::{DEFAULT_KAPPA_PER_TESLA, ExactTipNeedle, TipNeedle};

fn state(p: Vector3<f64>, h: Vector3<f64>) -> SVector<f64, 6> {
    SVector::from([p[0], p[1], p[2], h[0], h[1], h[2]])
}

fn kappa() -> SVector<f64, 1> {
    SVector::from([DEFAULT_KAPPA_PER_TESLA])
}

/// RK4 of the continuous model with `substeps` sub-steps over `dt`.
fn rk4(x: &SVector<f64, 6>, u: &SVector<f64, 4>, dt: f64, substeps: usize) -> SVector<f64, 6> {
    Discretized::new(TipNeedle::default(), Substeps::new(Rk4, substeps).unwrap())
        .transition(x, u, &kappa(), 0.0, dt)
        .unwrap()
}

/// 400 random steps (field up to 50 mT in any direction, speed ±5 mm/s, steps of 10 ms … 20 s,
/// turns up to 2.3 rad): the exact step and RK4 with sub-steps of at most 1 mrad of turn and 5 ms
/// agree to 1e-13 m in position and 1e-12 in heading (measured: 7e-16 m and 1.6e-13; RK4 converges to the closed form at
/// O(h⁴): 52, 200 and 1000 sub-steps of one case give 1e-8, 4e-11 and 6e-14 in heading); the
/// heading stays unit to 1e-14.
#[test]
fn exact_step_matches_fine_rk4_over_random_turns() {
    let mut rng = StdRng::seed_from_u64(41);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..400 {
        let x = state(
            Vector3::new(
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
            ),
            unit(&mut rng),
        );
        let b = unit(&mut rng) * rng.random_range(0.0..0.05);
        let v = rng.random_range(-5e-3..5e-3);
        let u = SVector::from([v, b[0], b[1], b[2]]);
        let dt = 10f64.powf(rng.random_range(-2.0..1.3));
        let turn = DEFAULT_KAPPA_PER_TESLA * v.abs() * b.norm() * dt;
        // RK4 of the continuous model also drifts off the unit sphere, where the model's
        // normalization term acts: sub-steps of at most 1 mrad of turn and 5 ms
        let substeps = ((turn / 1e-3).max(dt / 5e-3).ceil() as usize).clamp(50, 200_000);
        let exact = ExactTipNeedle
            .transition(&x, &u, &kappa(), 0.0, dt)
            .unwrap();
        let fine = rk4(&x, &u, dt, substeps);
        let dp = (exact.fixed_rows::<3>(0) - fine.fixed_rows::<3>(0)).amax();
        let dh = (exact.fixed_rows::<3>(3) - fine.fixed_rows::<3>(3)).amax();
        worst = (worst.0.max(dp), worst.1.max(dh));
        assert!(
            (exact.fixed_rows::<3>(3).norm() - 1.0).abs() < 1e-14,
            "{exact}"
        );
    }
    eprintln!("worst position {:e} m, heading {:e}", worst.0, worst.1);
    assert!(worst.0 < 1e-13 && worst.1 < 1e-12, "{worst:?}");
}

/// As `κ v |B| dt → 0` the step tends to the straight line `p + v h dt` with the first-order
/// turn: checked against RK4 (exact to rounding at such a small turn) at turns of 4.6e-7,
/// 4.6e-10 (the closed form), 4.6e-13 and 4.6e-15 rad (the first-order step below 1e-10), where
/// a direct transcription of the closed form would keep few digits.
#[test]
fn exact_step_keeps_its_accuracy_for_vanishing_turns() {
    let x = state(Vector3::new(0.01, -0.02, 0.03), Vector3::new(0.6, 0.0, 0.8));
    for strength in [1e-6, 1e-9, 1e-12, 1e-14] {
        let u = SVector::from([1e-3, 0.0, strength, 0.0]);
        let exact = ExactTipNeedle
            .transition(&x, &u, &kappa(), 0.0, 1.0)
            .unwrap();
        let fine = rk4(&x, &u, 1.0, 4);
        let scale = (exact - x).amax();
        assert!(
            (exact - fine).amax() <= 1e-15 * (1.0 + scale) + 1e-18,
            "B = {strength}: {exact} against {fine}"
        );
    }
}

/// Along `+B` and `−B` the heading is at an equilibrium, and without field it is not turned:
/// the step is the straight line `p + v h dt` to rounding.
#[test]
fn equilibria_and_no_field_give_straight_lines() {
    let h = Vector3::new(0.0, 0.6, 0.8);
    let x = state(Vector3::new(0.001, 0.002, 0.003), h);
    for b in [h * 0.03, -h * 0.03, Vector3::zeros()] {
        let u = SVector::from([2e-3, b[0], b[1], b[2]]);
        let next = ExactTipNeedle
            .transition(&x, &u, &kappa(), 0.0, 3.0)
            .unwrap();
        let expected = state(Vector3::new(0.001, 0.002, 0.003) + h * 6e-3, h);
        assert!((next - expected).amax() < 1e-17, "{next}");
    }
}

/// A turn far beyond what one RK4 step can follow (κ v |B| dt = 60): the heading ends on `b̂`
/// to rounding (its angle decays as `2 atan(tan(θ₀/2) e^{−60})`), and the position agrees with
/// RK4 at 10⁵ sub-steps. Starting perpendicular to `b̂`, the closed form gives the displacement
/// `v (b̂ (t + ln(½(1 + e^{−2λt}))/λ) + e (π/2 − Δθ)/λ)`, `Δθ → π/2`.
#[test]
fn a_fast_turn_ends_along_the_field() {
    let x = state(Vector3::zeros(), Vector3::x());
    let (v, dt) = (5e-3, 1.0);
    let strength = 60.0 / (DEFAULT_KAPPA_PER_TESLA * v * dt);
    let u = SVector::from([v, 0.0, strength, 0.0]);
    let next = ExactTipNeedle
        .transition(&x, &u, &kappa(), 0.0, dt)
        .unwrap();
    assert!(
        (next.fixed_rows::<3>(3) - Vector3::y()).amax() < 1e-15,
        "{next}"
    );
    let rate = 60.0;
    let along = dt + (0.5 * (1.0 + (-2.0 * rate * dt).exp())).ln() / rate;
    let sideways = (std::f64::consts::FRAC_PI_2 - 2.0 * (-rate * dt).exp().atan()) / rate;
    assert!((next[1] - v * along).abs() < 1e-17 && (next[0] - v * sideways).abs() < 1e-17);
    let fine = rk4(&x, &u, dt, 100_000);
    assert!((next - fine).amax() < 1e-12, "{next} against {fine}");
}

/// Its Jacobians (dual numbers through the closed form) agree with those of RK4 at fine
/// sub-steps to 1e-8 (RK4's truncation error bounds the difference): the position columns, the
/// heading columns along the unit sphere's tangent plane (where the normalization term RK4
/// carries has no first-order effect), and the input and parameter columns; at random points
/// and at `B = 0`, where the first-order step gives the field's columns.
#[test]
fn jacobians_match_fine_rk4() {
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..20 {
        let x = state(Vector3::new(0.01, 0.0, -0.01), unit(&mut rng));
        let b = unit(&mut rng) * rng.random_range(0.005..0.05);
        let u = SVector::from([rng.random_range(1e-3..5e-3), b[0], b[1], b[2]]);
        let exact = linearize(&ExactTipNeedle, &x, &u, &kappa(), 0.0, 0.5).unwrap();
        let fine = Discretized::new(TipNeedle::default(), Substeps::new(Rk4, 4000).unwrap());
        let reference = linearize(&fine, &x, &u, &kappa(), 0.0, 0.5).unwrap();
        assert!((exact.next - reference.next).amax() < 1e-12);
        assert!((exact.a.fixed_columns::<3>(0) - reference.a.fixed_columns::<3>(0)).amax() < 1e-8);
        let h = x.fixed_rows::<3>(3).into_owned();
        let tangent = Matrix3::identity() - h * h.transpose();
        let heading = |a: &SMatrix<f64, 6, 6>| a.fixed_view::<6, 3>(0, 3) * tangent;
        assert!(
            (heading(&exact.a) - heading(&reference.a)).amax() < 1e-8,
            "{} against {}",
            heading(&exact.a),
            heading(&reference.a)
        );
        assert!(
            (exact.b - reference.b).amax() < 1e-8 * (1.0 + reference.b.amax()),
            "{} against {}",
            exact.b,
            reference.b
        );
        assert!((exact.dp - reference.dp).amax() < 1e-8 * (1.0 + reference.dp.amax()));
    }
    // no field: the first-order step's field columns, κ v dt (I − h hᵀ) in h and half that
    // times v dt in p
    let x = state(Vector3::new(0.01, 0.0, -0.01), Vector3::new(0.6, 0.0, 0.8));
    let u = SVector::from([3e-3, 0.0, 0.0, 0.0]);
    let exact = linearize(&ExactTipNeedle, &x, &u, &kappa(), 0.0, 0.5).unwrap();
    let fine = Discretized::new(TipNeedle::default(), Substeps::new(Rk4, 400).unwrap());
    let reference = linearize(&fine, &x, &u, &kappa(), 0.0, 0.5).unwrap();
    assert!(
        (exact.b - reference.b).amax() < 1e-12,
        "{} against {}",
        exact.b,
        reference.b
    );
    assert!(exact.b.fixed_view::<3, 3>(3, 1).amax() > 0.5);
}

/// Near the anti-aligned heading (`h` 1e-3 and 1e-9 rad from `−b̂`, where `tan(θ₀/2)` is 2·10³
/// and 2·10⁹), after `λt = 8` and `20`: the heading's angle to `b̂` is
/// `θ = 2 atan(tan(θ₀/2) e^{−λt})` and the displacement `v (b̂ ln(sin θ₀ / sin θ) + e (θ₀ − θ)) / λ`,
/// both evaluated in those direct forms (no cancellation here), to 1e-12 of `v dt` in position
/// and 1e-14 in heading. At 1e-3
/// rad the step also agrees with RK4 at 2 × 10⁴ sub-steps.
#[test]
fn near_the_anti_aligned_heading_the_turn_is_exact() {
    for offset in [1e-3f64, 1e-9] {
        let h = Vector3::new(offset.sin(), -offset.cos(), 0.0);
        let x = state(Vector3::zeros(), h);
        for lt in [8.0, 20.0] {
            let (v, dt) = (2e-3, 1.0);
            let strength = lt / (DEFAULT_KAPPA_PER_TESLA * v * dt);
            let u = SVector::from([v, 0.0, strength, 0.0]);
            let next = ExactTipNeedle
                .transition(&x, &u, &kappa(), 0.0, dt)
                .unwrap();
            // θ₀ = π − offset: tan(θ₀/2) = 1/tan(offset/2) and sin θ₀ = sin(offset), which
            // keep the reference well conditioned
            let theta0 = std::f64::consts::PI - offset;
            let tau = (-lt).exp() / (0.5 * offset).tan();
            let theta = 2.0 * tau.atan();
            // sin θ and cos θ from τ = tan(θ/2): θ may be close to π
            let (sin, cos) = (
                2.0 * tau / (1.0 + tau * tau),
                (1.0 - tau * tau) / (1.0 + tau * tau),
            );
            let rate = lt / dt;
            let expected = state(
                Vector3::new(
                    v * (theta0 - theta) / rate,
                    v * (offset.sin() / sin).ln() / rate,
                    0.0,
                ),
                Vector3::new(sin, cos, 0.0),
            );
            let error = next - expected;
            assert!(
                error.fixed_rows::<3>(0).amax() < 1e-12 * v * dt
                    && error.fixed_rows::<3>(3).amax() < 1e-14,
                "offset {offset}, λt {lt}: {} off",
                (next - expected).transpose()
            );
            if offset > 1e-6 {
                let fine = rk4(&x, &u, dt, 20_000);
                assert!((next - fine).amax() < 1e-10, "{next} against {fine}");
            }
        }
    }
}

/// A heading 5e-7 longer than unit (within the tolerance) is used as its direction: the step
/// is that of the unit heading, and returns a unit heading.
#[test]
fn a_nearly_unit_heading_is_used_as_its_direction() {
    let h = Vector3::new(1e-3, -1.0, 0.0f64);
    assert!((h.norm() - 1.0 - 5e-7).abs() < 1e-12);
    let u = SVector::from([2e-3, 0.0, 8.0 / (DEFAULT_KAPPA_PER_TESLA * 2e-3), 0.0]);
    let long = ExactTipNeedle.transition(&state(Vector3::zeros(), h), &u, &kappa(), 0.0, 1.0);
    let unit = ExactTipNeedle.transition(
        &state(Vector3::zeros(), h.normalize()),
        &u,
        &kappa(),
        0.0,
        1.0,
    );
    let (long, unit) = (long.unwrap(), unit.unwrap());
    assert!((long - unit).amax() < 1e-15, "{long} against {unit}");
    assert!((long.fixed_rows::<3>(3).norm() - 1.0).abs() < 1e-15);
}

/// Bad input is a typed error with its context.
#[test]
fn bad_input_is_a_typed_error() {
    let x = state(Vector3::zeros(), Vector3::x());
    let u = SVector::from([1e-3, 0.0, 0.01, 0.0]);
    assert!(matches!(
        ExactTipNeedle.transition(&x, &u, &kappa(), 0.0, 0.0),
        Err(ModelError::InvalidStep { .. })
    ));
    let long = state(Vector3::zeros(), Vector3::x() * 1.01);
    assert!(matches!(
        ExactTipNeedle.transition(&long, &u, &kappa(), 2.0, 0.1),
        Err(ModelError::Domain { t, .. }) if t.to_bits() == 2f64.to_bits()
    ));
    let huge = SVector::from([1e-3, f64::MAX, f64::MAX, 0.0]);
    assert!(matches!(
        ExactTipNeedle.transition(&x, &huge, &kappa(), 0.0, 0.1),
        Err(ModelError::NonFinite { .. } | ModelError::Domain { .. })
    ));
    let nan = SVector::from([1e-3, f64::NAN, 0.01, 0.0]);
    assert!(matches!(
        ExactTipNeedle.transition(&x, &nan, &kappa(), 0.0, 0.1),
        Err(ModelError::NonFinite {
            what: "input",
            name: "Bx",
            ..
        })
    ));
}
