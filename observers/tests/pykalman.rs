//! The linear-Gaussian front end against pykalman 0.11.2, an independent implementation
//! (installed from PyPI by `.ci/peers`; a missing peer fails this test, it is never skipped):
//! the filter, the smoother, the log-likelihood and EM with pykalman's `em_vars` give the same
//! numbers on a seeded problem with missing observations.
#![expect(
    clippy::unwrap_used,
    reason = "a test: a failing peer must stop it loudly"
)]

use std::process::Command;

use nalgebra::{Matrix2, Matrix2x1, SMatrix, SVector, Vector2};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use serde_json::{Value, json};
use steer_framework::Gaussian;
use steer_observers::{EmVariables, LinearGaussian};

use steer_test_support::peer_python;

fn matrix<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Value {
    json!(
        (0..R)
            .map(|i| (0..C).map(|j| m[(i, j)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

fn read_matrix<const R: usize, const C: usize>(v: &Value) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|i, j| v[i][j].as_f64().unwrap())
}

fn read_vector<const R: usize>(v: &Value) -> SVector<f64, R> {
    SVector::from_fn(|i, _| v[i].as_f64().unwrap())
}

/// Relative difference, scaled by the larger magnitude (≥ 1e-300).
fn close<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    (a - b).amax() / a.amax().max(b.amax()).max(1e-300)
}

#[test]
fn filter_smoother_likelihood_and_em_match_pykalman() {
    // a 2-state constant-velocity model with position measurements, T = 200, 10 % missing
    let a = Matrix2::new(1.0, 1.0, 0.0, 1.0);
    let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
    let truth: LinearGaussian<2, 1> = LinearGaussian::new(
        a,
        h,
        Matrix2::new(0.02, 0.005, 0.005, 0.01),
        SMatrix::<f64, 1, 1>::new(0.3),
        Gaussian::new(Vector2::new(0.5, 0.1), Matrix2::identity() * 0.5).unwrap(),
    )
    .unwrap();
    let mut rng = StdRng::seed_from_u64(42);
    let (_, ys) = truth
        .sample(200, &[], || rng.sample::<f64, _>(StandardNormal))
        .unwrap();
    let observations: Vec<Option<SVector<f64, 1>>> = ys
        .iter()
        .enumerate()
        .map(|(k, y)| (k % 10 != 7).then_some(*y))
        .collect();
    // the model EM starts from: Q and R off by 5×
    let start: LinearGaussian<2, 1> = LinearGaussian::new(
        a,
        h,
        Matrix2::identity() * 0.1,
        SMatrix::<f64, 1, 1>::new(1.5),
        Gaussian::new(Vector2::zeros(), Matrix2::identity()).unwrap(),
    )
    .unwrap();
    let n_iter = 10;
    let input = json!({
        "ny": 1,
        "A": matrix(&start.transition),
        "H": matrix(&start.observation),
        "Q": matrix(&start.process_noise),
        "R": matrix(&start.measurement_noise),
        "m0": start.initial.mean.iter().collect::<Vec<_>>(),
        "P0": matrix(&start.initial.cov),
        "observations": observations.iter().map(|y| y.map(|y| vec![y[0]])).collect::<Vec<_>>(),
        "n_iter": n_iter,
        "em_vars": [
            ["transition_covariance", "observation_covariance"],
            ["transition_covariance", "observation_covariance", "initial_state_mean", "initial_state_covariance"],
        ],
    });
    let dir = std::env::temp_dir().join(format!("steer_pykalman_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (src, dst) = (dir.join("in.json"), dir.join("out.json"));
    std::fs::write(&src, input.to_string()).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/peers/pykalman_run.py");
    let run = Command::new(peer_python())
        .args([script, src.to_str().unwrap(), dst.to_str().unwrap()])
        .output()
        .expect("running the pykalman peer");
    assert!(
        run.status.success(),
        "pykalman failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let peer: Value = serde_json::from_str(&std::fs::read_to_string(&dst).unwrap()).unwrap();

    // filter and smoother, every step (tolerance 1e-10 relative: two implementations of the
    // same recursions in double precision, 200 steps)
    let pass = start.filter(&observations, &[]).unwrap();
    let smoothed = start.smooth(&observations, &[]).unwrap();
    for k in 0..observations.len() {
        let fm: SVector<f64, 2> = read_vector(&peer["filtered_means"][k]);
        let fc: Matrix2<f64> = read_matrix(&peer["filtered_covs"][k]);
        let sm: SVector<f64, 2> = read_vector(&peer["smoothed_means"][k]);
        let sc: Matrix2<f64> = read_matrix(&peer["smoothed_covs"][k]);
        assert!(
            close(&pass.steps[k].filtered_mean, &fm) < 1e-10,
            "filtered mean at {k}"
        );
        assert!(
            close(&pass.steps[k].filtered_cov, &fc) < 1e-10,
            "filtered cov at {k}"
        );
        assert!(
            close(&smoothed.means[k], &sm) < 1e-10,
            "smoothed mean at {k}"
        );
        assert!(close(&smoothed.covs[k], &sc) < 1e-10, "smoothed cov at {k}");
    }
    let ll = peer["loglikelihood"].as_f64().unwrap();
    assert!(
        (pass.log_likelihood - ll).abs() < 1e-10 * ll.abs(),
        "{} vs pykalman {ll}",
        pass.log_likelihood
    );

    // EM: Q and R only (x₀, P₀ fixed), then pykalman's default set (Q, R, m₀, P₀)
    let variants = [
        EmVariables {
            process_noise: true,
            measurement_noise: true,
            parameters: false,
            initial_mean: false,
            initial_covariance: false,
        },
        EmVariables {
            process_noise: true,
            measurement_noise: true,
            parameters: false,
            initial_mean: true,
            initial_covariance: true,
        },
    ];
    for (i, vars) in variants.into_iter().enumerate() {
        let fit = start.em(&observations, &[], vars, n_iter).unwrap();
        let want = &peer["em"][i];
        assert_eq!(fit.log_likelihoods.len(), n_iter, "{vars:?}");
        let q: Matrix2<f64> = read_matrix(&want["Q"]);
        let r: SMatrix<f64, 1, 1> = read_matrix(&want["R"]);
        let m0: SVector<f64, 2> = read_vector(&want["m0"]);
        let p0: Matrix2<f64> = read_matrix(&want["P0"]);
        assert!(
            close(&fit.model.process_noise, &q) < 1e-12,
            "{vars:?}: Q {} vs {q}",
            fit.model.process_noise
        );
        assert!(
            close(&fit.model.measurement_noise, &r) < 1e-12,
            "{vars:?}: R {} vs {r}",
            fit.model.measurement_noise
        );
        assert!(
            close(&fit.model.initial.mean, &m0) < 1e-12,
            "{vars:?}: m0 {} vs {m0}",
            fit.model.initial.mean
        );
        assert!(
            close(&fit.model.initial.cov, &p0) < 1e-12,
            "{vars:?}: P0 {} vs {p0}",
            fit.model.initial.cov
        );
        eprintln!(
            "pykalman EM {vars:?}: relative gaps Q {:.1e}, R {:.1e}, m0 {:.1e}, P0 {:.1e}",
            close(&fit.model.process_noise, &q),
            close(&fit.model.measurement_noise, &r),
            close(&fit.model.initial.mean, &m0),
            close(&fit.model.initial.cov, &p0)
        );
        let ll_fit = fit.model.log_likelihood(&observations, &[]).unwrap();
        let ll_peer = want["loglikelihood"].as_f64().unwrap();
        assert!(
            (ll_fit - ll_peer).abs() < 1e-12 * ll_peer.abs(),
            "{vars:?}: {ll_fit} vs {ll_peer}"
        );
        // the likelihood of EM's iterates never falls (linear-Gaussian EM)
        for w in fit.log_likelihoods.windows(2) {
            assert!(w[1] >= w[0] - 1e-9 * w[0].abs(), "{vars:?}: {w:?}");
        }
    }
    // a control input enters as B u (pykalman has none: checked against the plain recursion)
    let with_u: LinearGaussian<2, 1, 1> = LinearGaussian::new(
        a,
        h,
        start.process_noise,
        start.measurement_noise,
        start.initial,
    )
    .unwrap()
    .with_control(Matrix2x1::new(0.5, 1.0));
    let us: Vec<SVector<f64, 1>> = (0..observations.len())
        .map(|k| SVector::from([(k as f64 * 0.1).sin()]))
        .collect();
    let pass_u = with_u.filter(&observations, &us).unwrap();
    let (mut x, mut p) = (start.initial.mean, start.initial.cov);
    for (k, y) in observations.iter().enumerate() {
        if k > 0 {
            x = a * x + Matrix2x1::new(0.5, 1.0) * us[k - 1];
            p = a * p * a.transpose() + start.process_noise;
        }
        if let Some(y) = y {
            let s = (h * p * h.transpose())[(0, 0)] + start.measurement_noise[(0, 0)];
            let gain = p * h.transpose() / s;
            x += gain * (y - h * x);
            p -= gain * h * p;
        }
        assert!(
            close(&pass_u.steps[k].filtered_mean, &x) < 1e-10,
            "with input, step {k}"
        );
    }
}
