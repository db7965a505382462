//! Integrator tests: tableau consistency and order conditions, measured convergence order, closed
//! forms, cross-check against the `differential-equations` crate, AD through a step, errors.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

mod common;

use common::{Escape, Linear9, Oscillator, Power7, VanDerPol};
use nalgebra::SVector;
use steer_framework::integrate::tableau::{self, Tableau};
use steer_framework::{
    AdaptiveMethod, AdaptiveSettings, Discretized, Dop853, Dopri5, Euler, IntegrationError,
    Integrator, ModelError, Rk4, Substeps, check_jacobians, integrate_adaptive,
};

// ---------- tableau checks -------------------------------------------------------------------

/// A rooted tree as the list of its children (each a tree).
#[derive(Clone, Debug)]
struct Tree(Vec<Tree>);

impl Tree {
    fn order(&self) -> usize {
        1 + self.0.iter().map(Tree::order).sum::<usize>()
    }
    /// γ(t) = |t| Π γ(children)
    fn density(&self) -> f64 {
        self.order() as f64 * self.0.iter().map(Tree::density).product::<f64>()
    }
}

/// All rooted trees with up to `max` vertices (Butcher's order conditions: 1, 1, 2, 4, 9, 20, 48,
/// 115 trees of orders 1…8).
fn trees(max: usize) -> Vec<Tree> {
    // by_order[n] holds the trees of order n, built from forests (non-increasing index sequences
    // into the list of all smaller trees) of total order n − 1.
    let mut all: Vec<Tree> = Vec::new();
    let mut result = Vec::new();
    for n in 1..=max {
        let mut forests = Vec::new();
        forest(&all, n - 1, all.len(), &mut Vec::new(), &mut forests);
        let new: Vec<Tree> = forests
            .into_iter()
            .map(|idx| Tree(idx.into_iter().map(|i| all[i].clone()).collect()))
            .collect();
        result.extend(new.iter().cloned());
        all.extend(new);
    }
    result
}

fn forest(
    all: &[Tree],
    weight: usize,
    max_index: usize,
    current: &mut Vec<usize>,
    out: &mut Vec<Vec<usize>>,
) {
    if weight == 0 {
        out.push(current.clone());
        return;
    }
    for i in 0..max_index {
        let w = all[i].order();
        if w <= weight {
            current.push(i);
            forest(all, weight - w, i + 1, current, out);
            current.pop();
        }
    }
}

/// Per-stage elementary weights Φ_i(t) = Π_children Σ_j a_ij Φ_j(child).
fn stage_weights<const S: usize>(tab: &Tableau<S>, t: &Tree) -> [f64; S] {
    let mut g = [1.0; S];
    for child in &t.0 {
        let gc = stage_weights(tab, child);
        for (gi, row) in g.iter_mut().zip(tab.a.iter()) {
            *gi *= row.iter().zip(gc.iter()).map(|(a, c)| a * c).sum::<f64>();
        }
    }
    g
}

fn order_condition_residual<const S: usize>(tab: &Tableau<S>, t: &Tree) -> f64 {
    let g = stage_weights(tab, t);
    let phi: f64 = (0..S).map(|i| tab.b[i] * g[i]).sum();
    phi - 1.0 / t.density()
}

fn check_tableau<const S: usize>(name: &str, tab: &Tableau<S>) {
    for i in 0..S {
        let row: f64 = tab.a[i].iter().sum();
        assert!(
            (row - tab.c[i]).abs() < 1e-14,
            "{name}: c[{i}] = {} but row sum {row}",
            tab.c[i]
        );
        for j in i..S {
            assert!(
                tab.a[i][j].abs() < 1e-300,
                "{name}: a[{i}][{j}] is not strictly lower"
            );
        }
    }
    let all = trees(tab.order + 1);
    let counts: Vec<usize> = (1..=tab.order + 1)
        .map(|n| all.iter().filter(|t| t.order() == n).count())
        .collect();
    // Butcher's tree counts (OEIS A000081)
    assert_eq!(
        counts,
        [1, 1, 2, 4, 9, 20, 48, 115, 286][..=tab.order].to_vec()
    );
    for t in all.iter().filter(|t| t.order() <= tab.order) {
        let r = order_condition_residual(tab, t);
        assert!(
            r.abs() < 1e-13,
            "{name}: order condition of a tree of order {} off by {r:e}",
            t.order()
        );
    }
    let worst_next = all
        .iter()
        .filter(|t| t.order() == tab.order + 1)
        .map(|t| order_condition_residual(tab, t).abs())
        .fold(0.0, f64::max);
    assert!(
        worst_next > 1e-8,
        "{name}: also satisfies order {} (unexpected)",
        tab.order + 1
    );
}

