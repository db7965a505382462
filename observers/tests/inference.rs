//! The inference core against independent computations (information-form posteriors, analytic
//! moments of the unscented transform), and its robustness suite: over 10⁴ random cases with
//! ill-conditioned noise the square-root form stays positive semidefinite by construction and
//! the Joseph form never lets a covariance leave the cone unreported.
#![expect(
    clippy::unwrap_used,
    reason = "test helpers outside #[test] functions unwrap freely"
)]

use nalgebra::{DMatrix, DVector, Matrix2, Vector1, Vector2};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use steer_observers::inference::{
    DEFINITENESS_TOLERANCE, Factor, InferenceError, SigmaPoints, SigmaRule, check_definiteness,
    correct, correct_square_root, predict_covariance, predict_covariance_and_cross,
    predict_square_root, psd_square_root,
};

fn normal_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.sample::<f64, _>(StandardNormal))
}

fn orthogonal(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    normal_matrix(rng, n, n).qr().q()
}

/// `U diag(s) Uᵀ` with eigenvalues log-uniform in `[lo, hi]`.
fn spd(rng: &mut StdRng, n: usize, lo: f64, hi: f64) -> DMatrix<f64> {
    let u = orthogonal(rng, n);
    let s = DVector::from_fn(n, |_, _| {
        let e = rng.random_range(lo.log10()..=hi.log10());
        10f64.powf(e)
    });
    let m = &u * DMatrix::from_diagonal(&s) * u.transpose();
    (&m + m.transpose()) * 0.5
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

/// Joseph and square-root corrections equal the information-form posterior
/// `P⁺ = (P⁻¹ + HᵀR⁻¹H)⁻¹`, `x⁺ = P⁺(P⁻¹x + HᵀR⁻¹y)` (a different formula), over random
/// well-conditioned problems of sizes 1 … 6. Tolerance 1e-10 relative to the largest entry.
#[test]
fn corrections_equal_the_information_form_posterior() {
    let mut rng = StdRng::seed_from_u64(1);
    for case in 0..200 {
        let (n, m) = (1 + case % 6, 1 + (case / 6) % 4);
        let p = spd(&mut rng, n, 0.1, 10.0);
        let r = spd(&mut rng, m, 0.1, 10.0);
        let h = normal_matrix(&mut rng, m, n);
        let x = normal_matrix(&mut rng, n, 1).column(0).into_owned();
        let y = normal_matrix(&mut rng, m, 1).column(0).into_owned();
        let (p_inv, r_inv) = (
            p.clone().try_inverse().unwrap(),
            r.clone().try_inverse().unwrap(),
        );
        let post = (&p_inv + h.transpose() * &r_inv * &h)
            .try_inverse()
            .unwrap();
        let mean = &post * (&p_inv * &x + h.transpose() * &r_inv * &y);
        let factor = Factor::new(&y - &h * &x, h.clone(), r.clone()).unwrap();
        let (mut xj, mut pj) = (x.clone(), p.clone());
        correct(&mut xj, &mut pj, &factor, None).unwrap();
        let (mut xs, mut s) = (x.clone(), psd_square_root(&p, "P").unwrap());
        correct_square_root(&mut xs, &mut s, &factor, None).unwrap();
        let scale = post.amax().max(mean.amax()).max(1.0);
        assert!((&xj - &mean).amax() < 1e-10 * scale, "case {case}");
        assert!((&pj - &post).amax() < 1e-10 * scale, "case {case}");
        assert!((&xs - &mean).amax() < 1e-10 * scale, "case {case}");
        assert!(
            (&s * s.transpose() - &post).amax() < 1e-10 * scale,
            "case {case}"
        );
    }
}

/// The square-root prediction's factor reproduces `A P Aᵀ + Q`, and is lower triangular; both
/// covariance predictions give `A P Aᵀ + Q`, and the one with the cross-covariance `P Aᵀ`.
#[test]
fn square_root_prediction_reproduces_the_covariance() {
    let mut rng = StdRng::seed_from_u64(2);
    for n in 1..=7 {
        let p = spd(&mut rng, n, 1e-3, 1e3);
        let q = spd(&mut rng, n, 1e-6, 1.0);
        let a = normal_matrix(&mut rng, n, n);
        let (sp, sq) = (
            psd_square_root(&p, "P").unwrap(),
            psd_square_root(&q, "Q").unwrap(),
        );
        let l = predict_square_root(&sp, &a, &sq).unwrap();
        let want = &a * &p * a.transpose() + &q;
        assert!(
            (&l * l.transpose() - &want).amax() < 1e-12 * want.amax(),
            "n = {n}"
        );
        for j in 1..n {
            for i in 0..j {
                assert!(
                    l[(i, j)].abs() < f64::MIN_POSITIVE,
                    "n = {n}: not lower triangular"
                );
            }
        }
        let joseph = predict_covariance(&p, &a, &q).unwrap();
        assert!((joseph - &want).amax() < 1e-12 * p.amax());
        // with the cross-covariance: the same prediction, and C = P Aᵀ
        let with_cross = predict_covariance_and_cross(&p, &a, &q).unwrap();
        assert!(
            (with_cross.cov - &want).amax() < 1e-12 * want.amax(),
            "n = {n}"
        );
        let pat = &p * a.transpose();
        assert!(
            (with_cross.cross - &pat).amax() < 1e-14 * pat.amax().max(1.0),
            "n = {n}"
        );
    }
}

/// The unscented transform of a scalar Gaussian N(m, σ²) through y = x²: with α = 1, β = 0,
/// κ = 2 (n + κ = 3) the mean m² + σ², the variance 4m²σ² + 2σ⁴ and the cross-covariance 2mσ²
/// are exact (analytic Gaussian moments); the cubature rule gets the mean and cross-covariance
/// exact.
#[test]
fn unscented_transform_of_a_square_has_the_analytic_moments() {
    let (m, var) = (1.5_f64, 0.4_f64);
    let mean = Vector1::new(m);
    let cov = nalgebra::Matrix1::new(var);
    for (rule, variance_exact) in [
        (SigmaRule::unscented(1.0, 0.0, 2.0).unwrap(), true),
        (SigmaRule::Cubature, false),
    ] {
        let sp = SigmaPoints::new(&mean, &cov, rule).unwrap();
        let images: Vec<Vector1<f64>> = sp
            .points
            .iter()
            .map(|x| Vector1::new(x[0] * x[0]))
            .collect();
        let t = sp.transform(&images).unwrap();
        assert!((t.mean[0] - (m * m + var)).abs() < 1e-14, "{rule:?}");
        assert!((t.cross[(0, 0)] - 2.0 * m * var).abs() < 1e-14, "{rule:?}");
        if variance_exact {
            let exact = 4.0 * m * m * var + 2.0 * var * var;
            assert!(
                (t.cov[(0, 0)] - exact).abs() < 1e-13,
                "{} vs {exact}",
                t.cov[(0, 0)]
            );
        }
    }
    // a linear map is exact for every rule: y = A x
    let a = Matrix2::new(1.0, 2.0, -0.5, 3.0);
    let (mean, cov) = (Vector2::new(0.3, -1.0), Matrix2::new(2.0, 0.3, 0.3, 0.5));
    for rule in [
        SigmaRule::default(),
        SigmaRule::Cubature,
        SigmaRule::unscented(0.1, 2.0, 0.0).unwrap(),
    ] {
        let sp = SigmaPoints::new(&mean, &cov, rule).unwrap();
        let images: Vec<Vector2<f64>> = sp.points.iter().map(|x| a * x).collect();
        let t = sp.transform(&images).unwrap();
        assert!((t.mean - a * mean).amax() < 1e-13, "{rule:?}");
        assert!((t.cov - a * cov * a.transpose()).amax() < 1e-11, "{rule:?}");
        assert!((t.cross - cov * a.transpose()).amax() < 1e-12, "{rule:?}");
    }
}

/// Sigma points drawn again into used storage (what the UKF does at every prediction) are the
/// fresh ones to the bit, across rules with different point counts and states of other sizes.
#[test]
fn redrawn_sigma_points_are_the_fresh_ones_to_the_bit() {
    let mut rng = StdRng::seed_from_u64(11);
    let rules = [
        SigmaRule::default(),
        SigmaRule::Cubature,
        SigmaRule::unscented(0.1, 2.0, 1.0).unwrap(),
    ];
    let (mut kept, mut images) = (None::<SigmaPoints<nalgebra::Dyn>>, Vec::new());
    for case in 0..60 {
        let n = 1 + case % 7;
        let rule = rules[case % rules.len()];
        let mean = DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal));
        let cov = spd(&mut rng, n, 1e-6, 1e2);
        let fresh = SigmaPoints::new(&mean, &cov, rule).unwrap();
        let points = kept.get_or_insert_with(|| fresh.clone());
        points.redraw_from_covariance(&mean, &cov, rule).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(points.points.len(), fresh.points.len(), "case {case}");
        for (a, b) in points.points.iter().zip(&fresh.points) {
            assert_eq!(bits(a.as_slice()), bits(b.as_slice()), "case {case}");
        }
        assert_eq!(bits(&points.mean_weights), bits(&fresh.mean_weights));
        assert_eq!(bits(&points.cov_weights), bits(&fresh.cov_weights));
        assert_eq!(bits(points.mean.as_slice()), bits(fresh.mean.as_slice()));
        // the images into a used list are the fresh list
        let f = |x: &DVector<f64>| Ok::<_, ()>(x.map(f64::sin));
        points.images_into(&mut images, f).unwrap();
        assert_eq!(images, fresh.images(f).unwrap(), "case {case}");
    }
    // a rule that fails (n + λ = α²(n + κ) ≤ 0) leaves the points as they were
    let points = kept.unwrap();
    let mut after = points.clone();
    let bad = SigmaRule::unscented(1.0, 2.0, -10.0).unwrap();
    let (mean, cov) = (
        points.mean.clone(),
        DMatrix::identity(points.mean.len(), points.mean.len()),
    );
    assert!(after.redraw_from_covariance(&mean, &cov, bad).is_err());
    assert_eq!(
        (after.points, after.mean_weights),
        (points.points, points.mean_weights)
    );
}

