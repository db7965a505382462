//! EM identification: monotone log-likelihood and recovery of Q and R on a linear-Gaussian model,
//! floors and structures, and a typed divergence status at the bicycle model's singularity.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, SMatrix, SVector};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{
    DiscretePlant, Discretized, Gaussian, InputSchedule, Measurement, ModelError, Outcome, Reason,
    Rk4, Scalar, Signal,
};
use steer_observers::{
    AugmentedSize, EmResult, EmSettings, EstimationError, EstimationProblem, ProcessNoise,
    SensorModel, Sizes, StateSpaceModel, Structure, identify,
};

/// x⁺ = A x + B u, A = [[1, dt], [0, 0.95]], B = [0, dt].
struct Damped;
impl DiscretePlant<2, 1> for Damped {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("pos", "m"), Signal::new("vel", "m/s")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("acc", "m/s^2")]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
        dt: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([x[0] + x[1] * dt, x[1] * 0.95 + u[0] * dt]))
    }
}

struct Position;
impl Measurement<2, 1, 0, 1> for Position {
    fn outputs(&self) -> [Signal; 1] {
        [Signal::new("pos", "m")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        _u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(SVector::from([x[0]]))
    }
}

const Q_TRUE: [f64; 2] = [4e-3, 1e-3];
const R_TRUE: f64 = 0.01;

fn data(n: usize, seed: u64) -> (InputSchedule<1>, MeasurementLog) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut inputs = InputSchedule::new();
    let mut log =
        MeasurementLog::new(vec![SensorChannel::new("gps", &[Signal::new("pos", "m")])]).unwrap();
    let mut x = SVector::from([0.0, 0.5]);
    for k in 0..n {
        let t = k as f64;
        let u = (0.1 * t).sin();
        inputs.push(t, SVector::from([u])).unwrap();
        let v: f64 = StandardNormal.sample(&mut rng);
        log.push(t, 0, vec![x[0] + R_TRUE.sqrt() * v]).unwrap();
        let w: [f64; 2] = [
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        ];
        x = Damped
            .transition(&x, &SVector::from([u]), &SVector::zeros(), t, 1.0)
            .unwrap()
            + SVector::from([Q_TRUE[0].sqrt() * w[0], Q_TRUE[1].sqrt() * w[1]]);
    }
    (inputs, log)
}

fn model(q: f64, r: f64) -> StateSpaceModel<Damped, 2, 1, 0> {
    StateSpaceModel::new(
        Damped,
        SVector::zeros(),
        ProcessNoise::PerStep(SMatrix::<f64, 2, 2>::identity() * q),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 1>::new("gps", Position),
        DMatrix::from_element(1, 1, r),
    )
    .unwrap()
}

/// EM through the problem-and-settings entry point.
fn em_fit<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &StateSpaceModel<F, NX, NU, NP>,
    prior: &Gaussian<NX>,
    parameter_cov: &SMatrix<f64, NP, NP>,
    t0: f64,
    inputs: &InputSchedule<NU>,
    log: &MeasurementLog,
    settings: &EmSettings,
) -> Result<EmResult<NX, NP>, EstimationError>
where
    F: DiscretePlant<NX, NU, NP>,
    Sizes<NX, NP>: AugmentedSize<NX, NP>,
{
    let problem = EstimationProblem::new(model, *prior, t0, inputs, log)?
        .with_parameter_prior(*parameter_cov)?;
    identify(&problem, settings)
}