#[test]
fn tableaus_are_consistent_and_have_their_stated_order() {
    check_tableau("euler", &tableau::EULER);
    check_tableau("rk4", &tableau::RK4);
    check_tableau("dopri5", &tableau::DOPRI5);
    check_tableau("dop853", &tableau::DOP853);
}

#[test]
fn embedded_error_weights_are_differences_of_consistent_solutions() {
    // b − b̂ sums to zero (both solutions are consistent), and the embedded 4th-order DOPRI5
    // solution b̂ = b − e satisfies the order-4 conditions.
    assert!(tableau::DOPRI5_ERROR.iter().sum::<f64>().abs() < 1e-15);
    let mut embedded = tableau::DOPRI5;
    for i in 0..7 {
        embedded.b[i] = tableau::DOPRI5.b[i] - tableau::DOPRI5_ERROR[i];
    }
    // the FSAL stage 7 uses the 5th-order weights as its row: a[6] = b
    for t in trees(4) {
        let r = order_condition_residual(&embedded, &t);
        assert!(
            r.abs() < 1e-13,
            "embedded dopri5 order {}: {r:e}",
            t.order()
        );
    }
    // DOP853: the 5th-order error weights sum to 0, the 3rd-order weights to 1
    assert!(tableau::DOP853_ERROR5.iter().sum::<f64>().abs() < 1e-13);
    assert!((tableau::DOP853_ERROR3.iter().sum::<f64>() - 1.0).abs() < 1e-13);
}

// ---------- convergence order ----------------------------------------------------------------

fn oscillator_error<I: Integrator>(integrator: &I, steps: usize) -> f64 {
    let t_end = 2.0;
    let dt = t_end / steps as f64;
    let mut x = SVector::from([1.0, 0.0]);
    let p = SVector::from([1.0]);
    for k in 0..steps {
        x = integrator
            .step(&Oscillator, &x, &SVector::zeros(), &p, k as f64 * dt, dt)
            .unwrap();
    }
    ((x[0] - t_end.cos()).powi(2) + (x[1] + t_end.sin()).powi(2)).sqrt()
}

fn measured_order<I: Integrator>(integrator: &I, coarse_steps: usize) -> f64 {
    let e1 = oscillator_error(integrator, coarse_steps);
    let e2 = oscillator_error(integrator, 2 * coarse_steps);
    (e1 / e2).log2()
}

#[test]
fn fixed_step_methods_converge_at_their_order() {
    // Halving dt divides the global error by 2^order (reference: the order of each tableau).
    let euler = measured_order(&Euler, 400);
    let rk4 = measured_order(&Rk4, 20);
    let dopri5 = measured_order(&Dopri5, 10);
    let dop853 = measured_order(&Dop853, 4);
    assert!((euler - 1.0).abs() < 0.05, "euler order {euler}");
    assert!((rk4 - 4.0).abs() < 0.1, "rk4 order {rk4}");
    assert!((dopri5 - 5.0).abs() < 0.25, "dopri5 order {dopri5}");
    assert!((dop853 - 8.0).abs() < 0.5, "dop853 order {dop853}");
}

#[test]
fn substeps_equal_repeated_steps() {
    let sub = Substeps::new(Rk4, 5).unwrap();
    let x0 = SVector::from([1.0, 0.0]);
    let p = SVector::from([1.3]);
    let a = sub
        .step(&Oscillator, &x0, &SVector::zeros(), &p, 0.0, 0.5)
        .unwrap();
    let mut b = x0;
    for k in 0..5 {
        b = Rk4
            .step(&Oscillator, &b, &SVector::zeros(), &p, k as f64 * 0.1, 0.1)
            .unwrap();
    }
    assert!((a - b).norm() < 1e-15);
}

#[test]
fn rk4_on_linear_system_equals_taylor_polynomial_of_the_exponential() {
    // For y' = λy one RK4 step multiplies by 1 + z + z²/2 + z³/6 + z⁴/24, z = λ dt (exact).
    let x0 = SVector::<f64, 9>::repeat(1.0);
    let dt = 0.7;
    let x1 = Rk4
        .step(&Linear9, &x0, &SVector::zeros(), &SVector::zeros(), 0.0, dt)
        .unwrap();
    for i in 0..9 {
        let z: f64 = -0.3 * (i as f64 + 1.0) * dt;
        let r = 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0;
        assert!((x1[i] - r).abs() < 1e-15, "component {i}");
    }
}

