//! The filters of the inference core against independent computations: on linear-Gaussian
//! models the EKF, the UKF (unscented and cubature rules) and the square-root EKF all equal a
//! textbook Kalman filter written here in information form, and the extended and unscented RTS
//! smoothers equal a textbook RTS smoother; the online EKF and the batch pass give identical
//! numbers; on a strongly nonlinear model the UKF beats the EKF; `max_step` does not split
//! intervals by round-off.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, DVector, Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{
    DiscretePlant, Gaussian, InputSchedule, Measurement, ModelError, Scalar, Signal,
};
use steer_observers::inference::SigmaRule;
use steer_observers::{
    Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, SquareRootEkf, StateSpaceModel, TimeGrid,
    Ukf, filter, filter_square_root, filter_unscented, smooth,
};

/// Constant velocity in the plane, x = [px, py, vx, vy], with an acceleration input (exact ZOH).
struct ConstantVelocity;
impl DiscretePlant<4, 2> for ConstantVelocity {
    fn states(&self) -> [Signal; 4] {
        [
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("vx", "m/s"),
            Signal::new("vy", "m/s"),
        ]
    }
    fn inputs(&self) -> [Signal; 2] {
        [Signal::new("ax", "m/s^2"), Signal::new("ay", "m/s^2")]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 4>,
        u: &SVector<D, 2>,
        _p: &SVector<D, 0>,
        _t: f64,
        dt: f64,
    ) -> Result<SVector<D, 4>, ModelError> {
        let h = 0.5 * dt * dt;
        Ok(SVector::from([
            x[0] + x[2] * dt + u[0] * h,
            x[1] + x[3] * dt + u[1] * h,
            x[2] + u[0] * dt,
            x[3] + u[1] * dt,
        ]))
    }
}

fn transition_matrix(dt: f64) -> Matrix4<f64> {
    Matrix4::new(
        1.0, 0.0, dt, 0.0, //
        0.0, 1.0, 0.0, dt, //
        0.0, 0.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    )
}

fn input_matrix(dt: f64) -> SMatrix<f64, 4, 2> {
    let h = 0.5 * dt * dt;
    SMatrix::<f64, 4, 2>::new(h, 0.0, 0.0, h, dt, 0.0, 0.0, dt)
}

/// y = position.
struct PositionXY;
impl Measurement<4, 2, 0, 2> for PositionXY {
    fn outputs(&self) -> [Signal; 2] {
        [Signal::new("px", "m"), Signal::new("py", "m")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 4>,
        _u: &SVector<D, 2>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([x[0], x[1]]))
    }
}

const DT: f64 = 0.1;
const STEPS: usize = 60;

fn q_per_step() -> Matrix4<f64> {
    // white-acceleration noise of intensity 0.5 m²/s³ (discretized exactly)
    let (q, d) = (0.5, DT);
    let (a, b, c) = (q * d.powi(3) / 3.0, q * d.powi(2) / 2.0, q * d);
    Matrix4::new(
        a, 0.0, b, 0.0, //
        0.0, a, 0.0, b, //
        b, 0.0, c, 0.0, //
        0.0, b, 0.0, c,
    )
}

fn r() -> Matrix2<f64> {
    Matrix2::new(0.04, 0.01, 0.01, 0.09)
}

struct Case {
    model: StateSpaceModel<ConstantVelocity, 4, 2, 0>,
    prior: Gaussian<4>,
    inputs: InputSchedule<2>,
    log: MeasurementLog,
    us: Vec<Vector2<f64>>,
    ys: Vec<Option<Vector2<f64>>>,
}

