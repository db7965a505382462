//! The quasi-static catheter against docs/design/catheter-rod.md: analytic arcs, magnetic buckling (reference
//! computed here by bisection), linear limits, regression values of the default catheter, the
//! fast and full shooting paths, and failures.

use nalgebra::{Rotation3, Vector3};
use steer_plants::catheter::{
    CatheterError, CatheterInput, CatheterParams, RodModel, SolveSettings, solve,
    solve_with_continuation,
};

fn unit() -> CatheterParams {
    CatheterParams::unit_rod()
}

fn tight() -> SolveSettings {
    SolveSettings {
        tolerance: 1e-12,
        ..SolveSettings::default()
    }
}

#[test]
fn unloaded_rod_is_straight() {
    let s = solve(
        &unit(),
        &CatheterInput::new(1.0, Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position - Vector3::z()).norm() < 1e-12);
    assert!(s.base_moment.norm() < 1e-12);
    // field parallel to the dipole: no torque
    let s = solve(
        &unit(),
        &CatheterInput::new(1.0, Vector3::z() * 2.0),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position - Vector3::z()).norm() < 1e-12);
}

#[test]
fn pure_tip_moment_gives_exact_arcs_for_both_rod_models() {
    for model in [RodModel::Kirchhoff, RodModel::Cosserat] {
        let params = CatheterParams { model, ..unit() };
        for m in [1.0, std::f64::consts::PI] {
            let input = CatheterInput {
                tip_moment: Vector3::new(0.0, m, 0.0),
                ..CatheterInput::new(1.0, Vector3::zeros())
            };
            let s = solve_with_continuation(&params, &input, 4, &tight()).unwrap();
            // circle of curvature M/EI: p = ((1 − cos M)/M, 0, sin M / M)
            let expected = Vector3::new((1.0 - m.cos()) / m, 0.0, m.sin() / m);
            assert!(
                (s.end_position - expected).norm() < 1e-8,
                "{model:?} M = {m}: {}",
                s.end_position
            );
        }
    }
}

/// θ solving θ = β sin(ψ − θ) by bisection on [lo, hi] (an independent reference).
fn arc_angle(beta: f64, psi: f64, mut lo: f64, mut hi: f64) -> f64 {
    let f = |t: f64| t - beta * (psi - t).sin();
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid
        } else {
            lo = mid
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn tip_magnet_in_a_uniform_field_bends_into_the_exact_arc() {
    for (beta, psi_deg, ramp) in [(1.0, 90.0, 1), (3.0, 170.0, 20), (0.5, 45.0, 1)] {
        let psi: f64 = f64::to_radians(psi_deg);
        let input = CatheterInput::new(1.0, Vector3::new(psi.sin(), 0.0, psi.cos()) * beta);
        let s = solve_with_continuation(&unit(), &input, ramp, &tight()).unwrap();
        let theta = arc_angle(beta, psi, 0.0, psi);
        let expected = Vector3::new((1.0 - theta.cos()) / theta, 0.0, theta.sin() / theta);
        assert!(
            (s.end_position - expected).norm() < 1e-8,
            "β = {beta}, ψ = {psi_deg}: {} vs {expected}",
            s.end_position
        );
    }
    // the spec's listed value for β = 1, ψ = 90°
    let s = solve(
        &unit(),
        &CatheterInput::new(1.0, Vector3::x()),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position - Vector3::new(0.353024104, 0.0, 0.911413312)).norm() < 1e-8);
}

#[test]
fn magnetic_buckling_branches_match_theta_equals_beta_sin_theta() {
    for beta in [1.2f64, 1.5, 2.0] {
        // continuation: tilt to 179°, then rotate the field to 180°
        let tilted = 179f64.to_radians();
        let mut sol = solve_with_continuation(
            &unit(),
            &CatheterInput::new(1.0, Vector3::new(tilted.sin(), 0.0, tilted.cos()) * beta),
            20,
            &tight(),
        )
        .unwrap();
        for k in 1..=10 {
            let psi = (179.0 + k as f64 / 10.0).to_radians();
            sol = solve(
                &unit(),
                &CatheterInput::new(1.0, Vector3::new(psi.sin(), 0.0, psi.cos()) * beta),
                Some(&sol),
                &tight(),
            )
            .unwrap();
        }
        let theta = arc_angle(
            beta,
            std::f64::consts::PI,
            1e-9,
            std::f64::consts::PI - 1e-9,
        );
        let expected = Vector3::new((1.0 - theta.cos()) / theta, 0.0, 1.0 / beta);
        assert!(
            (sol.end_position - expected).norm() < 1e-8,
            "β = {beta}: {} vs {expected}",
            sol.end_position
        );
    }
}