#[test]
fn linear_gaussian_em_log_likelihood_never_decreases_and_recovers_q_and_r() {
    let (inputs, log) = data(1500, 21);
    let prior = Gaussian::new(SVector::from([0.0, 0.0]), SMatrix::identity()).unwrap();
    let settings = EmSettings {
        q_structure: Structure::Diagonal,
        max_iterations: 300,
        tolerance: 1e-6,
        ..EmSettings::default()
    };
    let fit = em_fit(
        &model(1e-1, 1.0),
        &prior,
        &SMatrix::zeros(),
        0.0,
        &inputs,
        &log,
        &settings,
    )
    .unwrap();
    let ll: Vec<f64> = fit.history.iter().map(|h| h.log_likelihood).collect();
    for w in ll.windows(2) {
        // EM (and the ECM step on x₀) cannot lower the likelihood of a linear-Gaussian model
        assert!(
            w[1] >= w[0] - 1e-9 * w[0].abs(),
            "log-likelihood fell: {} -> {}",
            w[0],
            w[1]
        );
    }
    assert!(
        ll.last().unwrap() > &(ll[0] + 100.0),
        "EM made no progress: {ll:?}"
    );
    // 1500 samples: sampling error of a variance ~ sqrt(2/1500) ≈ 4 %; allow 25 %
    let r = fit.r[0].1[(0, 0)];
    assert!((r - R_TRUE).abs() < 0.25 * R_TRUE, "R = {r}");
    assert!(
        (fit.q[(0, 0)] - Q_TRUE[0]).abs() < 0.35 * Q_TRUE[0],
        "Q = {}",
        fit.q
    );
    assert!(
        (fit.q[(1, 1)] - Q_TRUE[1]).abs() < 0.35 * Q_TRUE[1],
        "Q = {}",
        fit.q
    );
    // the parameters and likelihood settle well before 300 iterations
    assert_eq!(fit.outcome, Outcome::Converged, "{:?}", fit.outcome);
    assert!(fit.history.len() < 300);
}

#[test]
fn floors_and_structures_are_applied_and_reported() {
    let (inputs, log) = data(300, 4);
    let prior = Gaussian::new(SVector::from([0.0, 0.0]), SMatrix::identity()).unwrap();
    let settings = EmSettings {
        q_structure: Structure::Scalar,
        max_iterations: 5,
        ..EmSettings::default()
    }
    .with_r_floor("gps", 0.05);
    let fit = em_fit(
        &model(1e-2, 1e-2),
        &prior,
        &SMatrix::zeros(),
        0.0,
        &inputs,
        &log,
        &settings,
    )
    .unwrap();
    assert!(fit.floors_applied > 0);
    assert!((fit.r[0].1[(0, 0)] - 0.05).abs() < 1e-15); // truth 0.01 lies below the floor
    assert!((fit.q[(0, 0)] - fit.q[(1, 1)]).abs() < 1e-18 && fit.q[(0, 1)].abs() < 1e-300);
    assert_eq!(fit.outcome, Outcome::IterationLimit);
    assert_eq!(fit.history.len(), 5);
    // unknown sensor names in the settings are rejected up front
    let bad = EmSettings::default().with_r_floor("camera", 1.0);
    assert!(
        em_fit(
            &model(1e-2, 1e-2),
            &prior,
            &SMatrix::zeros(),
            0.0,
            &inputs,
            &log,
            &bad
        )
        .is_err()
    );
}

#[test]
fn bicycle_model_at_its_singularity_ends_with_a_typed_status_not_nan() {
    use steer_plants::{BicycleNeedle, FieldSensor, PositionCameraXY};
    // field rotating at 0.5 rad/s away from a needle that cannot follow: Bᵀh crosses 0 within 4 s
    let mut inputs = InputSchedule::new();
    let mut log = MeasurementLog::new(vec![
        SensorChannel::new("camera", &[Signal::new("px", "m"), Signal::new("py", "m")]),
        SensorChannel::new(
            "field",
            &[
                Signal::new("Bx", ""),
                Signal::new("By", ""),
                Signal::new("Bz", ""),
            ],
        ),
    ])
    .unwrap();
    for k in 0..60 {
        let t = k as f64 * 0.1;
        inputs
            .push(t, SVector::from([0.002, 0.0, 0.0, 0.5]))
            .unwrap();
        let angle: f64 = 0.5 * t; // the field direction, measured exactly
        log.push(t, 0, vec![0.0, -0.002 * t]).unwrap();
        log.push(t, 1, vec![angle.sin(), -angle.cos(), 0.0])
            .unwrap();
    }
    let model = StateSpaceModel::new(
        Discretized::new(BicycleNeedle::default(), Rk4),
        SVector::from([5.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * 1e-8),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 2>::new("camera", PositionCameraXY),
        DMatrix::identity(2, 2) * 2.7e-9,
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 3>::new("field", FieldSensor),
        DMatrix::identity(3, 3) * 1e-10,
    )
    .unwrap();
    let prior = Gaussian::new(
        SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]),
        SMatrix::identity() * 1e-6,
    )
    .unwrap();
    let fit = em_fit(
        &model,
        &prior,
        &SMatrix::<f64, 1, 1>::new(25.0),
        0.0,
        &inputs,
        &log,
        &EmSettings::default(),
    )
    .unwrap();
    match &fit.outcome {
        Outcome::Diverged {
            reason, t, message, ..
        } => {
            assert_eq!(*reason, Reason::SingularModel, "{message}");
            assert!(t.is_some_and(|t| t > 1.0 && t < 6.0), "{message}");
        }
        other => panic!("expected a singular-model divergence, got {other:?}"),
    }
    assert!(fit.params[0].is_finite() && fit.q.iter().all(|v| v.is_finite()));
}

