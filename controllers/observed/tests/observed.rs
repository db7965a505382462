//! Observed control on linear-quadratic problems (the paper's §IV-A mass-spring-damper: m = 1,
//! b = 1, k = 2, Q = diag(10, 1), R = 0.1, R̃ = 0.1, Δt = 0.1), against independent references:
//! the dense least-squares MPC of the same finite horizon, and the discrete LQR (Theorem 1)
//! from a value-iterated Riccati equation.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
use steer_observed_control::{
    Algorithm, AnyTimeController, Backend, ControlProblem, HorizonSettings, Objective,
    QuadraticTracking, solve,
};

/// x⁺ = A x + B u.
#[derive(Clone, Copy)]
struct Linear {
    a: SMatrix<f64, 2, 2>,
    b: SMatrix<f64, 2, 1>,
}

impl DiscretePlant<2, 1> for Linear {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("x", "m"), Signal::new("v", "m/s")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("F", "N")]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
        _dt: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        let a = self.a.map(D::from);
        let b = self.b.map(D::from);
        Ok(a * x + b * u)
    }
}

const DT: f64 = 0.1;

/// The MSD discretized exactly under zero-order hold: exp([[A_c, B_c], [0, 0]] Δt).
fn msd() -> Linear {
    let mut m = SMatrix::<f64, 3, 3>::zeros();
    m[(0, 1)] = 1.0;
    m[(1, 0)] = -2.0;
    m[(1, 1)] = -1.0;
    m[(1, 2)] = 1.0;
    let e = (m * DT).exp();
    Linear {
        a: e.fixed_view::<2, 2>(0, 0).into_owned(),
        b: e.fixed_view::<2, 1>(0, 2).into_owned(),
    }
}

fn weight(scale: f64) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 0.1])) / scale
}

/// The LQR cost (11) with H = I and a reference x_r(k) (controls referenced to 0).
fn problem(
    scale: f64,
    reference: fn(usize) -> [f64; 2],
) -> ControlProblem<Linear, QuadraticTracking, 2, 1, 0> {
    let cost = QuadraticTracking::new(DMatrix::identity(3, 3), weight(scale), move |k, _| {
        let r = reference(k);
        DVector::from_vec(vec![r[0], r[1], 0.0])
    })
    .unwrap();
    ControlProblem::new(
        msd(),
        SVector::zeros(),
        DT,
        cost,
        SMatrix::from([[0.1 / scale]]),
    )
    .unwrap()
}

fn step_reference(k: usize) -> [f64; 2] {
    if k >= 5 { [1.0, 0.0] } else { [0.0, 0.0] }
}

fn zero_reference(_k: usize) -> [f64; 2] {
    [0.0, 0.0]
}

/// Dense least squares over u_0 … u_N of Σ_{k=0}^N ‖z_k − [x_k; u_k]‖²_W + Σ_{k=0}^N ‖u_k − u_{k−1}‖²_R̃
/// with x_0 given and x_k = A x_{k−1} + B u_{k−1}: normal equations, solved densely.
fn dense_mpc(
    sys: &Linear,
    x0: &SVector<f64, 2>,
    u_last: f64,
    n: usize,
    reference: fn(usize) -> [f64; 2],
) -> f64 {
    dense_mpc_with_terminal(sys, x0, u_last, n, reference, None)
}

