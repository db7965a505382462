//! EM of `Q` and `R` on a long series: the 2-state constant-velocity model (position measured)
//! over `T` samples, 10 iterations, as `LinearGaussian::em` runs it (pykalman's `em_vars`
//! `transition_covariance` and `observation_covariance`). The E-step streams the smoother in
//! segments once a pass outgrows its memory budget (docs/design/em-memory.md); run it under
//! `/usr/bin/time -v` for the peak resident memory. Prints a JSON summary as its last line.
//!
//! `cargo run --release -p steer-observers --example em_long_series [-- T [REPEATS]]` (default
//! 10⁶ samples, one run; with REPEATS the fastest of that many runs is reported).

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use steer_framework::Gaussian;
use steer_observers::{EmVariables, LinearGaussian};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let samples: usize = std::env::args()
        .nth(1)
        .map_or(Ok(1_000_000), |s| s.parse())?;
    let a = Matrix2::new(1.0, 1.0, 0.0, 1.0);
    let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
    let prior = Gaussian::new(Vector2::zeros(), Matrix2::identity())?;
    let truth = LinearGaussian::<2, 1>::new(
        a,
        h,
        Matrix2::new(0.02, 0.005, 0.005, 0.01),
        SMatrix::<f64, 1, 1>::new(0.3),
        prior,
    )?;
    let start = LinearGaussian::<2, 1>::new(
        a,
        h,
        Matrix2::identity() * 0.1,
        SMatrix::<f64, 1, 1>::new(1.5),
        prior,
    )?;
    let mut rng = StdRng::seed_from_u64(1);
    let (_, ys) = truth.sample(samples, &[], || rng.sample::<f64, _>(StandardNormal))?;
    let ys: Vec<Option<SVector<f64, 1>>> = ys.into_iter().map(Some).collect();
    let vars = EmVariables {
        parameters: false,
        initial_mean: false,
        ..EmVariables::default()
    };
    let before = peak_resident_kib();
    let repeats: usize = std::env::args().nth(2).map_or(Ok(1), |s| s.parse())?;
    let mut seconds = f64::INFINITY;
    let mut fit = None;
    for _ in 0..repeats.max(1) {
        let clock = std::time::Instant::now();
        fit = Some(start.em(&ys, &[], vars, 10)?);
        seconds = seconds.min(clock.elapsed().as_secs_f64());
    }
    let fit = fit.ok_or("no run")?;
    let after = peak_resident_kib();
    let q = fit.model.process_noise;
    println!(
        "{{\"samples\": {samples}, \"iterations\": {}, \"em_seconds\": {seconds:.3}, \
         \"peak_resident_kib_before_em\": {before}, \"peak_resident_kib\": {after}, \
         \"q\": [{:.6}, {:.6}, {:.6}], \"r\": {:.6}, \"q_true\": [0.02, 0.005, 0.01], \"r_true\": 0.3}}",
        fit.log_likelihoods.len(),
        q[(0, 0)],
        q[(0, 1)],
        q[(1, 1)],
        fit.model.measurement_noise[(0, 0)],
    );
    Ok(())
}

/// The process's peak resident memory so far, KiB (Linux's `VmHWM`; 0 where unavailable).
fn peak_resident_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| {
            status
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}
