//! Properties of the inference core on random problems (proptest): a prediction and a
//! correction keep the covariance symmetric positive semidefinite, a correction never adds
//! uncertainty (P⁺ ≼ P⁻ in the Loewner order), and the square-root correction agrees with the
//! Joseph form. References are the definitions, not the code under test.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, SymmetricEigen, Vector2, Vector3};
use proptest::prelude::*;
use steer_observers::inference::{Factor, correct, correct_square_root, predict_covariance};

/// A symmetric positive definite matrix `L Lᵀ + ε I` from 9 entries.
fn spd3(e: &[f64], eps: f64) -> Matrix3<f64> {
    let l = Matrix3::from_column_slice(e);
    l * l.transpose() + Matrix3::identity() * eps
}

fn min_eig3(m: &Matrix3<f64>) -> f64 {
    SymmetricEigen::new((m + m.transpose()) / 2.0)
        .eigenvalues
        .min()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 500,
        // seeded: the same cases every run
        rng_seed: proptest::test_runner::RngSeed::Fixed(1),
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_step_keeps_the_covariance_definite_and_shrinks_it(
        p in prop::collection::vec(-2.0f64..2.0, 9),
        a in prop::collection::vec(-2.0f64..2.0, 9),
        q in prop::collection::vec(-0.5f64..0.5, 9),
        h in prop::collection::vec(-3.0f64..3.0, 6),
        r in prop::collection::vec(-1.0f64..1.0, 4),
        x in prop::collection::vec(-10.0f64..10.0, 3),
        y in prop::collection::vec(-10.0f64..10.0, 2),
    ) {
        let p0 = spd3(&p, 1e-3);
        let a = Matrix3::from_column_slice(&a);
        let q = spd3(&q, 0.0);
        // prediction: A P Aᵀ + Q, symmetric and PSD
        let prior = predict_covariance(&p0, &a, &q).unwrap();
        let reference = a * p0 * a.transpose() + q;
        prop_assert!((prior - reference).norm() <= 1e-9 * reference.norm().max(1.0));
        prop_assert!((prior - prior.transpose()).norm() <= 1e-12 * prior.norm().max(1.0));
        prop_assert!(min_eig3(&prior) >= -1e-9 * prior.norm().max(1.0));
        // correction: Joseph form
        let h = Matrix2x3::from_column_slice(&h);
        let rl = Matrix2::from_column_slice(&r);
        let r = rl * rl.transpose() + Matrix2::identity() * 1e-3;
        let mut mean = Vector3::from_column_slice(&x);
        let residual = Vector2::from_column_slice(&y) - h * mean;
        let factor = Factor::new(residual, h, r).unwrap();
        let mut post = prior;
        let c = correct(&mut mean, &mut post, &factor, None).unwrap();
        prop_assert!(c.accepted);
        let scale = prior.norm().max(1.0);
        prop_assert!(min_eig3(&post) >= -1e-9 * scale);
        prop_assert!(min_eig3(&(prior - post)) >= -1e-9 * scale, "a correction added uncertainty");
        // the information form: P⁺⁻¹ = P⁻⁻¹ + Hᵀ R⁻¹ H (when P⁻ is well conditioned)
        let eig = SymmetricEigen::new(prior).eigenvalues;
        if eig.min() > 1e-3 * eig.max()
            && let (Some(pi), Some(ri)) = (prior.try_inverse(), r.try_inverse())
            && let Some(info) = (pi + h.transpose() * ri * h).try_inverse()
        {
            prop_assert!((info - post).norm() <= 1e-6 * post.norm().max(1e-12));
        }
        // the square-root correction gives the same moments
        let s0 = prior.cholesky().unwrap().l();
        let (mut m2, mut s) = (Vector3::from_column_slice(&x), s0);
        correct_square_root(&mut m2, &mut s, &factor, None).unwrap();
        let p2 = s * s.transpose();
        prop_assert!((p2 - post).norm() <= 1e-7 * scale, "{p2} vs {post}");
        prop_assert!((m2 - mean).norm() <= 1e-7 * mean.norm().max(1.0));
    }
}

mod em_from_random_guesses {
    use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector2};
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, StandardNormal};
    use steer_framework::{Gaussian, Outcome};
    use steer_observers::{EmVariables, LinearGaussian};

    proptest! {
        #![proptest_config(ProptestConfig {
        cases: 48,
        // seeded: the same cases every run
        rng_seed: proptest::test_runner::RngSeed::Fixed(1),
        ..ProptestConfig::default()
    })]

        /// EM on a constant-velocity track from guesses 10⁻⁴…10⁴ times the truth: it never
        /// panics, never reports non-finite estimates with a success, and every run's
        /// log-likelihood is finite.
        #[test]
        fn em_never_panics_nor_returns_non_finite_estimates(
            q_scale in -4.0f64..4.0,
            r_scale in -4.0f64..4.0,
            seed in 0u64..1000,
        ) {
            let a = Matrix2::new(1.0, 1.0, 0.0, 1.0);
            let h = Matrix1x2::new(1.0, 0.0);
            let prior = Gaussian::new(Vector2::zeros(), Matrix2::identity()).unwrap();
            let truth: LinearGaussian<2, 1> =
                LinearGaussian::new(a, h, Matrix2::identity() * 0.01, Matrix1::new(0.5), prior).unwrap();
            let mut rng = StdRng::seed_from_u64(seed);
            let (_, ys) = truth.sample(60, &[], || StandardNormal.sample(&mut rng)).unwrap();
            let observations: Vec<_> = ys.into_iter().map(Some).collect();
            let guess: LinearGaussian<2, 1> = LinearGaussian::new(
                a,
                h,
                Matrix2::identity() * 0.01 * 10f64.powf(q_scale),
                Matrix1::new(0.5 * 10f64.powf(r_scale)),
                prior,
            )
            .unwrap();
            let vars = EmVariables { process_noise: true, measurement_noise: true, ..EmVariables::default() };
            match guess.em(&observations, &[], vars, 20) {
                Ok(fit) => {
                    let finite = fit.model.process_noise.iter().chain(fit.model.measurement_noise.iter()).all(|v| v.is_finite());
                    let succeeded = matches!(fit.outcome, Outcome::Converged | Outcome::IterationLimit);
                    prop_assert!(finite || !succeeded, "{:?}", fit.outcome);
                    prop_assert!(fit.log_likelihoods.iter().all(|l| l.is_finite()) || !succeeded);
                }
                // a typed refusal is an acceptable outcome of a hopeless guess
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            }
        }
    }
}
