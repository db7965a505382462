//! docs/design/catheter-rod.md, reference case 11: a disturbance observer on the quasi-static catheter. The truth has a
//! constant field bias d_B = (0, 1, 0) mT; the camera sees the tip with σ = 0.2 mm. An EKF with a
//! random-walk d_B (the catheter as a framework `Measurement`, Jacobians by the implicit-function
//! theorem) estimates the bias, and a controller that uses the estimate brings the tracking
//! error down to the noise level, while the same controller without it keeps the ~1 mm error the
//! bias causes.

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use steer::framework::Gaussian;
use steer::observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
use steer::plants::catheter::{CatheterParams, CatheterTip, Disturbance};

const SIGMA: f64 = 0.2e-3;

/// A quasi-static controller: minimum-norm Newton on `p_tip(L, B + d̂) = target` over all four
/// controls (at a fixed L the tip only moves on a surface, so B alone is rank-deficient).
fn controls_for(
    model: &CatheterTip,
    target: &Vector3<f64>,
    d_hat: &Vector3<f64>,
    u: &mut SVector<f64, 4>,
) {
    for _ in 0..8 {
        let lin = model.linearize_at(d_hat, u, 0.0).unwrap();
        let (y, ju) = (lin.y, lin.wrt_controls);
        let gram: Matrix3<f64> = ju * ju.transpose();
        let step = ju.transpose() * gram.lu().solve(&(target - y)).unwrap();
        *u += step;
        if step.norm() < 1e-12 {
            break;
        }
    }
}

#[test]
fn field_bias_observer_converges_and_closes_the_tracking_gap() {
    let params = CatheterParams::default_catheter();
    let truth = CatheterTip::new(params, Disturbance::FieldBias);
    let d_true = Vector3::new(0.0, 1e-3, 0.0);
    // (the walk's states are named for an offset; here they carry the field bias, T)
    let walk = steer::apps::catheter::catheter_disturbance_walk();
    // σ_d = 1e-5 T/√s: slow against the 30 Hz camera (a design starting point is ≈ 1 mT/√s for a
    // drifting field; a constant bias wants less)
    let model = StateSpaceModel::new(
        walk,
        SVector::<f64, 0>::zeros(),
        ProcessNoise::PerSecond(SMatrix::identity() * 1e-10),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 3>::new("camera", CatheterTip::new(params, Disturbance::FieldBias)),
        DMatrix::identity(3, 3) * (SIGMA * SIGMA),
    )
    .unwrap();
    let prior = Gaussian::new(Vector3::zeros(), Matrix3::identity() * 4e-6).unwrap();
    let mut ekf = Ekf::new(&model, prior, 0.0, EkfSettings::default()).unwrap();
    let mut rng = StdRng::seed_from_u64(14);
    let target = Vector3::new(46.8e-3, 12.0e-3, 8.0e-3);
    let mut u = SVector::from([0.05, 0.0, 0.01, 0.01]);
    let (mut open_err, mut closed_err) = (Vec::new(), Vec::new());
    let dt = 1.0 / 30.0;
    for k in 0..300 {
        let d_hat = ekf.belief().mean;
        controls_for(&truth, &target, &d_hat, &mut u);
        let tip = truth.solve_at(&d_true, &u, 0.0).unwrap().tip_position;
        if k >= 150 {
            closed_err.push((tip - target).norm());
        }
        let noise = Vector3::from_fn(|_, _| {
            let z: f64 = StandardNormal.sample(&mut rng);
            SIGMA * z
        });
        ekf.predict(&u, dt).unwrap();
        let y = tip + noise;
        ekf.correct(0, y.as_slice(), &u).unwrap();
    }
    // the estimate: within 3σ of its own covariance, per axis
    let b = ekf.belief();
    for i in 0..3 {
        let sd = b.cov[(i, i)].sqrt();
        assert!(
            (b.mean[i] - d_true[i]).abs() < 3.0 * sd,
            "axis {i}: d̂ = {:e} T vs {:e} T (σ = {sd:e})",
            b.mean[i],
            d_true[i]
        );
    }
    // (the bias component along the dipole barely moves the tip, so it stays uncertain: the
    // covariance, not a fixed bound, is the yardstick)
    // the same controller without the estimate: the bias's own error (~1 mm per mT)
    let mut u_open = SVector::from([0.05, 0.0, 0.01, 0.01]);
    controls_for(&truth, &target, &Vector3::zeros(), &mut u_open);
    open_err.push((truth.solve_at(&d_true, &u_open, 0.0).unwrap().tip_position - target).norm());
    let closed = closed_err.iter().sum::<f64>() / closed_err.len() as f64;
    assert!(open_err[0] > 0.5e-3, "open-loop error {} m", open_err[0]);
    // steady closed-loop error at the noise level of one reading (σ√3 ≈ 0.35 mm) or below
    assert!(
        closed < SIGMA,
        "closed-loop mean error {closed} m vs open-loop {}",
        open_err[0]
    );
    eprintln!(
        "disturbance observer: open-loop {:.3} mm, closed-loop {:.4} mm, d̂ = {:?} mT",
        open_err[0] * 1e3,
        closed * 1e3,
        (b.mean * 1e3).as_slice()
    );
}