#[test]
fn linear_limits_match_beam_formulas() {
    let input = |f: Vector3<f64>, m: Vector3<f64>| CatheterInput {
        tip_force: f,
        tip_moment: m,
        ..CatheterInput::new(1.0, Vector3::zeros())
    };
    // tip force: δ = F L³ / 3EI
    let s = solve(
        &unit(),
        &input(Vector3::new(1e-4, 0.0, 0.0), Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position[0] / (1e-4 / 3.0) - 1.0).abs() < 1e-4);
    // tip moment: δ = M L² / 2EI
    let s = solve(
        &unit(),
        &input(Vector3::zeros(), Vector3::new(0.0, 1e-4, 0.0)),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position[0] / (1e-4 / 2.0) - 1.0).abs() < 1e-4);
    // uniform load: δ = w L⁴ / 8EI
    let loaded = CatheterParams {
        weight_per_length: Vector3::new(1e-4, 0.0, 0.0),
        ..unit()
    };
    let s = solve(
        &loaded,
        &CatheterInput::new(1.0, Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position[0] / (1e-4 / 8.0) - 1.0).abs() < 1e-4);
    // Cosserat shear: F L³/3EI + F L/GA with GA = 100
    let shear = CatheterParams {
        model: RodModel::Cosserat,
        ga: 100.0,
        ..unit()
    };
    let s = solve(
        &shear,
        &input(Vector3::new(1e-4, 0.0, 0.0), Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    assert!((s.end_position[0] / (1e-4 / 3.0 + 1e-4 / 100.0) - 1.0).abs() < 1e-4);
    // Cosserat axial: FL/EA with EA = 100, F = 1e-2
    let axial = CatheterParams {
        model: RodModel::Cosserat,
        ea: 100.0,
        ..unit()
    };
    let s = solve(
        &axial,
        &input(Vector3::new(0.0, 0.0, 1e-2), Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    assert!(((s.end_position[2] - 1.0) / (1e-2 / 100.0) - 1.0).abs() < 1e-4);
}

fn default_catheter(hanging: bool) -> CatheterParams {
    let mut p = CatheterParams::default_catheter();
    if hanging {
        p.base_rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    }
    p
}

#[test]
fn default_catheter_matches_the_regression_table() {
    // docs/design/catheter-rod.md (regression values of a separate implementation, N = 50), mm
    let cases: [(bool, f64, [f64; 3], [f64; 3]); 8] = [
        (true, 30.0, [20.0, 0.0, 0.0], [9.0190, 0.0, -28.1004]),
        (true, 50.0, [10.0, 10.0, 0.0], [11.0878, 11.0878, -46.5012]),
        (false, 30.0, [0.0, 0.0, 0.0], [29.9758, 0.0, -1.1080]),
        (false, 50.0, [0.0, 0.0, 0.0], [49.5587, 0.0, -6.1180]),
        (false, 50.0, [0.0, 20.0, 0.0], [43.7799, 20.1473, -4.7926]),
        (false, 50.0, [0.0, 0.0, 20.0], [45.5959, 0.0, 17.0936]),
        (false, 50.0, [0.0, 10.0, 10.0], [46.8471, 12.7913, 7.3423]),
        (false, 80.0, [0.0, 0.0, 20.0], [73.2921, 0.0, 24.3035]),
    ];
    for (hanging, l_mm, b_mt, p_mm) in cases {
        let input = CatheterInput::new(l_mm * 1e-3, Vector3::from(b_mt) * 1e-3);
        let s = solve_with_continuation(&default_catheter(hanging), &input, 20, &tight()).unwrap();
        let got = s.end_position * 1e3;
        // the table has 4 decimals (rounding 5e-5 mm); measured agreement ≤ 4.7e-5 mm
        assert!(
            (got - Vector3::from(p_mm)).amax() < 1e-4,
            "{hanging} L = {l_mm}, B = {b_mt:?}: {got}"
        );
    }
    // base wrench, horizontal, L = 50 mm, B = 0: n₀ = g(M_mag + λL) exactly
    let p = default_catheter(false);
    let s = solve(
        &p,
        &CatheterInput::new(0.05, Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    let n0 = p.magnet_weight + p.weight_per_length * 0.05;
    assert!((s.base_force - n0).norm() < 1e-18);
    assert!((s.base_force[2] + 7.163e-4).abs() < 1e-7); // the spec's rounded value
    assert!(
        (s.base_moment[1] - 2.368e-5).abs() < 1e-8,
        "{}",
        s.base_moment
    );
}

#[test]
fn fast_path_equals_full_wrench_shooting() {
    let p = default_catheter(false);
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let fast = solve_with_continuation(&p, &input, 10, &tight()).unwrap();
    let full = solve_with_continuation(
        &p,
        &input,
        10,
        &SolveSettings {
            full_wrench: true,
            ..tight()
        },
    )
    .unwrap();
    assert!((fast.end_position - full.end_position).norm() < 1e-10);
    assert!((fast.base_force - full.base_force).norm() < 1e-12);
}

#[test]
fn rk4_converges_at_fourth_order() {
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let reference = solve_with_continuation(
        &CatheterParams {
            steps: 400,
            ..default_catheter(false)
        },
        &input,
        10,
        &tight(),
    )
    .unwrap();
    let err = |n: usize| {
        let s = solve_with_continuation(
            &CatheterParams {
                steps: n,
                ..default_catheter(false)
            },
            &input,
            10,
            &tight(),
        )
        .unwrap();
        (s.end_position - reference.end_position).norm()
    };
    let (e10, e20) = (err(10), err(20));
    let ratio = e10 / e20;
    assert!(
        ratio > 12.0 && ratio < 20.0,
        "error ratio {ratio} ({e10:e} → {e20:e})"
    );
}

#[test]
fn invalid_inputs_are_typed_errors() {
    let p = unit();
    for l in [0.0, -1.0, f64::NAN] {
        assert!(matches!(
            solve(&p, &CatheterInput::new(l, Vector3::zeros()), None, &tight()),
            Err(CatheterError::InvalidInput(_))
        ));
    }
    assert!(matches!(
        solve(
            &p,
            &CatheterInput::new(1.0, Vector3::new(f64::INFINITY, 0.0, 0.0)),
            None,
            &tight()
        ),
        Err(CatheterError::InvalidInput(_))
    ));
    // an absurd load with 1 iteration allowed: reported, never a silently wrong pose
    let hard = CatheterInput::new(1.0, Vector3::new(0.0, 0.0, -50.0) + Vector3::x() * 10.0);
    let r = solve(
        &p,
        &hard,
        None,
        &SolveSettings {
            max_iterations: 1,
            ..tight()
        },
    );
    assert!(
        matches!(r, Err(CatheterError::NoConvergence { .. })),
        "{r:?}"
    );
    // the one outcome shape: a finite residual at the limit is the iteration limit
    assert_eq!(
        r.err().map(|e| e.outcome()),
        Some(steer_framework::Outcome::IterationLimit)
    );
}

#[test]
fn ift_jacobian_matches_the_spec_and_complete_re_solves() {
    use steer_plants::catheter::tip_jacobian;
    // test 7: unit rod, B = (1, 0, 0)
    let (p, input) = (unit(), CatheterInput::new(1.0, Vector3::x()));
    let s = solve(&p, &input, None, &tight()).unwrap();
    let j = tip_jacobian(&p, &input, &s).unwrap();
    let expected = [
        (0, Vector3::new(0.191554506, 0.0, -0.102967818)),
        (1, Vector3::new(0.0, 0.353024104, 0.0)),
        (2, Vector3::new(-0.174585327, 0.0, 0.093846240)),
        (3, Vector3::new(0.544578610, 0.0, 0.808445494)),
    ];
    for (col, e) in expected {
        assert!(
            (j.position.column(col) - e).norm() < 1e-5,
            "column {col}: {}",
            j.position.column(col)
        );
    }
    // tip angle θ = atan2(h_x, h_z): dθ/dL = dθ/dB_x = 0.441610792, dθ/dB_z = −0.402489954
    let h = s.tip_heading;
    let dtheta = |col: usize| {
        (h[2] * j.heading[(0, col)] - h[0] * j.heading[(2, col)]) / (h[0] * h[0] + h[2] * h[2])
    };
    assert!((dtheta(3) - 0.441610792).abs() < 1e-5 && (dtheta(0) - 0.441610792).abs() < 1e-5);
    assert!((dtheta(2) + 0.402489954).abs() < 1e-5);

    // test 8: default catheter, horizontal, L = 50 mm, B = (0, 10, 10) mT
    let p = default_catheter(false);
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let s = solve_with_continuation(&p, &input, 10, &tight()).unwrap();
    let j = tip_jacobian(&p, &input, &s).unwrap();
    let table = [
        [0.26077, -0.30458, -0.16799, 0.87855],
        [-0.49310, 0.96455, -0.22235, 0.43596],
        [-0.33372, -0.24577, 1.09813, 0.07530],
    ];
    for (row, values) in table.iter().enumerate() {
        for (col, v) in values.iter().enumerate() {
            assert!(
                (j.position[(row, col)] - v).abs() < 2e-4 * v.abs().max(0.1),
                "({row}, {col}): {} vs {v}",
                j.position[(row, col)]
            );
        }
    }
    // against central differences of complete re-solves (δB = 1e-6 T, δL = 1e-6 m, δF = 1e-6 N)
    for col in 0..7 {
        let h = 1e-6;
        let shift = |sign: f64| {
            let mut i = input;
            match col {
                0..=2 => i.field[col] += sign * h,
                3 => i.length += sign * h,
                _ => i.tip_force[col - 4] += sign * h,
            }
            solve(&p, &i, Some(&s), &tight()).unwrap().tip_position
        };
        let fd = (shift(1.0) - shift(-1.0)) / (2.0 * h);
        let scale = fd.norm().max(1e-3);
        assert!(
            (j.position.column(col) - fd).norm() < 1e-4 * scale,
            "column {col}: IFT {} vs FD {fd}",
            j.position.column(col)
        );
    }
}

#[test]
fn invariants_frame_mirror_and_moment_balance() {
    let p = default_catheter(false);
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let s = solve_with_continuation(&p, &input, 10, &tight()).unwrap();
    // frame invariance: rotate base, field and gravity together
    let q = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
    let rotated = CatheterParams {
        base_rotation: q * p.base_rotation,
        weight_per_length: q * p.weight_per_length,
        magnet_weight: q * p.magnet_weight,
        ..p
    };
    let rin = CatheterInput {
        field: q * input.field,
        ..input
    };
    let sr = solve_with_continuation(&rotated, &rin, 10, &tight()).unwrap();
    assert!(
        (sr.end_position - q * s.end_position).norm() < 1e-12,
        "{}",
        (sr.end_position - q * s.end_position).norm()
    );
    // mirror symmetry: field and gravity in the x–z plane keep the rod in it
    let planar = solve_with_continuation(
        &p,
        &CatheterInput::new(0.05, Vector3::new(0.005, 0.0, 0.015)),
        10,
        &tight(),
    )
    .unwrap();
    assert!(planar.shape.iter().all(|x| x[1].abs() < 1e-15));
    // global moment balance about the base: m₀ = τ_tip + (p(L) − p₀) × F_tip + ∫ (p − p₀) × λg ds
    let m_w = s.end_rotation * p.dipole;
    let tau = m_w.cross(&input.field);
    let f_tip = p.magnet_weight;
    let h = input.length / p.steps as f64;
    let mut integral = Vector3::zeros();
    for w in s.shape.windows(2) {
        integral +=
            (w[0].cross(&p.weight_per_length) + w[1].cross(&p.weight_per_length)) * (h / 2.0);
    }
    let balance = tau + s.end_position.cross(&f_tip) + integral;
    // the trapezoid rule on 50 nodes is accurate to O(h²)
    assert!(
        (s.base_moment - balance).norm() < 1e-3 * s.base_moment.norm(),
        "{} vs {}",
        s.base_moment,
        balance
    );
}

#[test]
fn stability_indicator_separates_buckled_from_straight_branches() {
    use steer_plants::catheter::is_stable;
    let p = unit();
    for (beta, straight_stable) in [(0.5, true), (0.9, true), (1.2, false), (2.0, false)] {
        let input = CatheterInput::new(1.0, Vector3::new(0.0, 0.0, -beta));
        let straight = solve(&p, &input, None, &tight()).unwrap();
        assert!(straight.end_position.x.abs() < 1e-12);
        assert_eq!(
            is_stable(&p, &input, &straight).unwrap(),
            straight_stable,
            "straight at β = {beta}"
        );
    }
    // the bent branch reached by continuation above the buckling load is stable
    let tilted = 179f64.to_radians();
    let input = CatheterInput::new(1.0, Vector3::new(tilted.sin(), 0.0, tilted.cos()) * 1.5);
    let bent = solve_with_continuation(&p, &input, 20, &tight()).unwrap();
    assert!(bent.end_position.x > 0.1 && is_stable(&p, &input, &bent).unwrap());
    // and so are ordinary magnet arcs and the default catheter
    let arc = CatheterInput::new(1.0, Vector3::x());
    assert!(is_stable(&p, &arc, &solve(&p, &arc, None, &tight()).unwrap()).unwrap());
}

/// Adaptive Simpson quadrature of a smooth integrand on [a, b] to an absolute tolerance (an
/// independent reference for the Bisshopp–Drucker elastica).
fn simpson(f: &dyn Fn(f64) -> f64, a: f64, b: f64, tol: f64) -> f64 {
    // each end is (abscissa, value); `whole` is the Simpson estimate on [a, b]
    type End = (f64, f64);
    fn step(
        f: &dyn Fn(f64) -> f64,
        (a, fa): End,
        fm: f64,
        (b, fb): End,
        whole: f64,
        tol: f64,
        depth: u32,
    ) -> f64 {
        let m = 0.5 * (a + b);
        let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
        let (flm, frm) = (f(lm), f(rm));
        let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
        let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
        let delta = left + right - whole;
        if depth == 0 || delta.abs() <= 15.0 * tol {
            left + right + delta / 15.0
        } else {
            step(f, (a, fa), flm, (m, fm), left, tol / 2.0, depth - 1)
                + step(f, (m, fm), frm, (b, fb), right, tol / 2.0, depth - 1)
        }
    }
    let (fa, fm, fb) = (f(a), f(0.5 * (a + b)), f(b));
    let whole = (b - a) / 6.0 * (fa + 4.0 * fm + fb);
    step(f, (a, fa), fm, (b, fb), whole, tol, 50)
}

/// Bisshopp–Drucker (1945; docs/design/catheter-rod.md, case 5) by quadrature: the tip slope θ₀ and (x_tip, y_tip)/L for
/// α = F L²/EI. With θ = θ₀ − t², `sin θ₀ − sin θ = 2 cos(θ₀ − t²/2) sin(t²/2)`, so both
/// integrands are smooth at t = 0.
fn bisshopp_drucker(alpha: f64) -> (f64, f64, f64) {
    let root = |t0: f64, t: f64| {
        let half = 0.5 * t * t;
        let sinc = if half == 0.0 { 1.0 } else { half.sin() / half };
        // 2t / √(2 cos(θ₀ − t²/2) sin(t²/2)) = 2 / √(cos(θ₀ − t²/2) · sinc(t²/2))
        2.0 / ((t0 - half).cos() * sinc).sqrt()
    };
    let first = |t0: f64| simpson(&|t| root(t0, t), 0.0, t0.sqrt(), 1e-13);
    let target = (2.0 * alpha).sqrt();
    let (mut lo, mut hi) = (1e-9, std::f64::consts::FRAC_PI_2 - 1e-12);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if first(mid) < target {
            lo = mid
        } else {
            hi = mid
        }
    }
    let t0 = 0.5 * (lo + hi);
    let second = simpson(&|t| root(t0, t) * (t0 - t * t).sin(), 0.0, t0.sqrt(), 1e-13);
    (t0, (2.0 * t0.sin() / alpha).sqrt(), second / target)
}

#[test]
fn bisshopp_drucker_cantilever_matches_the_elastica_quadrature() {
    // sanity of the reference itself (the quadrature's own check): linear limits for small α
    let (t0, _, y) = bisshopp_drucker(1e-3);
    assert!((t0 / 5e-4 - 1.0).abs() < 1e-5 && (y / (1e-3 / 3.0) - 1.0).abs() < 1e-5);
    for alpha in [1.0, 2.0, 5.0, 10.0] {
        let (theta0, x_tip, y_tip) = bisshopp_drucker(alpha);
        eprintln!("α = {alpha}: θ₀ = {theta0:.10}, x/L = {x_tip:.10}, y/L = {y_tip:.10}");
        assert!(y_tip < alpha / 3.0 && theta0 < std::f64::consts::FRAC_PI_2);
        let input = CatheterInput {
            tip_force: Vector3::new(alpha, 0.0, 0.0),
            ..CatheterInput::new(1.0, Vector3::zeros())
        };
        let s = solve_with_continuation(&unit(), &input, 20, &tight()).unwrap();
        let expected = Vector3::new(y_tip, 0.0, x_tip);
        assert!(
            (s.end_position - expected).norm() < 1e-6,
            "α = {alpha}: {} vs {expected}",
            s.end_position
        );
        let slope = s.tip_heading.x.atan2(s.tip_heading.z);
        assert!(
            (slope - theta0).abs() < 1e-6,
            "α = {alpha}: θ₀ {slope} vs {theta0}"
        );
    }
}

#[test]
fn rigid_tip_magnet_extends_the_arc_and_carries_its_weight() {
    // no gravity: the moment m × B is uniform, so the rod is the point-magnet arc and the magnet
    // continues along the tip tangent: p_tip = p(L) + ℓ_m (sin θ, 0, cos θ)
    let lm = 0.2;
    let p = CatheterParams {
        magnet_length: lm,
        ..unit()
    };
    let input = CatheterInput::new(1.0, Vector3::x());
    let s = solve(&p, &input, None, &tight()).unwrap();
    let theta = arc_angle(
        1.0,
        std::f64::consts::FRAC_PI_2,
        0.0,
        std::f64::consts::FRAC_PI_2,
    );
    let arc_end = Vector3::new((1.0 - theta.cos()) / theta, 0.0, theta.sin() / theta);
    let tip = arc_end + Vector3::new(theta.sin(), 0.0, theta.cos()) * lm;
    assert!((s.end_position - arc_end).norm() < 1e-8 && (s.tip_position - tip).norm() < 1e-8);
    // small magnet weight W across the rod, no field: the beam carries W and the moment W ℓ_m/2
    // at its end, so δ(L) = W L³/3EI + (W ℓ_m/2) L²/2EI, θ(L) = W L²/2EI + (W ℓ_m/2) L/EI, and the
    // magnet's far end moves δ(L) + ℓ_m θ(L) (linear beam theory, ratio 1 ± 1e-4)
    let w = 1e-4;
    let heavy = CatheterParams {
        magnet_weight: Vector3::new(w, 0.0, 0.0),
        ..p
    };
    let s = solve(
        &heavy,
        &CatheterInput::new(1.0, Vector3::zeros()),
        None,
        &tight(),
    )
    .unwrap();
    let delta = w / 3.0 + (w * lm / 2.0) / 2.0;
    let slope = w / 2.0 + w * lm / 2.0;
    assert!(
        (s.end_position.x / delta - 1.0).abs() < 1e-4,
        "{}",
        s.end_position.x
    );
    assert!((s.tip_position.x / (delta + lm * slope) - 1.0).abs() < 1e-4);
}

#[test]
fn jacobians_agree_on_both_paths_and_with_a_field_gradient() {
    use nalgebra::Matrix3;
    use steer_plants::catheter::{control_jacobian, tip_jacobian};
    let p = default_catheter(false);
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let fast = solve_with_continuation(&p, &input, 10, &tight()).unwrap();
    let full_settings = SolveSettings {
        full_wrench: true,
        ..tight()
    };
    let full = solve_with_continuation(&p, &input, 10, &full_settings).unwrap();
    assert!(!fast.full_wrench && full.full_wrench);
    let (jf, jw) = (
        tip_jacobian(&p, &input, &fast).unwrap(),
        tip_jacobian(&p, &input, &full).unwrap(),
    );
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(0.05);
    for (a, b) in jf.position.iter().zip(jw.position.iter()) {
        assert!(rel(*a, *b) < 1e-4, "fast {a} vs full {b}");
    }
    // the control Jacobian is the (L, B) columns of the full one
    let jc = control_jacobian(&p, &input, &fast).unwrap();
    for i in 0..3 {
        // the L column: one difference along λg against a combination of three (FD error)
        assert!(rel(jc.position[(i, 0)], jf.position[(i, 3)]) < 1e-6);
        for k in 0..3 {
            assert!(rel(jc.position[(i, k + 1)], jf.position[(i, k)]) < 1e-9);
            assert!(rel(jc.heading[(i, k + 1)], jf.heading[(i, k)]) < 1e-9);
        }
    }
    // a field gradient forces the full wrench; its Jacobian (and heading rows) still match
    // central differences of complete re-solves
    let grad = Matrix3::new(0.2, 0.05, 0.0, 0.05, -0.1, 0.0, 0.0, 0.0, -0.1);
    let gin = CatheterInput {
        field_gradient: grad,
        ..input
    };
    let s = solve_with_continuation(&p, &gin, 10, &tight()).unwrap();
    assert!(s.full_wrench);
    let j = tip_jacobian(&p, &gin, &s).unwrap();
    for col in 0..7 {
        let h = 1e-6;
        let shift = |sign: f64| {
            let mut i = gin;
            match col {
                0..=2 => i.field[col] += sign * h,
                3 => i.length += sign * h,
                _ => i.tip_force[col - 4] += sign * h,
            }
            let r = solve(&p, &i, Some(&s), &tight()).unwrap();
            (r.tip_position, r.tip_heading)
        };
        let ((pp, hp), (pm, hm)) = (shift(1.0), shift(-1.0));
        let (fp, fh) = ((pp - pm) / (2.0 * h), (hp - hm) / (2.0 * h));
        assert!(
            (j.position.column(col) - fp).norm() < 1e-4 * fp.norm().max(1e-3),
            "gradient, column {col}: IFT {} vs FD {fp}",
            j.position.column(col)
        );
        assert!(
            (j.heading.column(col) - fh).norm() < 1e-4 * fh.norm().max(1e-2),
            "gradient heading, column {col}: IFT {} vs FD {fh}",
            j.heading.column(col)
        );
    }
    // the gradient pulls the magnet: the tip differs from the uniform-field one
    assert!((s.tip_position - fast.tip_position).norm() > 1e-5);
}

#[test]
fn catheter_tip_measurement_jacobians_match_finite_differences() {
    use nalgebra::SVector;
    use steer_framework::{linearize_measurement, linearize_measurement_fd};
    use steer_plants::catheter::{CatheterTip, Disturbance};
    let u = SVector::from([0.05, 0.0, 0.01, 0.01]);
    for form in [
        Disturbance::TipOffset,
        Disturbance::FieldBias,
        Disturbance::TipForce,
    ] {
        let tip = CatheterTip::new(default_catheter(false), form);
        let d = match form {
            Disturbance::TipOffset => Vector3::new(1e-3, 0.0, -1e-3),
            Disturbance::FieldBias => Vector3::new(0.0, 1e-3, 0.0),
            Disturbance::TipForce => Vector3::new(0.0, 0.0, -1e-4),
        };
        let ad =
            linearize_measurement::<_, 3, 4, 0, 3>(&tip, &d, &u, &SVector::zeros(), 0.0).unwrap();
        let fd = linearize_measurement_fd::<_, 3, 4, 0, 3>(&tip, &d, &u, &SVector::zeros(), 0.0)
            .unwrap();
        assert!((ad.y - fd.y).norm() < 1e-12);
        for (a, f) in
            ad.h.iter()
                .chain(ad.hu.iter())
                .zip(fd.h.iter().chain(fd.hu.iter()))
        {
            assert!(
                (a - f).abs() < 1e-4 * f.abs().max(1e-2),
                "{form:?}: AD {a} vs FD {f}"
            );
        }
    }
}

#[test]
fn a_diverging_solve_is_an_error_not_a_hang() {
    // a field of 1e200 T overflows the integration: the solver must report it, in bounded time
    let input = CatheterInput::new(1.0, Vector3::new(1e200, 0.0, 0.0));
    let r = solve(&unit(), &input, None, &tight());
    assert!(
        matches!(r, Err(CatheterError::NoConvergence { .. })),
        "{r:?}"
    );
    assert_eq!(
        r.err().and_then(|e| e.outcome().reason()),
        Some(steer_framework::Reason::NonFinite)
    );
}

#[test]
fn conjugate_points_locate_the_critical_length_and_classify_both_arc_branches() {
    use steer_plants::catheter::stability;
    let p = unit();
    // straight rod against the field: the Jacobi field of a tip tilt vanishes where the rod beyond
    // it reaches the critical length EI/(μ|B|) = L/β, i.e. at s = L (1 − 1/β) from the base
    for beta in [1.2, 1.5, 2.0] {
        let input = CatheterInput::new(1.0, Vector3::new(0.0, 0.0, -beta));
        let s = solve(&p, &input, None, &tight()).unwrap();
        let st = stability(&p, &input, &s).unwrap();
        let expected = 1.0 - 1.0 / beta;
        let at = st.conjugate_point.unwrap_or(f64::NAN);
        assert!(
            !st.stable && (at - expected).abs() <= 0.0101,
            "β = {beta}: conjugate at {at}, expected {expected}"
        );
    }
    // docs/design/catheter-rod.md, case 3, β = 3, ψ = 170°: two arcs solve θ = β sin(ψ − θ). The one reached by
    // ramping |B| (θ = 2.1622) is stable; the one that continues the straight rod from ψ = 180°
    // (θ ≈ −0.262) is not.
    let field = |psi_deg: f64| {
        let psi = psi_deg.to_radians();
        CatheterInput::new(1.0, Vector3::new(psi.sin(), 0.0, psi.cos()) * 3.0)
    };
    let stable_arc = solve_with_continuation(&p, &field(170.0), 20, &tight()).unwrap();
    assert!(stability(&p, &field(170.0), &stable_arc).unwrap().stable);
    let mut s = solve(&p, &field(180.0), None, &tight()).unwrap();
    for k in 1..=20 {
        s = solve(&p, &field(180.0 - 0.5 * f64::from(k)), Some(&s), &tight()).unwrap();
    }
    let theta = s.tip_heading.x.atan2(s.tip_heading.z);
    let reference = arc_angle(3.0, 170f64.to_radians(), -1.0, 0.0);
    assert!(
        (theta - reference).abs() < 1e-6,
        "θ = {theta} vs {reference}"
    );
    assert!(!stability(&p, &field(170.0), &s).unwrap().stable);
    // large deflections under a dead force are stable, and so is the default catheter in 3D
    let bd = CatheterInput {
        tip_force: Vector3::new(10.0, 0.0, 0.0),
        ..CatheterInput::new(1.0, Vector3::zeros())
    };
    let s = solve_with_continuation(&p, &bd, 20, &tight()).unwrap();
    assert!(stability(&p, &bd, &s).unwrap().stable);
    let d = default_catheter(false);
    let input = CatheterInput::new(0.05, Vector3::new(0.0, 0.01, 0.01));
    let s = solve_with_continuation(&d, &input, 10, &tight()).unwrap();
    let st = stability(&d, &input, &s).unwrap();
    assert!(st.stable && st.margin > 0.0, "{st:?}");
}

/// Every input the solver cannot use is refused before any work, naming the parameter; what
/// used to solve to NaN or to "no convergence after 0 iterations" says what is wrong.
#[test]
fn invalid_catheter_inputs_are_refused_naming_the_parameter() {
    let base = CatheterParams::default_catheter();
    let field = Vector3::new(0.0, 0.02, 0.0);
    let input = CatheterInput::new(0.05, field);
    let settings = SolveSettings::default();
    let skewed = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ));
    let cases: Vec<(&str, CatheterParams, CatheterInput, SolveSettings)> = vec![
        (
            "free length",
            base,
            CatheterInput::new(1e-297, field),
            settings,
        ),
        (
            "magnet length",
            CatheterParams {
                magnet_length: -0.06,
                ..base
            },
            input,
            settings,
        ),
        (
            "magnet length",
            CatheterParams {
                magnet_length: 0.2,
                ..base
            },
            input,
            settings,
        ),
        (
            "base position",
            CatheterParams {
                base_position: Vector3::new(f64::NAN, 0.0, 0.0),
                ..base
            },
            input,
            settings,
        ),
        (
            "base rotation",
            CatheterParams {
                base_rotation: skewed,
                ..base
            },
            input,
            settings,
        ),
        (
            "tolerance",
            base,
            input,
            SolveSettings {
                tolerance: f64::NAN,
                ..settings
            },
        ),
        (
            "tolerance",
            base,
            input,
            SolveSettings {
                tolerance: f64::INFINITY,
                ..settings
            },
        ),
        (
            "dipole",
            CatheterParams {
                dipole: Vector3::new(f64::NAN, 0.0, 0.0),
                ..base
            },
            input,
            settings,
        ),
        (
            "weight per length",
            CatheterParams {
                weight_per_length: Vector3::new(0.0, 0.0, f64::NAN),
                ..base
            },
            input,
            settings,
        ),
        (
            "EI",
            CatheterParams {
                ei: f64::INFINITY,
                ..base
            },
            input,
            settings,
        ),
        ("EI", CatheterParams { ei: 1e-300, ..base }, input, settings),
        (
            "integration steps",
            CatheterParams {
                steps: 20_000_000,
                ..base
            },
            input,
            settings,
        ),
        (
            "Newton iterations",
            base,
            input,
            SolveSettings {
                max_iterations: 10_000_000,
                ..settings
            },
        ),
        (
            "field",
            base,
            CatheterInput::new(0.05, Vector3::new(f64::NAN, 0.0, 0.0)),
            settings,
        ),
    ];
    for (name, params, input, settings) in cases {
        let outcome = solve(&params, &input, None, &settings);
        assert!(
            matches!(&outcome, Err(CatheterError::InvalidInput(why)) if why.contains(name)),
            "{name}: expected an invalid input naming it, got {outcome:?}"
        );
    }
    // a million continuation steps is a bound, not a run
    let err = solve_with_continuation(&base, &input, 1_000_000, &settings).unwrap_err();
    assert!(err.to_string().contains("continuation steps"), "{err}");
}

mod parameter_box {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig {
        cases: 64,
        // seeded: the same cases every run
        rng_seed: proptest::test_runner::RngSeed::Fixed(1),
        ..ProptestConfig::default()
    })]

        /// Over the catheter's working box (free length 20–80 mm, a field up to 40 mT per axis,
        /// stiffness and dipole within a factor 2, with or without gravity) the solver converges
        /// to a finite shape or says it did not, never `Ok` with non-finite values.
        #[test]
        fn the_solver_converges_or_fails_typed(
            length in 0.02f64..0.08,
            b in prop::collection::vec(-0.04f64..0.04, 3),
            stiffness in 0.5f64..2.0,
            dipole in 0.5f64..2.0,
            gravity in any::<bool>(),
        ) {
            let mut params = CatheterParams::default_catheter();
            params.ei *= stiffness;
            params.gj *= stiffness;
            params.dipole *= dipole;
            if !gravity {
                params.weight_per_length = Vector3::zeros();
                params.magnet_weight = Vector3::zeros();
            }
            let input = CatheterInput::new(length, Vector3::from_column_slice(&b));
            match solve_with_continuation(&params, &input, 8, &SolveSettings::default()) {
                Ok(s) => {
                    prop_assert!(s.residual.is_finite() && s.residual <= 1e-8, "{}", s.residual);
                    prop_assert!(s.tip_position.iter().all(|v| v.is_finite()));
                    prop_assert!(s.shape.iter().flat_map(|p| p.iter()).all(|v| v.is_finite()));
                    // the rod is inextensible to the model's precision: the tip within L + magnet
                    prop_assert!(s.tip_position.norm() <= length + params.magnet_length + 1e-6);
                }
                Err(e) => prop_assert!(
                    matches!(e, CatheterError::NoConvergence { .. } | CatheterError::SingularJacobian { .. }),
                    "{e}"
                ),
            }
        }
    }
}