/// [`dense_mpc`] whose last stage (k = N) is weighted by `terminal` instead of W.
fn dense_mpc_with_terminal(
    sys: &Linear,
    x0: &SVector<f64, 2>,
    u_last: f64,
    n: usize,
    reference: fn(usize) -> [f64; 2],
    terminal: Option<DMatrix<f64>>,
) -> f64 {
    let nu = n + 1;
    let stage = weight(1.0);
    let mut normal = DMatrix::<f64>::zeros(nu, nu);
    let mut rhs = DVector::<f64>::zeros(nu);
    // χ_k = c_k + M_k U
    let mut c = DVector::from_vec(vec![x0[0], x0[1], 0.0]);
    let mut m = DMatrix::<f64>::zeros(3, nu);
    m[(2, 0)] = 1.0;
    for k in 0..=n {
        let r = reference(k);
        let z = DVector::from_vec(vec![r[0], r[1], 0.0]);
        let w = match &terminal {
            Some(t) if k == n => t,
            _ => &stage,
        };
        normal += m.transpose() * w * &m;
        rhs += m.transpose() * w * (&z - &c);
        if k < n {
            // x_{k+1} = A x_k + B u_k; the next χ's control entry is u_{k+1}
            let (a, b) = (sys.a, sys.b);
            let x = SVector::<f64, 2>::new(c[0], c[1]);
            let xn = a * x;
            let mut mn = DMatrix::<f64>::zeros(3, nu);
            for j in 0..nu {
                let col = a * SVector::<f64, 2>::new(m[(0, j)], m[(1, j)]) + b * m[(2, j)];
                mn[(0, j)] = col[0];
                mn[(1, j)] = col[1];
            }
            mn[(2, k + 1)] = 1.0;
            c = DVector::from_vec(vec![xn[0], xn[1], 0.0]);
            m = mn;
        }
    }
    let rt = 0.1;
    for k in 0..nu {
        // (u_k − u_{k−1})² R̃
        normal[(k, k)] += rt;
        if k == 0 {
            rhs[0] += rt * u_last;
        } else {
            normal[(k - 1, k - 1)] += rt;
            normal[(k, k - 1)] -= rt;
            normal[(k - 1, k)] -= rt;
        }
    }
    normal.lu().solve(&rhs).unwrap()[0]
}

/// The discrete LQR with the rate penalty, on ξ = [x; u_prev] with input Δu (u = u_prev + Δu):
/// ξ⁺ = [[A, B], [0, 1]] ξ + [B; 1] Δu, stage cost [x; u]ᵀ W [x; u] + R̃ Δu²; Riccati by value
/// iteration to a fixed point. Returns u₀ = u_prev − K ξ.
fn lqr_control(sys: &Linear, x0: &SVector<f64, 2>, u_last: f64) -> f64 {
    let f = SMatrix::<f64, 3, 3>::new(
        sys.a[(0, 0)],
        sys.a[(0, 1)],
        sys.b[(0, 0)],
        sys.a[(1, 0)],
        sys.a[(1, 1)],
        sys.b[(1, 0)],
        0.0,
        0.0,
        1.0,
    );
    let g = SMatrix::<f64, 3, 1>::new(sys.b[(0, 0)], sys.b[(1, 0)], 1.0);
    // u = [0 0 1] ξ + Δu: stage = ξᵀ Wξ ξ + 2 ξᵀ N Δu + Δuᵀ (R + R̃) Δu
    let wxi = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::from([10.0, 1.0, 0.1]));
    let n = SMatrix::<f64, 3, 1>::new(0.0, 0.0, 0.1);
    let r = 0.1 + 0.1;
    let mut p = SMatrix::<f64, 3, 3>::zeros();
    for _ in 0..100_000 {
        let gpg = r + (g.transpose() * p * g)[0];
        let k = (g.transpose() * p * f + n.transpose()) / gpg;
        let next = wxi + f.transpose() * p * f - (f.transpose() * p * g + n) * k;
        if (next - p).norm() < 1e-14 * next.norm() {
            p = next;
            break;
        }
        p = next;
    }
    let gpg = r + (g.transpose() * p * g)[0];
    let k = (g.transpose() * p * f + n.transpose()) / gpg;
    let xi = SVector::<f64, 3>::new(x0[0], x0[1], u_last);
    u_last - (k * xi)[0]
}

fn first_control(
    p: &ControlProblem<Linear, QuadraticTracking, 2, 1, 0>,
    x0: &SVector<f64, 2>,
    u_last: f64,
    n: usize,
    algorithm: Algorithm,
    backend: Backend,
) -> f64 {
    let p = p.clone().with_solver(algorithm, backend).unwrap();
    solve(
        &p,
        x0,
        &SVector::from([u_last]),
        0.0,
        &[],
        &HorizonSettings::fixed(n),
    )
    .unwrap()
    .u[0]
}

/// The solvers the size tests run: Algorithms 3 and 1 on the EKF, Algorithm 2 on the UKF.
fn each_solver() -> [(Algorithm, Backend); 3] {
    [
        (Algorithm::Efficient, Backend::Ekf),
        (Algorithm::Naive, Backend::Ekf),
        (Algorithm::ForwardOnly, Backend::unscented()),
    ]
}