#[test]
fn definiteness_check_accepts_singular_and_rejects_indefinite_covariances() {
    let singular = DMatrix::from_row_slice(2, 2, &[4.0, 2.0, 2.0, 1.0]);
    assert!(check_definiteness(&singular, "P").is_ok());
    let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1e-6]);
    match check_definiteness(&indefinite, "P") {
        Err(InferenceError::LostDefiniteness { min_eigenvalue, .. }) => {
            assert!((min_eigenvalue + 1e-6).abs() < 1e-15);
        }
        other => panic!("{other:?}"),
    }
    // within the tolerance is round-off, not a loss
    let rounding = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.5 * DEFINITENESS_TOLERANCE]);
    assert!(check_definiteness(&rounding, "P").is_ok());
    let nan = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
    assert!(matches!(
        check_definiteness(&nan, "P"),
        Err(InferenceError::NonFinite { .. })
    ));
}

/// The check's verdict against the eigenvalue definition (nalgebra's symmetric
/// eigen-decomposition, which the check itself uses only for its error), on 2 × 10⁴ seeded
/// random symmetric matrices of 1 to 10 states at scales from 10⁻⁸ to 10⁸: the smallest
/// eigenvalue is placed at 0, +½, −½, −2 and −1000 tolerances of the largest eigenvalue, or left
/// positive, and one matrix in seven gets an off-diagonal pair larger than the diagonal (where
/// `max|Pᵢᵢ| < max|P|`, so the check's first factorization is shifted less than the full test).
/// Accepted exactly when `λ_min ≥ −tol·max|P|`.
#[test]
fn definiteness_check_agrees_with_the_eigenvalue_definition() {
    let mut rng = StdRng::seed_from_u64(77);
    let (mut accepted, mut rejected) = (0, 0);
    for case in 0..20_000 {
        let n = 1 + case % 10;
        let scale = 10f64.powf(rng.random_range(-8.0..=8.0));
        let u = orthogonal(&mut rng, n);
        let mut eigenvalues = DVector::from_fn(n, |_, _| 10f64.powf(rng.random_range(-3.0..=0.0)));
        // where the smallest eigenvalue goes, relative to the tolerance on max|P| ≈ max λ
        let placement = [0.0, 0.5, -0.5, -2.0, -1e3, 1.0][case % 6];
        let max = eigenvalues.amax();
        eigenvalues[0] = placement * DEFINITENESS_TOLERANCE * max;
        let mut m = &u * DMatrix::from_diagonal(&eigenvalues) * u.transpose() * scale;
        if case % 7 == 0 && n > 1 {
            // a large off-diagonal pair: indefinite, and max|P| above the diagonal's largest
            m[(n - 1, 0)] = 3.0 * m.amax();
            m[(0, n - 1)] = m[(n - 1, 0)];
        }
        let m = (&m + m.transpose()) * 0.5;
        let threshold = -DEFINITENESS_TOLERANCE * m.amax();
        let lambda = min_eigenvalue(&m);
        // rounding of the reference itself decides nothing: skip matrices within 1 % of the
        // threshold
        if (lambda - threshold).abs() < 0.01 * threshold.abs() {
            continue;
        }
        let expected = lambda >= threshold;
        let verdict = check_definiteness(&m, "P");
        assert_eq!(
            verdict.is_ok(),
            expected,
            "case {case}: n {n}, λ_min {lambda:e}, threshold {threshold:e}, {verdict:?}"
        );
        if expected {
            accepted += 1;
        } else {
            assert!(matches!(
                verdict,
                Err(InferenceError::LostDefiniteness { .. })
            ));
            rejected += 1;
        }
    }
    eprintln!("definiteness check: {accepted} accepted, {rejected} rejected");
    assert!(
        accepted > 8_000 && rejected > 5_000,
        "{accepted} / {rejected}"
    );
}