#[test]
fn a_tolerance_below_the_rounding_floor_stalls_with_what_to_change() {
    // the clinical catheter at 150 mm, 1000 steps: the scaled residual bottoms out near 1e-15
    // (rounding in the integration; it reaches 2e-15 with a 1e-14 tolerance). Asking for 1e-15
    // must end as a stall naming the floor and a tolerance that works, not wander for 50
    // iterations (it ended at a residual of 2.95 before) or report a bare "no convergence".
    let p = CatheterParams {
        steps: 1000,
        ..CatheterParams::default_catheter()
    };
    let input = CatheterInput::new(0.15, Vector3::new(0.0, 0.01, 0.01));
    let strict = SolveSettings {
        tolerance: 1e-15,
        ..SolveSettings::default()
    };
    let e = solve_with_continuation(&p, &input, 20, &strict).unwrap_err();
    let CatheterError::Stalled {
        residual,
        tolerance,
        ..
    } = e
    else {
        panic!("{e:?}")
    };
    assert!((tolerance - 1e-15).abs() < 1e-30, "{tolerance:e}");
    assert!(residual > 1e-15 && residual < 1e-13, "{residual:e}");
    assert!(e.to_string().contains("loosen the tolerance"), "{e}");
    assert_eq!(
        e.outcome().reason(),
        Some(steer_framework::Reason::NoProgress)
    );
    // the suggested tolerance solves
    let suggested = SolveSettings {
        tolerance: 10.0 * residual,
        ..SolveSettings::default()
    };
    let s = solve_with_continuation(&p, &input, 20, &suggested).unwrap();
    assert!(s.residual <= 10.0 * residual);
}