#[test]
fn first_control_equals_dense_least_squares_mpc() {
    let x0 = SVector::from([0.3, -0.2]);
    for n in [1, 5, 20, 60] {
        let reference = dense_mpc(&msd(), &x0, 0.25, n, step_reference);
        let p = problem(1.0, step_reference);
        let u = first_control(&p, &x0, 0.25, n, Algorithm::Efficient, Backend::Ekf);
        eprintln!("N = {n}: observed {u:.12}, dense {reference:.12}");
        assert!(
            (u - reference).abs() < 1e-8 * reference.abs().max(1.0),
            "N = {n}: observed {u} vs dense {reference}"
        );
    }
}

/// A terminal objective replaces the stage cost of the horizon's last step: the first control
/// equals the dense least-squares MPC with that terminal weight (W_f = 50 W), to 1e-8, and
/// differs from the one without it.
#[test]
fn terminal_objective_equals_dense_mpc_with_a_terminal_weight() {
    let x0 = SVector::from([0.3, -0.2]);
    let w_f = weight(1.0) * 50.0;
    for n in [3, 10] {
        let reference =
            dense_mpc_with_terminal(&msd(), &x0, 0.25, n, step_reference, Some(w_f.clone()));
        let end = QuadraticTracking::new(DMatrix::identity(3, 3), w_f.clone(), |k, _| {
            let r = step_reference(k);
            DVector::from_vec(vec![r[0], r[1], 0.0])
        })
        .unwrap();
        let p = problem(1.0, step_reference).with_terminal(end);
        for (alg, backend) in each_solver() {
            let u = first_control(&p, &x0, 0.25, n, alg, backend);
            assert!(
                (u - reference).abs() < 1e-8 * reference.abs().max(1.0),
                "N = {n}, {alg:?}: observed {u} vs dense {reference}"
            );
        }
        let plain = dense_mpc(&msd(), &x0, 0.25, n, step_reference);
        assert!(
            (plain - reference).abs() > 1e-3,
            "N = {n}: the terminal weight changed nothing"
        );
    }
}

#[test]
fn algorithms_and_backends_agree_on_a_linear_system() {
    let x0 = SVector::from([0.3, -0.2]);
    let p = problem(1.0, step_reference);
    for n in [3, 25] {
        let reference = first_control(&p, &x0, 0.25, n, Algorithm::Efficient, Backend::Ekf);
        for (alg, backend) in [
            (Algorithm::Naive, Backend::Ekf),
            (Algorithm::ForwardOnly, Backend::Ekf),
            (Algorithm::Naive, Backend::unscented()),
            (Algorithm::ForwardOnly, Backend::unscented()),
        ] {
            let u = first_control(&p, &x0, 0.25, n, alg, backend);
            assert!(
                (u - reference).abs() < 1e-9 * reference.abs().max(1.0),
                "N = {n}, {alg:?}/{backend:?}: {u} vs {reference}"
            );
        }
    }
}

#[test]
fn long_horizons_tend_to_the_discrete_lqr_control() {
    let x0 = SVector::from([0.3, -0.2]);
    let lqr = lqr_control(&msd(), &x0, 0.25);
    let p = problem(1.0, zero_reference);
    let mut previous = f64::INFINITY;
    for n in [2, 8, 32, 400] {
        let u = first_control(&p, &x0, 0.25, n, Algorithm::Efficient, Backend::Ekf);
        let gap = (u - lqr).abs();
        assert!(
            gap <= previous + 1e-12,
            "N = {n}: gap {gap} grew from {previous}"
        );
        previous = gap;
    }
    eprintln!("LQR {lqr:.12}, gap at N = 400: {previous:e}");
    assert!(
        previous < 1e-9 * lqr.abs().max(1.0),
        "N = 400: gap {previous} (LQR {lqr})"
    );
}

#[test]
fn scaling_every_covariance_changes_nothing() {
    let x0 = SVector::from([0.3, -0.2]);
    let base = first_control(
        &problem(1.0, step_reference),
        &x0,
        0.25,
        30,
        Algorithm::Efficient,
        Backend::Ekf,
    );
    for scale in [1e-3, 7.0, 1e4] {
        for alg in [
            Algorithm::Efficient,
            Algorithm::ForwardOnly,
            Algorithm::Naive,
        ] {
            let u = first_control(
                &problem(scale, step_reference),
                &x0,
                0.25,
                30,
                alg,
                Backend::Ekf,
            );
            assert!(
                (u - base).abs() < 1e-10 * base.abs().max(1.0),
                "scale {scale}, {alg:?}: {u} vs {base}"
            );
        }
    }
}