fn case(seed: u64) -> Case {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut normal = move || rng.sample::<f64, _>(StandardNormal);
    let model = StateSpaceModel::new(
        ConstantVelocity,
        SVector::zeros(),
        ProcessNoise::PerStep(q_per_step()),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 2>::new("camera", PositionXY),
        DMatrix::from_column_slice(2, 2, r().as_slice()),
    )
    .unwrap();
    let prior = Gaussian::new(
        Vector4::new(0.2, -0.1, 1.0, 0.5),
        Matrix4::from_diagonal(&Vector4::new(0.5, 0.5, 0.2, 0.2)),
    )
    .unwrap();
    let (lq, lr) = (
        q_per_step().cholesky().unwrap().unpack(),
        r().cholesky().unwrap().unpack(),
    );
    let mut inputs = InputSchedule::new();
    let mut log = MeasurementLog::new(vec![SensorChannel::new(
        "camera",
        &[Signal::new("px", "m"), Signal::new("py", "m")],
    )])
    .unwrap();
    let (mut us, mut ys) = (Vec::new(), Vec::new());
    let mut x = Vector4::new(0.0, 0.0, 1.0, 0.5);
    for n in 0..STEPS {
        let t = n as f64 * DT;
        let u = Vector2::new((0.7 * t).sin(), (0.4 * t).cos());
        inputs.push(t, u).unwrap();
        us.push(u);
        if n % 5 == 2 {
            ys.push(None); // a missing sample: the grid steps through it
        } else {
            let y = Vector2::new(x[0], x[1]) + lr * Vector2::new(normal(), normal());
            log.push(t, 0, y.iter().copied().collect()).unwrap();
            ys.push(Some(y));
        }
        x = transition_matrix(DT) * x
            + input_matrix(DT) * u
            + lq * Vector4::new(normal(), normal(), normal(), normal());
    }
    Case {
        model,
        prior,
        inputs,
        log,
        us,
        ys,
    }
}

/// The textbook Kalman filter in information form, `P⁺ = (P⁻¹ + HᵀR⁻¹H)⁻¹`,
/// `x⁺ = P⁺(P⁻¹x + HᵀR⁻¹y)` (a different formula from the Joseph and Potter updates under
/// test), and the textbook RTS smoother. Returns (predicted, filtered, smoothed) moments.
type Moments = Vec<(DVector<f64>, DMatrix<f64>)>;
fn textbook(c: &Case) -> (Moments, Moments, Moments) {
    let a = DMatrix::from_column_slice(4, 4, transition_matrix(DT).as_slice());
    let b = DMatrix::from_column_slice(4, 2, input_matrix(DT).as_slice());
    let q = DMatrix::from_column_slice(4, 4, q_per_step().as_slice());
    let h = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let r_inv = DMatrix::from_column_slice(2, 2, r().as_slice())
        .try_inverse()
        .unwrap();
    let mut x = DVector::from_column_slice(c.prior.mean.as_slice());
    let mut p = DMatrix::from_column_slice(4, 4, c.prior.cov.as_slice());
    let (mut predicted, mut filtered) = (Vec::new(), Vec::new());
    for n in 0..STEPS {
        if n > 0 {
            let u = DVector::from_column_slice(c.us[n - 1].as_slice());
            x = &a * &x + &b * u;
            p = &a * &p * a.transpose() + &q;
        }
        predicted.push((x.clone(), p.clone()));
        if let Some(y) = c.ys[n] {
            let p_inv = p.clone().try_inverse().unwrap();
            let post = (&p_inv + h.transpose() * &r_inv * &h)
                .try_inverse()
                .unwrap();
            x = &post
                * (&p_inv * &x + h.transpose() * &r_inv * DVector::from_column_slice(y.as_slice()));
            p = post;
        }
        filtered.push((x.clone(), p.clone()));
    }
    let mut smoothed = filtered.clone();
    for n in (0..STEPS - 1).rev() {
        let (pf, pp) = (&filtered[n].1, &predicted[n + 1].1);
        let gain = pf * a.transpose() * pp.clone().try_inverse().unwrap();
        let mean = &filtered[n].0 + &gain * (&smoothed[n + 1].0 - &predicted[n + 1].0);
        let cov = pf + &gain * (&smoothed[n + 1].1 - pp) * gain.transpose();
        smoothed[n] = (mean, cov);
    }
    (predicted, filtered, smoothed)
}

