//! The exact step of the tip-heading needle (`ExactTipNeedle`) against RK4 with fine sub-steps
//! of the continuous model (`TipNeedle`, an independent integration), its closed-form limits
//! (equilibria along ±B, a straight line without field, the turn's end state after a fast turn),
//! its AD Jacobians against RK4's, and its typed errors.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{SVector, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use steer_framework::{DiscretePlant, Discretized, ModelError, Rk4, Substeps, linearize};
use steer_plants::tip_needle::{DEFAULT_KAPPA_PER_TESLA, ExactTipNeedle, TipNeedle};

fn unit(rng: &mut StdRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n < 1.0 {
            return v / n;
        }
    }
}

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
/// turn: checked against RK4 (exact to rounding at such a small turn) at turns of 1e-6 … 1e-14
/// rad, where a difference of the closed form's terms would lose every digit.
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
/// sub-steps to 1e-8 (RK4's truncation error bounds the difference).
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
        // ∂/∂h differs by the normalization term RK4 carries off the unit sphere; compare the
        // position and the input and parameter columns, which do not see it
        assert!((exact.a.fixed_columns::<3>(0) - reference.a.fixed_columns::<3>(0)).amax() < 1e-8);
        assert!(
            (exact.b - reference.b).amax() < 1e-8 * (1.0 + reference.b.amax()),
            "{} against {}",
            exact.b,
            reference.b
        );
        assert!((exact.dp - reference.dp).amax() < 1e-8 * (1.0 + reference.dp.amax()));
    }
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