/// The collapse report: R starts 100× too high, so its estimate falls by two orders of
/// magnitude; with the collapse threshold at 0.05 of the start that fall is reported as a
/// collapse naming the sensor and the iteration, and the estimates kept are those of the
/// iteration before (checked against the history of an unchecked run).
#[test]
fn a_collapsing_noise_estimate_is_reported_with_the_sensor_and_iteration() {
    let (inputs, log) = data(300, 8);
    let prior = Gaussian::new(SVector::from([0.0, 0.0]), SMatrix::identity()).unwrap();
    let run = |collapse_ratio: f64| {
        em_fit(
            &model(1e-2, 100.0 * R_TRUE),
            &prior,
            &SMatrix::zeros(),
            0.0,
            &inputs,
            &log,
            &EmSettings {
                max_iterations: 60,
                collapse_ratio,
                ..EmSettings::default()
            },
        )
        .unwrap()
    };
    let free = run(0.0);
    let r_start = 100.0 * R_TRUE;
    let first_below = free
        .history
        .iter()
        .position(|h| h.r[0][(0, 0)] < 0.05 * r_start)
        .expect("R falls below 5 % of its start");
    let checked = run(0.05);
    match &checked.outcome {
        Outcome::Diverged {
            reason,
            message,
            step,
            ..
        } => {
            assert_eq!(*reason, Reason::CollapsedNoise, "{message}");
            assert!(message.contains("`gps`"), "{message}");
            assert_eq!(*step, Some(first_below + 1), "{message}");
        }
        other => panic!("expected a reported collapse, got {other:?}"),
    }
    // the result keeps the last estimate before the collapse
    assert_eq!(checked.history.len(), first_below);
    if first_below > 0 {
        assert_eq!(checked.r[0].1, free.history[first_below - 1].r[0]);
    }
    // and invalid thresholds are rejected before anything runs
    let bad = EmSettings {
        collapse_ratio: 1.5,
        ..EmSettings::default()
    };
    assert!(
        em_fit(
            &model(1e-2, 1.0),
            &prior,
            &SMatrix::zeros(),
            0.0,
            &inputs,
            &log,
            &bad
        )
        .is_err()
    );
}

/// Van der Pol with an unknown damping μ: x'' = μ(1 − x²)x' − x.
struct VanDerPol;
impl steer_framework::Plant<2, 0, 1> for VanDerPol {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("x", "1"), Signal::new("dx", "1/s")]
    }
    fn inputs(&self) -> [Signal; 0] {
        []
    }
    fn parameters(&self) -> [Signal; 1] {
        [Signal::new("mu", "1/s")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        _u: &SVector<D, 0>,
        p: &SVector<D, 1>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([
            x[1],
            p[0] * (D::one() - x[0] * x[0]) * x[1] - x[0],
        ]))
    }
}

struct FirstState;
impl Measurement<2, 0, 1, 1> for FirstState {
    fn outputs(&self) -> [Signal; 1] {
        [Signal::new("x", "1")]
    }
    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        _u: &SVector<D, 0>,
        _p: &SVector<D, 1>,
        _t: f64,
    ) -> Result<SVector<D, 1>, ModelError> {
        Ok(SVector::from([x[0]]))
    }
}

