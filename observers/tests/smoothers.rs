//! Estimator equivalences on a linear-Gaussian model (EKF = Kalman filter, RTS = batch least
//! squares with its posterior covariance, IEKS variants = their batch counterparts), and the
//! Gauss–Newton IEKS beating one EKS pass on a nonlinear model.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{
    DiscretePlant, Gaussian, InputSchedule, Measurement, ModelError, Scalar, Signal,
};
use steer_observers::{
    Damping, EkfSettings, GaussNewtonSettings, InitialConditionSettings, ProcessNoise, SensorModel,
    StateSpaceModel, filter, smooth, smooth_gauss_newton, smooth_initial_condition,
};

/// x⁺ = A x + B u with A = [[1, dt], [0, 1]], B = [dt²/2, dt]: a double integrator (exact ZOH).
struct DoubleIntegrator;
impl DiscretePlant<2, 1> for DoubleIntegrator {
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
        Ok(SVector::from([
            x[0] + x[1] * dt + u[0] * (0.5 * dt * dt),
            x[1] + u[0] * dt,
        ]))
    }
}

/// y = position.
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

const N: usize = 40;
const DT: f64 = 0.5;

fn q() -> SMatrix<f64, 2, 2> {
    SMatrix::<f64, 2, 2>::new(2e-3, 1e-4, 1e-4, 1e-3)
}
const R: f64 = 0.04;

struct Problem {
    model: StateSpaceModel<DoubleIntegrator, 2, 1, 0>,
    prior: Gaussian<2>,
    inputs: InputSchedule<1>,
    log: MeasurementLog,
    /// measurement at each step (None = missing)
    ys: Vec<Option<f64>>,
    us: Vec<f64>,
}

fn problem(seed: u64) -> Problem {
    let mut rng = StdRng::seed_from_u64(seed);
    let model = StateSpaceModel::new(
        DoubleIntegrator,
        SVector::zeros(),
        ProcessNoise::PerStep(q()),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 1>::new("gps", Position),
        DMatrix::from_element(1, 1, R),
    )
    .unwrap();
    let prior = Gaussian::new(
        SVector::from([0.5, -0.2]),
        SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.1, 0.5),
    )
    .unwrap();
    let chol = q().cholesky().unwrap();
    let mut inputs = InputSchedule::new();
    let mut log =
        MeasurementLog::new(vec![SensorChannel::new("gps", &[Signal::new("pos", "m")])]).unwrap();
    let (mut ys, mut us) = (Vec::new(), Vec::new());
    let mut x = SVector::from([0.0, 1.0]);
    for n in 0..N {
        let t = n as f64 * DT;
        let u = (0.3 * t).sin();
        inputs.push(t, SVector::from([u])).unwrap();
        us.push(u);
        // every 7th sample missing: the grid still steps through it
        if n % 7 == 3 {
            ys.push(None);
        } else {
            let y = x[0] + R.sqrt() * rng.sample::<f64, _>(StandardNormal);
            log.push(t, 0, vec![y]).unwrap();
            ys.push(Some(y));
        }
        let w = chol.l()
            * SVector::from([
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
            ]);
        x = DoubleIntegrator
            .transition(&x, &SVector::from([u]), &SVector::zeros(), t, DT)
            .unwrap()
            + w;
    }
    // make sure the last grid point is at (N-1)·DT even if its sample is missing
    assert!(ys[N - 1].is_some());
    Problem {
        model,
        prior,
        inputs,
        log,
        ys,
        us,
    }
}

