//! Reused covariance updates (`inference::CorrectionMemo`, `PredictionMemo` and the EKF's memos)
//! against the same updates computed afresh by the core's plain functions: a reused update is
//! the computed one to the bit, for covariances that settle to a fixed point and for those that
//! settle to a cycle of rounding; inputs that differ in one bit (even only in the sign of a
//! zero) are never reused; a gated correction and a failing update are handled as without a
//! memo.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, Matrix1, Matrix1x2, Matrix2, SMatrix, SVector, Vector1, Vector2, Vector4};
use steer_framework::{DiscretePlant, Gaussian};
use steer_observers::inference::{
    CorrectionMemo, Factor, InferenceError, MEMO_UPDATES, PredictionMemo, correct, correct_reusing,
    predict_covariance_and_cross, predict_covariance_and_cross_reusing,
};
use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
use steer_plants::{ConstantVelocityPlane, PlanePosition};

const DT: f64 = 0.1;

/// The plane's constant-velocity model with position readings, `Q = q I` per second and
/// `R = r I`.
fn model(q: f64, r: f64) -> StateSpaceModel<ConstantVelocityPlane, 4, 0, 0> {
    StateSpaceModel::new(
        ConstantVelocityPlane,
        SVector::zeros(),
        ProcessNoise::PerSecond(SMatrix::<f64, 4, 4>::identity() * q),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 2>::new("position", PlanePosition),
        DMatrix::identity(2, 2) * r,
    )
    .unwrap()
}

/// A reading at step `k` of a target moving at (1, 0.5) m/s, with a deterministic wiggle.
fn reading(k: usize) -> [f64; 2] {
    let t = DT * (k + 1) as f64;
    [
        t + 0.01 * (k as f64).sin(),
        0.5 * t + 0.01 * (1.7 * k as f64).cos(),
    ]
}

/// The EKF's steps computed with the core's plain functions, independently of the filter's
/// memos: `x⁻ = F(x)`, `P⁻ = A P Aᵀ + Q Δt`, then the Joseph correction with `H = [I 0]`.
fn plain_run(q: f64, r: f64, steps: usize) -> Vec<Gaussian<4>> {
    let (plant, h) = (ConstantVelocityPlane, SMatrix::<f64, 2, 4>::identity());
    let a = SMatrix::<f64, 4, 4>::new(
        1.0, 0.0, DT, 0.0, //
        0.0, 1.0, 0.0, DT, //
        0.0, 0.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    );
    let noise = ProcessNoise::PerSecond(SMatrix::<f64, 4, 4>::identity() * q).discrete(DT);
    let (mut x, mut p) = (
        Vector4::new(0.0, 0.0, 1.0, 0.5),
        SMatrix::<f64, 4, 4>::identity(),
    );
    let zero = SVector::<f64, 0>::zeros();
    (0..steps)
        .map(|k| {
            x = plant.transition(&x, &zero, &zero, 0.0, DT).unwrap();
            p = predict_covariance_and_cross(&p, &a, &noise).unwrap().cov;
            let y = Vector2::from(reading(k));
            let factor = Factor::new(y - h * x, h, Matrix2::identity() * r).unwrap();
            correct(&mut x, &mut p, &factor, None).unwrap();
            Gaussian { mean: x, cov: p }
        })
        .collect()
}

/// The period the covariances settle to (none within the run).
fn settled_period(run: &[Gaussian<4>]) -> Option<usize> {
    let last = run.last()?.cov;
    (1..=MEMO_UPDATES * 2).find(|&p| run.len() > p && run[run.len() - 1 - p].cov == last)
}

#[test]
fn the_ekf_with_its_memos_gives_the_plain_updates_to_the_bit_at_a_fixed_point_and_on_cycles() {
    // (q, r) chosen so that the covariance settles to a fixed point and to cycles of rounding
    // (the period is measured on the plain run, not assumed)
    let cases = [
        (0.1, 0.01),
        (1.0, 0.3),
        (0.02, 2.0),
        (0.5, 0.05),
        (3.0, 0.7),
        (0.07, 0.11),
    ];
    let steps = 1500;
    let mut periods = Vec::new();
    for (q, r) in cases {
        let plain = plain_run(q, r, steps);
        let model = model(q, r);
        let prior = Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 0.5), SMatrix::identity()).unwrap();
        let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).unwrap();
        for (k, expected) in plain.iter().enumerate() {
            ekf.predict(&SVector::zeros(), DT).unwrap();
            ekf.correct(0, &reading(k), &SVector::zeros()).unwrap();
            let belief = ekf.belief();
            assert_eq!(belief.mean, expected.mean, "q {q}, r {r}: mean at step {k}");
            assert_eq!(
                belief.cov, expected.cov,
                "q {q}, r {r}: covariance at step {k}"
            );
        }
        let period = settled_period(&plain);
        let reused = ekf.reused_updates();
        if period.is_some_and(|p| p <= MEMO_UPDATES) {
            // after the transient (a few hundred steps at most) every update is reused
            assert!(
                reused.predictions > 1000 && reused.corrections > 1000,
                "q {q}, r {r}: period {period:?}, reused {reused:?}"
            );
        }
        periods.push(period);
    }
    assert!(
        periods.contains(&Some(1)),
        "no fixed point among {periods:?}"
    );
    assert!(
        periods.iter().any(|p| p.is_some_and(|p| p > 1)),
        "no cycle among {periods:?}"
    );
}