#[test]
fn early_termination_stops_within_tolerance_of_the_long_horizon() {
    let x0 = SVector::from([0.3, -0.2]);
    let p = problem(1.0, zero_reference);
    let long = first_control(&p, &x0, 0.0, 400, Algorithm::Efficient, Backend::Ekf);
    for alg in [Algorithm::Efficient, Algorithm::ForwardOnly] {
        let horizon = HorizonSettings {
            max_steps: 400,
            min_steps: 1,
            rho_tolerance: 1e-6,
            tau_tolerance: 1e-8,
        };
        let s = solve(
            &p.clone().with_solver(alg, Backend::Ekf).unwrap(),
            &x0,
            &SVector::zeros(),
            0.0,
            &[],
            &horizon,
        )
        .unwrap();
        assert!(
            s.outcome.is_converged() && s.steps < 200,
            "{alg:?}: {} steps",
            s.steps
        );
        assert!(s.rho.is_some_and(|r| r <= 1e-6) && s.tau.is_some_and(|t| t <= 1e-8));
        assert!(
            (s.u[0] - long).abs() < 1e-4 * long.abs(),
            "{alg:?}: {} vs {long}",
            s.u[0]
        );
    }
}

#[test]
fn any_time_control_is_the_reactive_lqr_at_n_zero_and_the_mpc_at_long_horizons() {
    let x0 = SVector::from([0.3, -0.2]);
    let p = problem(1.0, zero_reference);
    let any = AnyTimeController::new(&p, 100_000).unwrap();
    let lqr = lqr_control(&msd(), &x0, 0.25);
    let u0 = any
        .control(&p, &x0, &SVector::from([0.25]), 0.0, 0)
        .unwrap()[0];
    assert!(
        (u0 - lqr).abs() < 1e-9 * lqr.abs().max(1.0),
        "N = 0: {u0} vs LQR {lqr}"
    );
    // with a step in the reference, the anticipatory pass converges to the long-horizon MPC
    let ps = problem(1.0, step_reference);
    let anys = AnyTimeController::new(&ps, 100_000).unwrap();
    let mpc = first_control(&ps, &x0, 0.25, 400, Algorithm::Efficient, Backend::Ekf);
    let u = anys
        .control(&ps, &x0, &SVector::from([0.25]), 0.0, 400)
        .unwrap()[0];
    assert!(
        (u - mpc).abs() < 1e-8 * mpc.abs().max(1.0),
        "N = 400: {u} vs {mpc}"
    );
}

/// The LQR stage cost as a `StageCost` (‖[x; u] − z‖²_W / 2 with z = [x_r; 0], W = diag(10, 1, 0.1)).
#[derive(Clone)]
struct LqrStage(fn(usize) -> [f64; 2]);

impl steer_observed_control::StageCost<2, 1> for LqrStage {
    fn cost<D: Scalar>(
        &self,
        k: usize,
        _t: f64,
        x: &SVector<D, 2>,
        u: &SVector<D, 1>,
    ) -> Result<D, ModelError> {
        let r = (self.0)(k);
        let (e0, e1) = (x[0] - r[0], x[1] - r[1]);
        Ok((e0 * e0 * 10.0 + e1 * e1 + u[0] * u[0] * 0.1) * 0.5)
    }
}

#[test]
fn sqp_mode_on_a_quadratic_cost_equals_the_quadratic_mode() {
    use steer_observed_control::Sqp;
    let x0 = SVector::from([0.3, -0.2]);
    let quadratic = first_control(
        &problem(1.0, step_reference),
        &x0,
        0.25,
        30,
        Algorithm::Efficient,
        Backend::Ekf,
    );
    let sqp = ControlProblem::new(
        msd(),
        SVector::zeros(),
        DT,
        Sqp(LqrStage(step_reference)),
        SMatrix::from([[0.1]]),
    )
    .unwrap();
    for alg in [
        Algorithm::Efficient,
        Algorithm::ForwardOnly,
        Algorithm::Naive,
    ] {
        let u = solve(
            &sqp.clone().with_solver(alg, Backend::Ekf).unwrap(),
            &x0,
            &SVector::from([0.25]),
            0.0,
            &[],
            &HorizonSettings::fixed(30),
        )
        .unwrap()
        .u[0];
        assert!(
            (u - quadratic).abs() < 1e-9 * quadratic.abs(),
            "{alg:?}: SQP {u} vs quadratic {quadratic}"
        );
    }
}