/// Dense batch least squares (an independent computation): the information matrix and vector of
/// the Gaussian posterior over all 2N states; returns (mean, covariance).
fn batch(p: &Problem, with_prior: bool) -> (DVector<f64>, DMatrix<f64>) {
    let n = 2 * N;
    let mut h = DMatrix::<f64>::zeros(n, n);
    let mut g = DVector::<f64>::zeros(n);
    let a = DMatrix::from_row_slice(2, 2, &[1.0, DT, 0.0, 1.0]);
    let qi = DMatrix::from_column_slice(2, 2, q().try_inverse().unwrap().as_slice());
    if with_prior {
        let p0i = DMatrix::from_column_slice(2, 2, p.prior.cov.try_inverse().unwrap().as_slice());
        let m0 = DVector::from_column_slice(p.prior.mean.as_slice());
        let mut block = h.view_mut((0, 0), (2, 2));
        block += &p0i;
        let mut top = g.rows_mut(0, 2);
        top += &p0i * &m0;
    }
    for k in 0..N - 1 {
        // residual x_{k+1} − A x_k − b_k, b_k = B u_k; Jacobian [−A, I]
        let b = DVector::from_column_slice(&[0.5 * DT * DT * p.us[k], DT * p.us[k]]);
        let mut j = DMatrix::<f64>::zeros(2, n);
        j.view_mut((0, 2 * k), (2, 2)).copy_from(&(-&a));
        j.view_mut((0, 2 * k + 2), (2, 2))
            .copy_from(&DMatrix::identity(2, 2));
        h += j.transpose() * &qi * &j;
        g += j.transpose() * &qi * b;
    }
    for (k, y) in p.ys.iter().enumerate() {
        if let Some(y) = y {
            h[(2 * k, 2 * k)] += 1.0 / R;
            g[2 * k] += y / R;
        }
    }
    let chol = h.clone().cholesky().unwrap();
    (chol.solve(&g), chol.inverse())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

#[test]
fn rts_equals_batch_least_squares_means_and_covariances() {
    let p = problem(7);
    let pass = filter(
        &p.model,
        &p.prior,
        0.0,
        &p.inputs,
        &p.log,
        &EkfSettings::default(),
    )
    .unwrap();
    assert_eq!(pass.steps.len(), N);
    let s = smooth(&pass).unwrap();
    let (mean, cov) = batch(&p, true);
    for k in 0..N {
        for i in 0..2 {
            assert!(rel(s.means[k][i], mean[2 * k + i]) < 1e-9, "mean step {k}");
            for j in 0..2 {
                assert!(
                    rel(s.covs[k][(i, j)], cov[(2 * k + i, 2 * k + j)]) < 1e-9,
                    "cov step {k}"
                );
            }
        }
        if k + 1 < N {
            for i in 0..2 {
                for j in 0..2 {
                    // lag-one cross-covariance Cov(x_{k+1}, x_k)
                    let expected = cov[(2 * (k + 1) + i, 2 * k + j)];
                    assert!(
                        rel(s.cross_covs[k][(i, j)], expected) < 1e-9,
                        "cross cov step {k}"
                    );
                }
            }
        }
    }
}

#[test]
fn ekf_on_a_linear_plant_is_the_kalman_filter() {
    // The filtered estimate at each step equals the batch solution over the data up to that step
    // (its last state): checked at every 5th step by truncating the data.
    let p = problem(11);
    let pass = filter(
        &p.model,
        &p.prior,
        0.0,
        &p.inputs,
        &p.log,
        &EkfSettings::default(),
    )
    .unwrap();
    for stop in (5..N).step_by(5).chain([N - 1]) {
        if p.ys[stop].is_none() {
            continue;
        }
        let mut truncated = problem(11);
        for y in truncated.ys.iter_mut().skip(stop + 1) {
            *y = None;
        }
        // batch over steps 0..=stop only: drop the later states by solving the full problem with
        // no later data and reading state `stop` (later states do not inform it)
        let (mean, cov) = batch(&truncated, true);
        let f = &pass.steps[stop];
        assert!(rel(f.filtered_mean[0], mean[2 * stop]) < 1e-9);
        assert!(rel(f.filtered_mean[1], mean[2 * stop + 1]) < 1e-9);
        assert!(rel(f.filtered_cov[(0, 0)], cov[(2 * stop, 2 * stop)]) < 1e-9);
    }
    // the log-likelihood is the sum over accepted updates and the missing ones are skipped
    let updates: usize = pass.steps.iter().map(|s| s.updates.len()).sum();
    assert_eq!(updates, p.ys.iter().filter(|y| y.is_some()).count());
}

#[test]
fn gauss_newton_ieks_equals_rts_and_batch_on_a_linear_model() {
    let p = problem(3);
    for damping in [
        Damping::None,
        Damping::LineSearch,
        Damping::LevenbergMarquardt { initial: 1e-3 },
    ] {
        let gn = smooth_gauss_newton(
            &p.model,
            &p.prior,
            0.0,
            &p.inputs,
            &p.log,
            &EkfSettings::default(),
            &GaussNewtonSettings {
                damping,
                ..GaussNewtonSettings::default()
            },
        )
        .unwrap();
        let (mean, _) = batch(&p, true);
        for k in 0..N {
            assert!(
                rel(gn.smoothed.means[k][0], mean[2 * k]) < 1e-9,
                "{damping:?} step {k}"
            );
            assert!(
                rel(gn.smoothed.means[k][1], mean[2 * k + 1]) < 1e-9,
                "{damping:?} step {k}"
            );
        }
        assert!(
            gn.outcome.is_converged(),
            "{damping:?}: {:?} {:?}",
            gn.outcome,
            gn.costs
        );
        // the cost is already minimal after the first EKS pass
        assert!(rel(*gn.costs.last().unwrap(), gn.costs[0]) < 1e-9);
    }
}

#[test]
fn initial_condition_ieks_converges_to_the_prior_free_batch_solution() {
    // Fixed point of x₀ ← x̂(0|N): the prior term's gradient vanishes, so the trajectory minimizes
    // the data terms alone (batch least squares without the prior).
    let p = problem(5);
    let res = smooth_initial_condition(
        &p.model,
        &p.prior,
        0.0,
        &p.inputs,
        &p.log,
        &EkfSettings::default(),
        &InitialConditionSettings {
            tolerance: 1e-12,
            max_passes: 500,
        },
    )
    .unwrap();
    assert!(
        res.outcome.is_converged(),
        "moves {:?}",
        &res.moves[res.moves.len().saturating_sub(3)..]
    );
    let (mean, _) = batch(&p, false);
    for k in 0..N {
        assert!(
            rel(res.smoothed.means[k][0], mean[2 * k]) < 1e-9,
            "step {k}"
        );
        assert!(
            rel(res.smoothed.means[k][1], mean[2 * k + 1]) < 1e-9,
            "step {k}"
        );
    }
}

#[test]
fn gauss_newton_beats_one_eks_pass_on_a_nonlinear_model() {
    use steer_framework::{Discretized, Rk4};
    use steer_plants::{PositionCamera, TipNeedle};
    // tip needle bending under a constant 10 mT transverse field, camera at 1 Hz, heading prior
    // off by ~25°: the EKF linearizes about a wrong heading, Gauss–Newton re-linearizes.
    let plant = TipNeedle::default();
    let model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([455.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-10),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 3>::new("camera", PositionCamera),
        DMatrix::identity(3, 3) * 1e-8,
    )
    .unwrap();
    let mut inputs = InputSchedule::new();
    inputs
        .push(0.0, SVector::from([1e-3, 0.01, 0.0, 0.0]))
        .unwrap();
    let mut log = MeasurementLog::new(vec![SensorChannel::new(
        "camera",
        &[
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("pz", "m"),
        ],
    )])
    .unwrap();
    let mut x = SVector::<f64, 6>::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let mut rng = StdRng::seed_from_u64(1);
    for k in 0..=30 {
        let noise: [f64; 3] = std::array::from_fn(|_| 1e-4 * rng.sample::<f64, _>(StandardNormal));
        log.push(
            k as f64,
            0,
            vec![x[0] + noise[0], x[1] + noise[1], x[2] + noise[2]],
        )
        .unwrap();
        x = Discretized::new(plant, Rk4)
            .transition(
                &x,
                &inputs.at(k as f64).unwrap(),
                &SVector::from([455.0]),
                k as f64,
                1.0,
            )
            .unwrap();
    }
    let prior = Gaussian::new(
        SVector::from([0.0, 0.0, 0.0, 0.0, 0.42, 0.9]),
        SMatrix::identity() * 0.5,
    )
    .unwrap();
    let gn = smooth_gauss_newton(
        &model,
        &prior,
        0.0,
        &inputs,
        &log,
        &EkfSettings::default(),
        &GaussNewtonSettings::default(),
    )
    .unwrap();
    let (first, last) = (gn.costs[0], *gn.costs.last().unwrap());
    assert!(last < 0.5 * first, "costs {:?}", gn.costs);
    assert!(
        gn.costs.windows(2).all(|w| w[1] <= w[0] * (1.0 + 1e-12)),
        "cost rose: {:?}",
        gn.costs
    );
    let _ = rng.random_range(0.0..1.0);
}

#[test]
fn nis_gate_rejects_an_outlier_and_reports_it() {
    let mut p = problem(9);
    // corrupt one measurement by 50 σ
    let k = 10;
    let mut corrupted = MeasurementLog::new(p.log.channels().to_vec()).expect("the same sensors");
    for (j, r) in p.log.records().iter().enumerate() {
        let mut value = r.value.clone();
        if j == k {
            value[0] += 50.0 * R.sqrt();
        }
        corrupted
            .push(r.t, r.sensor, value)
            .expect("a finite record");
    }
    p.log = corrupted;
    let gated = filter(
        &p.model,
        &p.prior,
        0.0,
        &p.inputs,
        &p.log,
        &EkfSettings::default().with_nis_gate(25.0).unwrap(),
    )
    .unwrap();
    assert_eq!(gated.rejected, 1);
    let rejected: Vec<_> = gated
        .steps
        .iter()
        .flat_map(|s| &s.updates)
        .filter(|u| !u.accepted)
        .collect();
    assert_eq!(rejected.len(), 1);
    assert!(rejected[0].nis > 25.0);
    // without the gate the outlier is applied and the log-likelihood is much lower
    let plain = filter(
        &p.model,
        &p.prior,
        0.0,
        &p.inputs,
        &p.log,
        &EkfSettings::default(),
    )
    .unwrap();
    assert_eq!(plain.rejected, 0);
    assert!(plain.log_likelihood < gated.log_likelihood - 100.0);
}