/// A nonlinear fit whose likelihood falls (the linearized E-step has no ascent guarantee)
/// stops instead of running to the limit, and keeps the estimates of the best likelihood:
/// Van der Pol, μ = 1.5 from a guess of 1, no process noise in the truth, 300 samples of x with
/// σ = 0.1 over 30 s, RK4 at 0.1 s. Measured: the likelihood peaks at the second iteration and
/// falls from there while Q's velocity entry grows 40-fold; before, the run went to the
/// 100-iteration limit.
#[test]
fn a_van_der_pol_fit_whose_likelihood_falls_stops_with_the_best_estimates() {
    use steer_framework::{Discretized, Rk4};
    let truth = Discretized::new(VanDerPol, Rk4);
    let mut rng = StdRng::seed_from_u64(5);
    let mut inputs = InputSchedule::new();
    inputs.push(0.0, SVector::zeros()).unwrap();
    let mut log =
        MeasurementLog::new(vec![SensorChannel::new("x", &[Signal::new("x", "1")])]).unwrap();
    let mut x = SVector::from([2.0, 0.0]);
    for k in 0..300 {
        let v: f64 = StandardNormal.sample(&mut rng);
        log.push(k as f64 * 0.1, 0, vec![x[0] + 0.1 * v]).unwrap();
        x = truth
            .transition(&x, &SVector::zeros(), &SVector::from([1.5]), 0.0, 0.1)
            .unwrap();
    }
    let model = StateSpaceModel::new(
        Discretized::new(VanDerPol, Rk4),
        SVector::from([1.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 2, 2>::identity() * 1e-4),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 1>::new("x", FirstState),
        DMatrix::from_element(1, 1, 0.05),
    )
    .unwrap();
    let prior = Gaussian::new(SVector::from([2.0, 0.0]), SMatrix::identity() * 0.1).unwrap();
    let fit = em_fit(
        &model,
        &prior,
        &SMatrix::<f64, 1, 1>::new(1.0),
        0.0,
        &inputs,
        &log,
        &EmSettings {
            q_structure: Structure::Diagonal,
            ..EmSettings::default()
        },
    )
    .unwrap();
    eprintln!(
        "Van der Pol: μ̂ = {:.4}, R̂ = {:.4e}, {} iterations, {:?}",
        fit.params[0],
        fit.r[0].1[(0, 0)],
        fit.history.len(),
        fit.outcome
    );
    assert_eq!(
        fit.outcome.reason(),
        Some(Reason::NoProgress),
        "{:?}",
        fit.outcome
    );
    assert!(fit.history.len() < 20);
    // the kept estimates are those of the best likelihood, not the last iterate's
    let best = fit
        .history
        .iter()
        .map(|h| h.log_likelihood)
        .fold(f64::NEG_INFINITY, f64::max);
    let last = fit.history.last().map_or(f64::NAN, |h| h.log_likelihood);
    assert!(best > last);
    assert!((fit.params[0] - 1.5).abs() < 0.15, "μ̂ = {}", fit.params[0]);
}

#[test]
fn the_progress_hook_sees_every_iteration_as_the_history_records_it() {
    use std::sync::{Arc, Mutex};
    let (inputs, log) = data(200, 5);
    let prior = Gaussian::new(SVector::from([0.0, 0.0]), SMatrix::identity()).unwrap();
    let seen: Arc<Mutex<Vec<(usize, f64)>>> = Arc::default();
    let sink = Arc::clone(&seen);
    let settings = EmSettings {
        max_iterations: 7,
        tolerance: 1e-12,
        progress: steer_observers::EmProgress::new(move |k, it| {
            sink.lock().unwrap().push((k, it.log_likelihood));
        }),
        ..EmSettings::default()
    };
    let fit = em_fit(
        &model(1e-1, 1.0),
        &prior,
        &SMatrix::zeros(),
        0.0,
        &inputs,
        &log,
        &settings,
    )
    .unwrap();
    let seen = seen.lock().unwrap().clone();
    // the hook is called once per recorded iteration, numbered from 1, with its record
    let expected: Vec<(usize, f64)> = fit
        .history
        .iter()
        .enumerate()
        .map(|(i, h)| (i + 1, h.log_likelihood))
        .collect();
    assert_eq!(seen, expected);
    assert_eq!(seen.len(), 7);
    // the hook does not change the fit
    let quiet = em_fit(
        &model(1e-1, 1.0),
        &prior,
        &SMatrix::zeros(),
        0.0,
        &inputs,
        &log,
        &EmSettings {
            progress: steer_observers::EmProgress::default(),
            ..settings.clone()
        },
    )
    .unwrap();
    assert_eq!(quiet.q, fit.q);
}