/// Counts over the robustness suite.
#[derive(Debug, Default)]
struct Suite {
    operations: usize,
    joseph_errors: usize,
    joseph_undetected: usize,
    root_violations: usize,
    root_errors: usize,
    worst_joseph: f64,
}

/// One random case: a state of 2 … 6, a measurement of 1 … 4, `R` with eigenvalues down to
/// 1e-12 of its largest, `Q` up to 1e6 (per second, times a random Δt, or per step), random
/// Jacobians (the linearizations of any model), ten predict/correct cycles.
fn run_case(rng: &mut StdRng, suite: &mut Suite) {
    let n = rng.random_range(2..=6);
    let m = rng.random_range(1..=4);
    let r_scale = 10f64.powf(rng.random_range(-6.0..=2.0));
    let r = spd(rng, m, 1e-12, 1.0) * r_scale;
    let q_top = 10f64.powf(rng.random_range(-8.0..=6.0));
    let q = spd(rng, n, q_top * 1e-10, q_top);
    let per_second = rng.random_bool(0.5);
    let mut p = spd(rng, n, 1e-6, 1e3);
    let mut x = normal_matrix(rng, n, 1).column(0).into_owned();
    let mut s = psd_square_root(&p, "P").unwrap();
    let mut xs = x.clone();
    let sq = psd_square_root(&q, "Q").unwrap();
    let mut joseph_alive = true;
    for _ in 0..10 {
        let a = normal_matrix(rng, n, n) * 0.5 + DMatrix::identity(n, n);
        let dt = if per_second {
            10f64.powf(rng.random_range(-3.0..=0.0))
        } else {
            1.0
        };
        let h = normal_matrix(rng, m, n) * 10f64.powf(rng.random_range(-2.0..=2.0));
        let y = normal_matrix(rng, m, 1).column(0).into_owned();
        // square root
        suite.operations += 2;
        match predict_square_root(&s, &a, &(&sq * dt.sqrt())) {
            Ok(next) => {
                s = next;
                xs = &a * &xs;
            }
            Err(_) => suite.root_errors += 1,
        }
        let factor = Factor::new(&y - &h * &xs, h.clone(), r.clone()).unwrap();
        if correct_square_root(&mut xs, &mut s, &factor, None).is_err() {
            suite.root_errors += 1;
        }
        let pr = &s * s.transpose();
        if min_eigenvalue(&pr) < -DEFINITENESS_TOLERANCE * pr.amax() {
            suite.root_violations += 1;
        }
        // Joseph
        if !joseph_alive {
            continue;
        }
        match predict_covariance(&p, &a, &(&q * dt)) {
            Ok(next) => {
                p = next;
                x = &a * &x;
            }
            Err(_) => {
                suite.joseph_errors += 1;
                joseph_alive = false;
                continue;
            }
        }
        let factor = Factor::new(&y - &h * &x, h.clone(), r.clone()).unwrap();
        match correct(&mut x, &mut p, &factor, None) {
            Ok(_) => {
                let worst = min_eigenvalue(&p) / p.amax();
                suite.worst_joseph = suite.worst_joseph.min(worst);
                if worst < -DEFINITENESS_TOLERANCE {
                    suite.joseph_undetected += 1;
                }
            }
            Err(_) => {
                suite.joseph_errors += 1;
                joseph_alive = false;
            }
        }
    }
}

/// 10⁴ random cases (2 × 10⁵ operations of each form). The square-root form never loses
/// semidefiniteness and never fails; the Joseph form either keeps every covariance within
/// −1e-9·max|P| of the cone or returns a typed error (it never carries on with a broken one).
/// Measured: see the printed counts (docs/decisions/0010).
#[test]
fn robustness_suite_square_root_never_breaks_and_joseph_never_hides_a_break() {
    let mut rng = StdRng::seed_from_u64(2026);
    let mut suite = Suite::default();
    for _ in 0..10_000 {
        run_case(&mut rng, &mut suite);
    }
    eprintln!("robustness suite: {suite:?}");
    assert_eq!(suite.root_violations, 0, "{suite:?}");
    assert_eq!(suite.root_errors, 0, "{suite:?}");
    assert_eq!(suite.joseph_undetected, 0, "{suite:?}");
}