// ---------- adaptive closed forms ------------------------------------------------------------

fn tight() -> AdaptiveSettings {
    AdaptiveSettings::new(1e-10, 1e-10).unwrap()
}

#[test]
fn adaptive_oscillator_matches_cos_sin() {
    for method in [AdaptiveMethod::Dopri5, AdaptiveMethod::Dop853] {
        let (x, stats) = integrate_adaptive(
            method,
            &Oscillator,
            &SVector::from([1.0, 0.0]),
            &SVector::zeros(),
            &SVector::from([1.0]),
            0.0,
            2.0,
            &tight(),
        )
        .unwrap();
        let err = ((x[0] - 2.0f64.cos()).powi(2) + (x[1] + 2.0f64.sin()).powi(2)).sqrt();
        // reference: the differential-equations crate reached 2.5e-11 (DOP853) and 7.3e-11
        // (DOPRI5) at this tolerance when measured; allow 10x that.
        let bound = match method {
            AdaptiveMethod::Dopri5 => 7.3e-10,
            AdaptiveMethod::Dop853 => 2.5e-10,
        };
        assert!(err < bound, "{method:?}: error {err:e} with {stats:?}");
        assert!(stats.accepted > 0 && stats.evaluations > stats.accepted);
    }
}

#[test]
fn adaptive_linear_system_matches_exponentials() {
    for method in [AdaptiveMethod::Dopri5, AdaptiveMethod::Dop853] {
        let (x, _) = integrate_adaptive(
            method,
            &Linear9,
            &SVector::repeat(1.0),
            &SVector::zeros(),
            &SVector::zeros(),
            0.0,
            2.0,
            &tight(),
        )
        .unwrap();
        for i in 0..9 {
            let exact = (-0.3 * (i as f64 + 1.0) * 2.0).exp();
            assert!(
                (x[i] - exact).abs() < 1e-9,
                "{method:?} component {i}: {} vs {exact}",
                x[i]
            );
        }
    }
}

#[test]
fn adaptive_non_autonomous_power_law_is_exact_to_tolerance() {
    // y' = 7 t⁶ from 0 to 2: y = 128. Exercises the stage nodes c_i.
    let s = AdaptiveSettings::new(1e-12, 1e-12).unwrap();
    for method in [AdaptiveMethod::Dopri5, AdaptiveMethod::Dop853] {
        let (y, _) = integrate_adaptive(
            method,
            &Power7,
            &SVector::zeros(),
            &SVector::zeros(),
            &SVector::zeros(),
            0.0,
            2.0,
            &s,
        )
        .unwrap();
        assert!((y[0] - 128.0).abs() < 128.0 * 1e-10, "{method:?}: {}", y[0]);
    }
}

#[test]
fn adaptive_end_point_is_exact_whatever_the_splitting() {
    // Splitting [0, 2] at output points must not change the answer beyond the tolerance
    // (no interpolation: each piece ends exactly at its end point).
    let p = SVector::from([1.0]);
    let (direct, _) = integrate_adaptive(
        AdaptiveMethod::Dop853,
        &Oscillator,
        &SVector::from([1.0, 0.0]),
        &SVector::zeros(),
        &p,
        0.0,
        2.0,
        &tight(),
    )
    .unwrap();
    let mut x = SVector::from([1.0, 0.0]);
    for k in 0..4 {
        let (t0, t1) = (k as f64 * 0.5, (k + 1) as f64 * 0.5);
        x = integrate_adaptive(
            AdaptiveMethod::Dop853,
            &Oscillator,
            &x,
            &SVector::zeros(),
            &p,
            t0,
            t1,
            &tight(),
        )
        .unwrap()
        .0;
    }
    assert!((x - direct).norm() < 1e-9);
    assert!((x[0] - 2.0f64.cos()).abs() < 1e-9);
}

