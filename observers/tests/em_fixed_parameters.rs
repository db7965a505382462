//! EM on a model with parameters that are not estimated, or have no prior spread: the
//! parameters stay at the model's values and EM runs on the states' noise, as the doc of
//! `EstimationProblem` says (it used to fail at iteration 0, blaming the prior covariance).
#![expect(
    clippy::unwrap_used,
    reason = "a helper outside #[test]: a failed set-up fails the test"
)]

use nalgebra::{DMatrix, SMatrix, SVector};
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
use steer_observers::{
    EmResult, EmSettings, EmVariables, EstimationProblem, ProcessNoise, SensorModel,
    StateSpaceModel, identify,
};
use steer_plants::{PositionCamera, TipNeedle};

fn problem_parts() -> (
    StateSpaceModel<Discretized<TipNeedle, Rk4>, 6, 4, 1>,
    InputSchedule<4>,
    MeasurementLog,
    Gaussian<6>,
) {
    let model = StateSpaceModel::new(
        Discretized::new(TipNeedle::default(), Rk4),
        SVector::from([455.0]),
        ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9),
    )
    .unwrap()
    .with_sensor(
        SensorModel::<_, 3>::new("camera", PositionCamera),
        DMatrix::identity(3, 3) * 1e-8,
    )
    .unwrap();
    let mut u = InputSchedule::new();
    u.push(0.0, SVector::from([1e-3, 0.0, 0.0, 0.0])).unwrap();
    let mut log = MeasurementLog::new(vec![SensorChannel::new(
        "camera",
        &[
            Signal::new("px", "m"),
            Signal::new("py", "m"),
            Signal::new("pz", "m"),
        ],
    )])
    .unwrap();
    for k in 0..=20 {
        log.push(f64::from(k), 0, vec![0.0, 0.0, 1e-3 * f64::from(k)])
            .unwrap();
    }
    let prior = Gaussian::new(
        SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        SMatrix::identity() * 1e-6,
    )
    .unwrap();
    (model, u, log, prior)
}

/// Three EM iterations of `vars` on the problem of [`problem_parts`], and its prior mean.
fn three_iterations(vars: EmVariables) -> (EmResult<6, 1>, SVector<f64, 6>) {
    let (model, u, log, prior) = problem_parts();
    let problem = EstimationProblem::new(&model, prior, 0.0, &u, &log).unwrap();
    let settings = EmSettings {
        max_iterations: 3,
        estimate: vars,
        ..EmSettings::default()
    };
    (identify(&problem, &settings).unwrap(), prior.mean)
}

#[test]
fn parameters_without_a_prior_or_not_estimated_stay_fixed() {
    for vars in [
        EmVariables::default(),
        EmVariables {
            parameters: false,
            ..EmVariables::default()
        },
    ] {
        let (fit, _) = three_iterations(vars);
        assert_eq!(fit.history.len(), 3, "{:?}: {:?}", vars, fit.outcome);
        assert_eq!(fit.params[0].to_bits(), 455f64.to_bits());
    }
}

#[test]
fn an_initial_mean_that_is_not_estimated_is_reported_as_given() {
    let (fit, prior_mean) = three_iterations(EmVariables {
        initial_mean: false,
        ..EmVariables::default()
    });
    assert_eq!(fit.history.len(), 3, "{:?}", fit.outcome);
    for i in 0..6 {
        assert_eq!(
            fit.initial_state[i].to_bits(),
            prior_mean[i].to_bits(),
            "x0[{i}]"
        );
    }
}