fn max_gap(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Every filter of the crate equals the textbook Kalman filter, and its smoothed pass the
/// textbook RTS smoother. Tolerance: 1e-12 on means of order 1 and covariances of order 0.1
/// (about 500 ulp over 60 steps of 4×4 algebra).
#[test]
fn every_filter_equals_the_kalman_filter_and_smoother_on_a_linear_model() {
    let c = case(7);
    let (predicted, filtered, smoothed) = textbook(&c);
    let settings = EkfSettings::default();
    let passes = [
        (
            "EKF",
            filter(&c.model, &c.prior, 0.0, &c.inputs, &c.log, &settings).unwrap(),
        ),
        (
            "UKF",
            filter_unscented(
                &c.model,
                &c.prior,
                0.0,
                &c.inputs,
                &c.log,
                &settings,
                SigmaRule::default(),
            )
            .unwrap(),
        ),
        (
            "UKF (α = 0.5, κ = 1)",
            filter_unscented(
                &c.model,
                &c.prior,
                0.0,
                &c.inputs,
                &c.log,
                &settings,
                SigmaRule::unscented(0.5, 2.0, 1.0).unwrap(),
            )
            .unwrap(),
        ),
        (
            "cubature",
            filter_unscented(
                &c.model,
                &c.prior,
                0.0,
                &c.inputs,
                &c.log,
                &settings,
                SigmaRule::Cubature,
            )
            .unwrap(),
        ),
        (
            "square-root EKF",
            filter_square_root(&c.model, &c.prior, 0.0, &c.inputs, &c.log, &settings).unwrap(),
        ),
    ];
    for (name, pass) in &passes {
        assert_eq!(pass.steps.len(), STEPS, "{name}");
        let s = smooth(pass).unwrap();
        for n in 0..STEPS {
            let st = &pass.steps[n];
            let gaps = [
                max_gap(st.predicted_mean.as_slice(), predicted[n].0.as_slice()),
                max_gap(st.predicted_cov.as_slice(), predicted[n].1.as_slice()),
                max_gap(st.filtered_mean.as_slice(), filtered[n].0.as_slice()),
                max_gap(st.filtered_cov.as_slice(), filtered[n].1.as_slice()),
                max_gap(s.means[n].as_slice(), smoothed[n].0.as_slice()),
                max_gap(s.covs[n].as_slice(), smoothed[n].1.as_slice()),
            ];
            let worst = gaps.iter().copied().fold(0.0, f64::max);
            assert!(worst < 1e-12, "{name} at step {n}: {gaps:?}");
        }
    }
}

/// The batch pass is a loop over the online filter: fed the same readings at the same times,
/// the online EKF ends with bit-identical numbers.
#[test]
fn online_ekf_and_batch_filter_give_identical_numbers() {
    let c = case(3);
    let settings = EkfSettings::default();
    let pass = filter(&c.model, &c.prior, 0.0, &c.inputs, &c.log, &settings).unwrap();
    let grid = TimeGrid::build(&c.model, &c.inputs, &c.log, 0.0, None, None).unwrap();
    let mut ekf = Ekf::new(&c.model, c.prior, 0.0, settings).unwrap();
    let mut log_likelihood = 0.0;
    for (n, &t) in grid.times.iter().enumerate() {
        if n > 0 {
            let t_prev = grid.times[n - 1];
            ekf.predict(&c.inputs.at(t_prev).unwrap(), t - t_prev)
                .unwrap();
        }
        for &(j, k) in &grid.updates[n] {
            let rec = ekf
                .correct(j, &c.log.records()[k].value, &c.inputs.at(t).unwrap())
                .unwrap();
            log_likelihood += rec.log_likelihood;
            assert_eq!(rec, pass.steps[n].updates[0]);
        }
        let b = ekf.belief();
        assert_eq!(b.mean, pass.steps[n].filtered_mean, "step {n}");
        assert_eq!(b.cov, pass.steps[n].filtered_cov, "step {n}");
    }
    assert_eq!(log_likelihood.to_bits(), pass.log_likelihood.to_bits());
}

/// Each filter's log-likelihood equals the exact one of the linear-Gaussian model, computed
/// here from the textbook predicted moments: Σ log N(y_n; H x⁻, H P⁻ Hᵀ + R).
#[test]
fn log_likelihoods_equal_the_exact_marginal_likelihood() {
    let c = case(11);
    let (predicted, _, _) = textbook(&c);
    let h = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let rr = DMatrix::from_column_slice(2, 2, r().as_slice());
    let mut exact = 0.0;
    for (n, y) in c.ys.iter().enumerate() {
        if let Some(y) = y {
            let s = &h * &predicted[n].1 * h.transpose() + &rr;
            let nu = DVector::from_column_slice(y.as_slice()) - &h * &predicted[n].0;
            let quad = (nu.transpose() * s.clone().try_inverse().unwrap() * &nu)[(0, 0)];
            exact += -0.5 * (quad + s.determinant().ln() + 2.0 * (2.0 * std::f64::consts::PI).ln());
        }
    }
    let settings = EkfSettings::default();
    let lls = [
        filter(&c.model, &c.prior, 0.0, &c.inputs, &c.log, &settings)
            .unwrap()
            .log_likelihood,
        filter_unscented(
            &c.model,
            &c.prior,
            0.0,
            &c.inputs,
            &c.log,
            &settings,
            SigmaRule::default(),
        )
        .unwrap()
        .log_likelihood,
        filter_square_root(&c.model, &c.prior, 0.0, &c.inputs, &c.log, &settings)
            .unwrap()
            .log_likelihood,
    ];
    for ll in lls {
        assert!((ll - exact).abs() < 1e-9 * exact.abs(), "{ll} vs {exact}");
    }
}

/// `max_step` splits an interval into whole pieces without round-off: 401 samples 0.05 s apart
/// at a 0.05 s maximum are 401 grid points, and `predict(u, 3·0.1)` at a 0.1 s maximum is three
/// 0.1 s steps (the same numbers as three explicit predictions).
#[test]
fn max_step_does_not_split_intervals_by_round_off() {
    let c = case(1);
    let mut log = MeasurementLog::new(vec![SensorChannel::new(
        "camera",
        &[Signal::new("px", "m"), Signal::new("py", "m")],
    )])
    .unwrap();
    for k in 0..401 {
        log.push(k as f64 * 0.05, 0, vec![0.0, 0.0]).unwrap();
    }
    let mut inputs = InputSchedule::new();
    inputs.push(0.0, Vector2::zeros()).unwrap();
    let grid = TimeGrid::build(&c.model, &inputs, &log, 0.0, Some(0.05), None).unwrap();
    assert_eq!(grid.times.len(), 401);
    let settings = EkfSettings::default().with_max_step(0.1).unwrap();
    let u = Vector2::new(0.3, -0.2);
    let mut whole = Ekf::new(&c.model, c.prior, 0.0, settings).unwrap();
    whole.predict(&u, 3.0 * 0.1).unwrap();
    let mut pieces = Ekf::new(&c.model, c.prior, 0.0, EkfSettings::default()).unwrap();
    for _ in 0..3 {
        pieces.predict(&u, 0.1).unwrap();
    }
    // three 0.1 s steps; four 0.075 s steps would add Q four times (trace differs by 0.25 Q)
    assert!((whole.belief().cov - pieces.belief().cov).amax() < 1e-15);
    assert!((whole.belief().mean - pieces.belief().mean).amax() < 1e-15);
}

/// The univariate nonstationary growth model (Kitagawa 1987; the standard case where
/// linearization fails): x⁺ = x/2 + 25x/(1 + x²) + 8 cos(1.2 k), y = x²/20, Q = 10, R = 1.
struct Growth;
impl DiscretePlant<1, 1> for Growth {
    fn states(&self) -> [Signal; 1] {
        [Signal::new("x", "1")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("k", "1")]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 1>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
        _dt: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        let x0 = x[0];
        Ok(SVector::from([x0 * 0.5
            + x0 * 25.0 / (x0 * x0 + 1.0)
            + (u[0] * 1.2).cos() * 8.0]))
    }
}

struct Squared;
impl Measurement<1, 1, 0, 1> for Squared {
    fn outputs(&self) -> [Signal; 1] {
        [Signal::new("y", "1")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 1>,
        _u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(SVector::from([x[0] * x[0] / 20.0]))
    }
}

/// RMS errors of the EKF and the UKF on the growth model over 100 seeded runs of 50 steps.
fn growth_rms(rule: SigmaRule) -> (f64, f64) {
    let model = StateSpaceModel::new(
        Growth,
        SVector::zeros(),
        ProcessNoise::PerStep(SMatrix::<f64, 1, 1>::new(10.0)),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 1>::new("y", Squared),
        DMatrix::identity(1, 1),
    )
    .unwrap();
    let prior = Gaussian::new(SVector::from([0.1]), SMatrix::<f64, 1, 1>::new(2.0)).unwrap();
    let (mut se_ekf, mut se_ukf, mut count) = (0.0, 0.0, 0.0);
    for seed in 0..100 {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut x = 0.1 + 2f64.sqrt() * rng.sample::<f64, _>(StandardNormal);
        let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).unwrap();
        let mut ukf = Ukf::new(&model, prior, 0.0, EkfSettings::default())
            .unwrap()
            .with_rule(rule);
        for k in 1..=50 {
            let u = SVector::from([(k - 1) as f64]);
            x = 0.5 * x
                + 25.0 * x / (1.0 + x * x)
                + 8.0 * (1.2 * (k - 1) as f64).cos()
                + 10f64.sqrt() * rng.sample::<f64, _>(StandardNormal);
            let y = x * x / 20.0 + rng.sample::<f64, _>(StandardNormal);
            ekf.predict(&u, 1.0).unwrap();
            ukf.predict(&u, 1.0).unwrap();
            ekf.correct(0, &[y], &u).unwrap();
            ukf.correct(0, &[y], &u).unwrap();
            se_ekf += (ekf.belief().mean[0] - x).powi(2);
            se_ukf += (ukf.belief().mean[0] - x).powi(2);
            count += 1.0;
        }
    }
    ((se_ekf / count).sqrt(), (se_ukf / count).sqrt())
}

/// Measured (this test, 100 seeds × 50 steps): EKF RMS 19.9 against the UKF's 9.5 (unscented,
/// α = 1, β = 2, κ = 2) and 13.3 (cubature). Asserted with a margin from that measurement: the
/// UKF's RMS is below 3/4 of the EKF's.
#[test]
fn the_ukf_beats_the_ekf_on_a_strongly_nonlinear_model() {
    for rule in [
        SigmaRule::unscented(1.0, 2.0, 2.0).unwrap(),
        SigmaRule::Cubature,
    ] {
        let (ekf, ukf) = growth_rms(rule);
        eprintln!("growth model: EKF RMS {ekf:.3}, UKF ({rule:?}) RMS {ukf:.3}");
        assert!(ukf < 0.75 * ekf, "{rule:?}: UKF {ukf} vs EKF {ekf}");
    }
}

/// The square-root EKF equals the Joseph-form EKF online as well, and its factor reproduces the
/// covariance.
#[test]
fn square_root_ekf_tracks_the_ekf_online() {
    let c = case(5);
    let mut ekf = Ekf::new(&c.model, c.prior, 0.0, EkfSettings::default()).unwrap();
    let mut srf = SquareRootEkf::new(&c.model, c.prior, 0.0, EkfSettings::default()).unwrap();
    for n in 0..STEPS {
        if n > 0 {
            ekf.predict(&c.us[n - 1], DT).unwrap();
            srf.predict(&c.us[n - 1], DT).unwrap();
        }
        if let Some(y) = c.ys[n] {
            let a = ekf.correct(0, y.as_slice(), &c.us[n]).unwrap();
            let b = srf.correct(0, y.as_slice(), &c.us[n]).unwrap();
            assert!((a.nis - b.nis).abs() < 1e-10 * a.nis.max(1.0));
        }
        let (a, b) = (ekf.belief(), srf.belief());
        assert!((a.mean - b.mean).amax() < 1e-12, "step {n}");
        assert!((a.cov - b.cov).amax() < 1e-13, "step {n}");
        assert!((srf.sqrt_cov() * srf.sqrt_cov().transpose() - b.cov).amax() < 1e-15);
    }
}

/// Bad settings and priors are rejected when a filter is built, not at the first step (a
/// `max_step` of 0 would otherwise split every interval forever).
#[test]
fn filters_reject_bad_settings_and_priors_when_built() {
    let c = case(2);
    let zero_step = EkfSettings {
        max_step: Some(0.0),
        ..EkfSettings::default()
    };
    assert!(Ekf::new(&c.model, c.prior, 0.0, zero_step).is_err());
    assert!(Ukf::new(&c.model, c.prior, 0.0, zero_step).is_err());
    assert!(SquareRootEkf::new(&c.model, c.prior, 0.0, zero_step).is_err());
    let gate = EkfSettings {
        nis_gate: Some(f64::NAN),
        ..EkfSettings::default()
    };
    assert!(Ekf::new(&c.model, c.prior, 0.0, gate).is_err());
    let until = EkfSettings {
        until: Some(f64::INFINITY),
        ..EkfSettings::default()
    };
    assert!(Ekf::new(&c.model, c.prior, 0.0, until).is_err());
    let indefinite = Gaussian {
        mean: c.prior.mean,
        cov: Matrix4::from_diagonal(&Vector4::new(1.0, -1.0, 1.0, 1.0)),
    };
    assert!(Ekf::new(&c.model, indefinite, 0.0, EkfSettings::default()).is_err());
    assert!(Ekf::new(&c.model, c.prior, f64::NAN, EkfSettings::default()).is_err());
}

/// Non-finite inputs and readings end in typed errors in every filter, and the belief is left
/// as it was (never NaN, never silently clamped).
#[test]
fn non_finite_inputs_are_typed_errors_and_leave_the_belief_unchanged() {
    let c = case(4);
    let bad_u = Vector2::new(f64::NAN, 0.0);
    let good_u = Vector2::zeros();
    fn check(f: &mut impl Filter<4, 2>, bad_u: &Vector2<f64>, good_u: &Vector2<f64>) {
        let before = f.belief();
        assert!(f.predict(bad_u, DT).is_err());
        assert!(f.correct(0, &[f64::NAN, 0.0], good_u).is_err());
        assert!(f.correct(0, &[0.0], good_u).is_err()); // wrong size
        assert!(f.correct(7, &[0.0, 0.0], good_u).is_err()); // no such sensor
        assert!(f.predict(good_u, -1.0).is_err());
        let after = f.belief();
        assert_eq!(before.mean, after.mean);
        assert_eq!(before.cov, after.cov);
        assert!(f.predict(good_u, DT).is_ok() && f.correct(0, &[0.1, 0.0], good_u).is_ok());
    }
    let s = EkfSettings::default();
    check(
        &mut Ekf::new(&c.model, c.prior, 0.0, s).unwrap(),
        &bad_u,
        &good_u,
    );
    check(
        &mut Ukf::new(&c.model, c.prior, 0.0, s).unwrap(),
        &bad_u,
        &good_u,
    );
    check(
        &mut SquareRootEkf::new(&c.model, c.prior, 0.0, s).unwrap(),
        &bad_u,
        &good_u,
    );
}