#[test]
fn adaptive_agrees_with_the_differential_equations_crate() {
    use differential_equations::prelude::*;
    struct Vdp;
    impl ODE<f64, SVector<f64, 2>> for Vdp {
        fn diff(&self, _t: f64, y: &SVector<f64, 2>, dydt: &mut SVector<f64, 2>) {
            dydt[0] = y[1];
            dydt[1] = (1.0 - y[0] * y[0]) * y[1] - y[0] + 0.3;
        }
    }
    let y0 = SVector::from([2.0, 0.0]);
    let reference = IVP::ode(&Vdp, 0.0, 5.0, y0)
        .method(ExplicitRungeKutta::dop853().rtol(1e-12).atol(1e-12))
        .solve()
        .unwrap();
    let expected = *reference.y.last().unwrap();
    for method in [AdaptiveMethod::Dopri5, AdaptiveMethod::Dop853] {
        let (ours, _) = integrate_adaptive(
            method,
            &VanDerPol,
            &y0,
            &SVector::from([0.3]),
            &SVector::zeros(),
            0.0,
            5.0,
            &AdaptiveSettings::new(1e-11, 1e-11).unwrap(),
        )
        .unwrap();
        assert!(
            (ours - expected).norm() < 1e-8,
            "{method:?}: {ours} vs {expected}"
        );
    }
}

// ---------- AD through a step ----------------------------------------------------------------

#[test]
fn ad_jacobian_of_one_step_matches_central_differences() {
    let x = SVector::from([1.2, -0.4]);
    let u = SVector::from([0.3]);
    for check in [
        check_jacobians(
            &Discretized::new(VanDerPol, Euler),
            &x,
            &u,
            &SVector::zeros(),
            0.0,
            0.1,
        ),
        check_jacobians(
            &Discretized::new(VanDerPol, Rk4),
            &x,
            &u,
            &SVector::zeros(),
            0.0,
            0.1,
        ),
        check_jacobians(
            &Discretized::new(VanDerPol, Dopri5),
            &x,
            &u,
            &SVector::zeros(),
            0.0,
            0.1,
        ),
        check_jacobians(
            &Discretized::new(VanDerPol, Dop853),
            &x,
            &u,
            &SVector::zeros(),
            0.0,
            0.1,
        ),
    ] {
        let check = check.unwrap();
        // central differences with ε^(1/3) steps are accurate to ~1e-10 here
        assert!(check.passes(1e-8), "{check:?}");
    }
}

#[test]
fn ad_jacobian_of_rk4_step_on_linear_system_is_the_exact_polynomial() {
    // A = diag(1 + z + z²/2 + z³/6 + z⁴/24): an independent closed form.
    let dt = 0.3;
    let lin = steer_framework::linearize(
        &Discretized::new(Linear9, Rk4),
        &SVector::repeat(0.5),
        &SVector::zeros(),
        &SVector::zeros(),
        0.0,
        dt,
    )
    .unwrap();
    for i in 0..9 {
        let z: f64 = -0.3 * (i as f64 + 1.0) * dt;
        let r = 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0;
        assert!((lin.a[(i, i)] - r).abs() < 1e-15);
        for j in (0..9).filter(|&j| j != i) {
            assert!(lin.a[(i, j)].abs() < 1e-300);
        }
    }
}

#[test]
fn unit_quaternion_rotation_differentiates_on_duals() {
    // d/du_z of rotate(u, e_x) at u = (0, 0, 0.5) is (−sin 0.5, cos 0.5, 0) (the rotation's derivative by hand).
    use nalgebra::{UnitQuaternion, Vector3};
    use num_dual::Dual64;
    let u = Vector3::new(
        Dual64::from_re(0.0),
        Dual64::from_re(0.0),
        Dual64::new(0.5, 1.0),
    );
    let x = Vector3::new(
        Dual64::from_re(1.0),
        Dual64::from_re(0.0),
        Dual64::from_re(0.0),
    );
    let r = UnitQuaternion::from_scaled_axis(u) * x;
    assert!((r[0].eps + 0.5f64.sin()).abs() < 1e-12);
    assert!((r[1].eps - 0.5f64.cos()).abs() < 1e-12);
    assert!(r[2].eps.abs() < 1e-12);
}

// ---------- errors ---------------------------------------------------------------------------

#[test]
fn invalid_steps_are_typed_errors() {
    let x = SVector::from([1.0, 0.0]);
    for dt in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let err = Rk4
            .step(
                &Oscillator,
                &x,
                &SVector::zeros(),
                &SVector::from([1.0]),
                0.0,
                dt,
            )
            .unwrap_err();
        assert!(matches!(err, ModelError::InvalidStep { .. }), "{err}");
    }
    assert!(Substeps::new(Rk4, 0).is_err());
}

#[test]
fn non_finite_results_name_the_state() {
    let err = Rk4
        .step(
            &Escape,
            &SVector::from([1e200]),
            &SVector::zeros(),
            &SVector::zeros(),
            0.0,
            1.0,
        )
        .unwrap_err();
    assert!(
        matches!(err, ModelError::NonFinite { name: "y", .. }),
        "{err}"
    );
    let err = integrate_adaptive(
        AdaptiveMethod::Dopri5,
        &Oscillator,
        &SVector::from([f64::NAN, 0.0]),
        &SVector::zeros(),
        &SVector::from([1.0]),
        0.0,
        1.0,
        &AdaptiveSettings::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("`y`"), "{err}");
}

