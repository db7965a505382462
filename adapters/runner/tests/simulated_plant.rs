//! The simulated device's process noise draws through a true matrix square root (its limits'
//! refuse and saturate policies are the `saturations` doc example).
#![expect(
    clippy::unwrap_used,
    reason = "helpers outside #[test]: a failed set-up fails the test"
)]

use nalgebra::{Matrix2, SMatrix, SVector};
use steer_framework::{ModelError, Plant, Scalar, Sensor, Signal};
use steer_plants::FullState;
use steer_runner::SimulatedPlant;

#[derive(Debug, Clone, Copy)]
struct Still;

impl Plant<2, 1, 0> for Still {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("a", "m"), Signal::new("b", "m")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("u", "")]
    }
    fn derivative<D: Scalar>(
        &self,
        _x: &SVector<D, 2>,
        _u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::zeros())
    }
}

fn still() -> SimulatedPlant<Still, FullState<2>, 2, 1, 0, 2> {
    SimulatedPlant::new(
        Still,
        FullState::new(Still.states()),
        SVector::zeros(),
        SVector::zeros(),
        100.0,
        5,
    )
    .unwrap()
}

/// The sample covariance of `n` increments.
fn increment_covariance(q: Matrix2<f64>, n: usize) -> Matrix2<f64> {
    let mut sim = still().with_process_noise(q).unwrap();
    let mut last = SVector::<f64, 2>::zeros();
    let mut sum = Matrix2::zeros();
    for _ in 0..n {
        let x = sim.read().unwrap().value;
        let d = x - last;
        sum += d * d.transpose();
        last = x;
    }
    sum / n as f64
}

#[test]
fn correlated_process_noise_has_the_asked_covariance() {
    // Q·Δt with a strong correlation (ρ = 0.85): 20 000 increments estimate each entry to about
    // 1 % (standard error √(2/n) of a variance), so 5 % is a loose bound
    let q = Matrix2::new(2.0, 1.2, 1.2, 1.0) * 1e-4;
    let expected = q * 0.01;
    let c = increment_covariance(q, 20_000);
    for (got, want) in c.iter().zip(expected.iter()) {
        assert!((got - want).abs() < 0.05 * want.abs(), "{c} vs {expected}");
    }
}

#[test]
fn semidefinite_noise_is_drawn_and_indefinite_noise_refused() {
    // rank one: both states move together by the same increment
    let q = Matrix2::new(1.0, 1.0, 1.0, 1.0) * 1e-4;
    let c = increment_covariance(q, 5_000);
    let corr = c[(0, 1)] / (c[(0, 0)] * c[(1, 1)]).sqrt();
    assert!((corr - 1.0).abs() < 1e-9, "{corr}");
    let indefinite: SMatrix<f64, 2, 2> = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    let err = still().with_process_noise(indefinite).unwrap_err();
    assert!(err.to_string().contains("indefinite"), "{err}");
    let asymmetric = Matrix2::new(1.0, 0.5, 0.0, 1.0);
    assert!(still().with_process_noise(asymmetric).is_err());
    assert!(
        still()
            .with_process_noise(Matrix2::new(f64::NAN, 0.0, 0.0, 1.0))
            .is_err()
    );
}