#[test]
fn a_copy_of_the_ekf_starts_without_memos_and_gives_the_same_numbers() {
    let model = model(0.1, 0.01);
    let prior = Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 0.5), SMatrix::identity()).unwrap();
    let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).unwrap();
    for k in 0..600 {
        ekf.predict(&SVector::zeros(), DT).unwrap();
        ekf.correct(0, &reading(k), &SVector::zeros()).unwrap();
    }
    let mut copy = ekf.clone();
    assert_eq!(copy.reused_updates().predictions, 0);
    for k in 600..700 {
        for f in [&mut ekf, &mut copy] {
            f.predict(&SVector::zeros(), DT).unwrap();
            f.correct(0, &reading(k), &SVector::zeros()).unwrap();
        }
        assert_eq!(ekf.belief(), copy.belief(), "step {k}");
    }
    assert!(copy.reused_updates().corrections > 90);
}

/// A 1-output factor on the 2-state model.
fn factor(residual: f64) -> Factor<nalgebra::Const<2>, nalgebra::Const<1>> {
    Factor::new(
        Vector1::new(residual),
        Matrix1x2::new(1.0, 0.0),
        Matrix1::new(0.5),
    )
    .unwrap()
}

#[test]
fn a_correction_is_reused_only_for_the_same_bits_and_a_zero_of_the_other_sign_is_not() {
    let p = Matrix2::new(2.0, 0.0, 0.0, 1.0);
    let mut memo = CorrectionMemo::default();
    let run = |p: &Matrix2<f64>, memo: &mut CorrectionMemo| {
        let (mut x, mut cov) = (Vector2::zeros(), *p);
        let c = correct_reusing(&mut x, &mut cov, &factor(1.0), None, memo).unwrap();
        let (mut x2, mut cov2) = (Vector2::zeros(), *p);
        let plain = correct(&mut x2, &mut cov2, &factor(1.0), None).unwrap();
        assert_eq!((x, cov), (x2, cov2));
        assert_eq!(
            (c.nis, c.log_likelihood, c.gain),
            (plain.nis, plain.log_likelihood, plain.gain)
        );
    };
    run(&p, &mut memo);
    run(&p, &mut memo);
    assert_eq!(memo.reuses(), 1);
    // −0 == 0 as numbers, but not as bits: computed again, not reused
    let signed_zero = Matrix2::new(2.0, -0.0, -0.0, 1.0);
    run(&signed_zero, &mut memo);
    assert_eq!(memo.reuses(), 1);
    // one unit in the last place
    let nudged = Matrix2::new(2.0, 0.0, 0.0, f64::from_bits(1.0f64.to_bits() + 1));
    run(&nudged, &mut memo);
    assert_eq!(memo.reuses(), 1);
    // the first one is still kept
    run(&p, &mut memo);
    assert_eq!(memo.reuses(), 2);
}

#[test]
fn a_gated_correction_then_an_accepted_one_with_the_same_inputs_is_the_plain_update() {
    let p = Matrix2::new(2.0, 0.3, 0.3, 1.0);
    let mut memo = CorrectionMemo::default();
    // rejected: the NIS of a residual of 10 with S = 2.5 is 40
    let (mut x, mut cov) = (Vector2::zeros(), p);
    let c = correct_reusing(&mut x, &mut cov, &factor(10.0), Some(9.0), &mut memo).unwrap();
    assert!(!c.accepted && cov == p && x == Vector2::zeros());
    // the same P, H and R, accepted: the stored part is reused, the covariance computed now
    let c = correct_reusing(&mut x, &mut cov, &factor(1.0), Some(9.0), &mut memo).unwrap();
    assert!(c.accepted);
    assert_eq!(memo.reuses(), 1);
    let (mut x2, mut cov2) = (Vector2::zeros(), p);
    correct(&mut x2, &mut cov2, &factor(1.0), Some(9.0)).unwrap();
    assert_eq!((x, cov), (x2, cov2));
}

#[test]
fn a_failing_update_fails_every_time_its_inputs_repeat() {
    // an indefinite prior: the innovation covariance 1 − 2 + 0.5 < 0 has no factor
    let p = Matrix2::new(-1.0, 0.0, 0.0, 1.0);
    let mut memo = CorrectionMemo::default();
    for _ in 0..3 {
        let (mut x, mut cov) = (Vector2::zeros(), p);
        let e = correct_reusing(&mut x, &mut cov, &factor(1.0), None, &mut memo).unwrap_err();
        assert!(
            matches!(e, InferenceError::NotPositiveDefinite { .. }),
            "{e}"
        );
        assert_eq!((x, cov), (Vector2::zeros(), p));
    }
    assert_eq!(memo.reuses(), 0);
    // a prediction that loses definiteness: not stored either
    let mut memo = PredictionMemo::default();
    for _ in 0..3 {
        let e = predict_covariance_and_cross_reusing(
            &p,
            &Matrix2::identity(),
            &Matrix2::zeros(),
            &mut memo,
        )
        .unwrap_err();
        assert!(matches!(e, InferenceError::LostDefiniteness { .. }), "{e}");
    }
    assert_eq!(memo.reuses(), 0);
}

#[test]
fn inputs_that_never_repeat_are_computed_every_time() {
    // a covariance that keeps growing (no measurement): no two predictions share their inputs
    let a = Matrix2::new(1.0, DT, 0.0, 1.0);
    let q = Matrix2::identity() * 0.01;
    let (mut p, mut p2) = (Matrix2::identity(), Matrix2::identity());
    let mut memo = PredictionMemo::default();
    for _ in 0..500 {
        p = predict_covariance_and_cross(&p, &a, &q).unwrap().cov;
        p2 = predict_covariance_and_cross_reusing(&p2, &a, &q, &mut memo)
            .unwrap()
            .cov;
        assert_eq!(p, p2);
    }
    assert_eq!(memo.reuses(), 0);
}