#[test]
fn receding_horizon_with_and_without_warm_start_reaches_the_reference() {
    use steer_observed_control::{ControlBounds, ObservedController};
    for warm in [false, true] {
        let bounded = problem(1.0, |_| [1.0, 0.0])
            .with_bounds(ControlBounds::symmetric(SVector::from([3.0])))
            .unwrap();
        let mut ctl = ObservedController::new(bounded, SVector::zeros())
            .with_horizon(HorizonSettings::fixed(30))
            .unwrap()
            .with_warm_start(warm);
        let sys = msd();
        let mut x = SVector::<f64, 2>::zeros();
        for k in 0..150 {
            let up = ctl.update(&x, k as f64 * DT).unwrap();
            assert!(up.u[0].abs() <= 3.0);
            x = sys.a * x + sys.b * up.u;
        }
        // the LQR cost penalizes u itself, so the steady state sits below the reference: compare
        // with the fixed point of x = A x + B u under the same controller (no drift left)
        let up = ctl.update(&x, 15.0).unwrap();
        let next = sys.a * x + sys.b * up.u;
        assert!(
            (next - x).norm() < 1e-6,
            "warm start {warm}: not at rest, {x} → {next}"
        );
        assert!(x[0] > 0.5 && x[0] < 1.0, "warm start {warm}: x = {}", x[0]);
    }
}

/// The stage cost with `x` weighted by two rows of half its weight each: `H` is 4 × 3, so the
/// pseudo-measurements have µ = 4 ≠ η = 3 (the run-time-sized measurement path), and the cost,
/// hence the control, is the LQR cost's.
fn split_rows(scale: f64) -> QuadraticTracking {
    let selection = DMatrix::from_row_slice(
        4,
        3,
        &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    );
    let w = weight(1.0) * scale;
    let split = DMatrix::from_diagonal(&DVector::from_vec(vec![
        0.5 * w[(0, 0)],
        0.5 * w[(0, 0)],
        w[(1, 1)],
        w[(2, 2)],
    ]));
    QuadraticTracking::new(selection, split, |k, _| {
        let r = step_reference(k);
        DVector::from_vec(vec![r[0], r[0], r[1], 0.0])
    })
    .unwrap()
}

/// Pseudo-measurements of another size than the augmented state (µ = 4, η = 3) give the dense
/// MPC's first control, to 1e-8, with every algorithm.
#[test]
fn pseudo_measurements_of_another_size_equal_the_dense_mpc() {
    let x0 = SVector::from([0.3, -0.2]);
    let p = ControlProblem::new(
        msd(),
        SVector::zeros(),
        DT,
        split_rows(1.0),
        SMatrix::from([[0.1]]),
    )
    .unwrap();
    for n in [1, 5, 20] {
        let reference = dense_mpc(&msd(), &x0, 0.25, n, step_reference);
        for (alg, backend) in each_solver() {
            let u = first_control(&p, &x0, 0.25, n, alg, backend);
            assert!(
                (u - reference).abs() < 1e-8 * reference.abs().max(1.0),
                "N = {n}, {alg:?}: observed {u} vs dense {reference}"
            );
        }
    }
}

/// A terminal objective of another size than the stage's (µ = 4 at the last step, 3 before):
/// the last step's terms are at run-time size, the others at the augmented state's, and the
/// first control still equals the dense MPC with the terminal weight W_f = 50 W, to 1e-8.
#[test]
fn a_terminal_objective_of_another_size_equals_the_dense_mpc() {
    let x0 = SVector::from([0.3, -0.2]);
    for n in [3, 10] {
        let reference = dense_mpc_with_terminal(
            &msd(),
            &x0,
            0.25,
            n,
            step_reference,
            Some(weight(1.0) * 50.0),
        );
        let p = problem(1.0, step_reference).with_terminal(split_rows(50.0));
        for (alg, backend) in each_solver() {
            let u = first_control(&p, &x0, 0.25, n, alg, backend);
            assert!(
                (u - reference).abs() < 1e-8 * reference.abs().max(1.0),
                "N = {n}, {alg:?}: observed {u} vs dense {reference}"
            );
        }
    }
}

/// The MSD with `N − 2` more states that decay on their own, are neither driven nor weighted:
/// at N = 15 the augmented state has η = 16, the largest compiled size; at N = 16, η = 17, beyond
/// it, so the horizon runs at run-time size.
#[derive(Clone)]
struct Padded<const N: usize>(Linear);