#[test]
fn adaptive_reports_blow_up_and_budget() {
    // y' = y², y(0) = 1 escapes at t = 1: the integrator must stop with an error before it.
    let err = integrate_adaptive(
        AdaptiveMethod::Dop853,
        &Escape,
        &SVector::from([1.0]),
        &SVector::zeros(),
        &SVector::zeros(),
        0.0,
        2.0,
        &AdaptiveSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, IntegrationError::StepSizeTooSmall { t, .. } | IntegrationError::TooManySteps { t, .. } if t < 1.0 + 1e-6),
        "{err}"
    );
    let few = AdaptiveSettings::default().with_max_steps(3).unwrap();
    let err = integrate_adaptive(
        AdaptiveMethod::Dopri5,
        &Oscillator,
        &SVector::from([1.0, 0.0]),
        &SVector::zeros(),
        &SVector::from([1.0]),
        0.0,
        100.0,
        &few,
    )
    .unwrap_err();
    assert!(
        matches!(err, IntegrationError::TooManySteps { steps: 3, .. }),
        "{err}"
    );
    let backwards = integrate_adaptive(
        AdaptiveMethod::Dopri5,
        &Oscillator,
        &SVector::from([1.0, 0.0]),
        &SVector::zeros(),
        &SVector::from([1.0]),
        1.0,
        0.0,
        &AdaptiveSettings::default(),
    );
    assert!(matches!(
        backwards,
        Err(IntegrationError::InvalidSetting { .. })
    ));
    assert!(AdaptiveSettings::new(f64::NAN, 1e-9).is_err());
    assert!(AdaptiveSettings::new(1e-9, -1.0).is_err());
}

/// y_i' = −λ_i y_i + u_(i mod 2), N states and 2 inputs: N + 2 Jacobian columns. At N = 14 one
/// 16-wide pass; at N = 20 (22 columns) a 16-wide pass and a 6-wide one; at N = 30 (32 columns)
/// two 16-wide passes.
struct Decay<const N: usize>;
impl<const N: usize> steer_framework::Plant<N, 2> for Decay<N> {
    fn states(&self) -> [steer_framework::Signal; N] {
        [steer_framework::Signal::new("y", ""); N]
    }
    fn inputs(&self) -> [steer_framework::Signal; 2] {
        [steer_framework::Signal::new("u", ""); 2]
    }
    fn derivative<D: steer_framework::Scalar>(
        &self,
        x: &SVector<D, N>,
        u: &SVector<D, 2>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, N>, ModelError> {
        Ok(SVector::from_fn(|i, _| {
            x[i] * (-0.1 * (i as f64 + 1.0)) + u[i % 2]
        }))
    }
}

/// `linearize` of [`Decay`] under Euler against its closed form: `A = diag(1 − λ_i dt)`,
/// `B[i][i mod 2] = dt`.
fn check_decay<const N: usize>() {
    let dt = 0.05;
    let lin = steer_framework::linearize(
        &Discretized::new(Decay::<N>, Euler),
        &SVector::repeat(1.0),
        &SVector::from([0.5, -0.5]),
        &SVector::zeros(),
        0.0,
        dt,
    )
    .unwrap();
    for i in 0..N {
        let lambda = 0.1 * (i as f64 + 1.0);
        assert!(
            (lin.a[(i, i)] - (1.0 - lambda * dt)).abs() < 1e-15,
            "N = {N}: A[{i}][{i}]"
        );
        assert!(
            (lin.next[i] - (1.0 + dt * (-lambda + if i % 2 == 0 { 0.5 } else { -0.5 }))).abs()
                < 1e-15
        );
        for j in 0..2 {
            let expected = if i % 2 == j { dt } else { 0.0 };
            assert!(
                (lin.b[(i, j)] - expected).abs() < 1e-15,
                "N = {N}: B[{i}][{j}]"
            );
        }
    }
    assert!(
        (lin.a - nalgebra::SMatrix::<f64, N, N>::from_diagonal(&lin.a.diagonal())).amax() < 1e-300,
        "N = {N}: A is not diagonal"
    );
}

#[test]
fn multi_pass_linearization_matches_the_exact_polynomial() {
    check_decay::<14>();
    check_decay::<20>();
    check_decay::<30>();
}