impl<const N: usize> DiscretePlant<N, 1> for Padded<N> {
    fn states(&self) -> [Signal; N] {
        [Signal::new("p", "m"); N]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("F", "N")]
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, N>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
        _dt: f64,
    ) -> Result<SVector<D, N>, ModelError> {
        let a = self.0.a.map(D::from);
        let b = self.0.b.map(D::from);
        let msd = a * x.fixed_rows::<2>(0) + b * u;
        Ok(SVector::from_fn(|i, _| {
            if i < 2 { msd[i] } else { x[i] * D::from(0.5) }
        }))
    }
}

/// The first control of the padded MSD's LQR problem over `n` steps, from `(0.3, −0.2)` and
/// nonzero padding states.
fn padded_first_control<const N: usize>(n: usize, algorithm: Algorithm, backend: Backend) -> f64 {
    let eta = N + 1;
    let mut selection = DMatrix::zeros(3, eta);
    selection[(0, 0)] = 1.0;
    selection[(1, 1)] = 1.0;
    selection[(2, N)] = 1.0;
    let cost = QuadraticTracking::new(selection, weight(1.0), |k, _| {
        let r = step_reference(k);
        DVector::from_vec(vec![r[0], r[1], 0.0])
    })
    .unwrap();
    let p = ControlProblem::new(
        Padded::<N>(msd()),
        SVector::zeros(),
        DT,
        cost,
        SMatrix::from([[0.1]]),
    )
    .unwrap()
    .with_solver(algorithm, backend)
    .unwrap();
    let x0 = SVector::<f64, N>::from_fn(|i, _| match i {
        0 => 0.3,
        1 => -0.2,
        _ => 0.01 * i as f64,
    });
    solve(
        &p,
        &x0,
        &SVector::from([0.25]),
        0.0,
        &[],
        &HorizonSettings::fixed(n),
    )
    .unwrap()
    .u[0]
}

/// The largest compiled augmented size (η = 16) and one beyond it (η = 17) give the dense MPC's
/// first control of the MSD alone, to 1e-8: the padding states change nothing.
#[test]
fn augmented_states_at_and_beyond_the_compiled_sizes_equal_the_dense_mpc() {
    for n in [1, 5, 20] {
        let reference = dense_mpc(&msd(), &SVector::from([0.3, -0.2]), 0.25, n, step_reference);
        for (alg, backend) in each_solver() {
            for (eta, u) in [
                (16, padded_first_control::<15>(n, alg, backend)),
                (17, padded_first_control::<16>(n, alg, backend)),
            ] {
                assert!(
                    (u - reference).abs() < 1e-8 * reference.abs().max(1.0),
                    "η = {eta}, N = {n}, {alg:?}: observed {u} vs dense {reference}"
                );
            }
        }
    }
}

/// An objective that counts its pseudo-measurements.
#[derive(Clone)]
struct Counting<O> {
    inner: O,
    calls: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl<O: Objective<2, 1>> Objective<2, 1> for Counting<O> {
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, 2>,
        u: &SVector<f64, 1>,
    ) -> Result<steer_observed_control::PseudoMeasurement, ModelError> {
        self.calls
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.inner.measure(k, t, x, u)
    }
}

/// Each horizon step asks its objective once, whatever the sizes of its pseudo-measurements: a
/// horizon of N steps whose last step measures another µ than the others makes N + 1 calls.
#[test]
fn each_step_measures_once_when_the_sizes_change() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let calls = Arc::new(AtomicUsize::new(0));
    let stage = QuadraticTracking::new(DMatrix::identity(3, 3), weight(1.0), |k, _| {
        let r = step_reference(k);
        DVector::from_vec(vec![r[0], r[1], 0.0])
    })
    .unwrap();
    let counted = |inner| Counting {
        inner,
        calls: Arc::clone(&calls),
    };
    let p = ControlProblem::new(
        msd(),
        SVector::zeros(),
        DT,
        counted(stage),
        SMatrix::from([[0.1]]),
    )
    .unwrap()
    .with_terminal(counted(split_rows(50.0)));
    for (alg, backend) in each_solver() {
        calls.store(0, Ordering::Relaxed);
        let p = p.clone().with_solver(alg, backend).unwrap();
        solve(
            &p,
            &SVector::from([0.3, -0.2]),
            &SVector::from([0.25]),
            0.0,
            &[],
            &HorizonSettings::fixed(10),
        )
        .unwrap();
        assert_eq!(calls.load(Ordering::Relaxed), 11, "{alg:?}");
    }
}
