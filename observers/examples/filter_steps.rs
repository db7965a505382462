//! Repeated predict + correct steps of one filter on the 4-state constant-velocity model in the
//! plane with a position sensor (the model of the `cv4_predict_correct` benches), for profilers
//! and instruction counters: `valgrind --tool=callgrind` or `perf record` on this binary sees
//! the step and little else. Prints a JSON line with the time per step and the final mean.
//!
//! `cargo run --profile bench -p steer-observers --example filter_steps [-- ekf|ukf|srekf [STEPS
//! [varying]]]` (default: the EKF, 10⁶ steps of 0.1 s; `varying`: steps with a jitter of 1 ms
//! that never repeats, so that no covariance update is reused).

use nalgebra::{DMatrix, SMatrix, SVector, Vector4};
use steer_framework::Gaussian;
use steer_observers::{
    Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, SquareRootEkf, StateSpaceModel, Ukf,
};
use steer_plants::{ConstantVelocityPlane, PlanePosition};

fn run<Fl: Filter<4, 0>>(
    filter: &mut Fl,
    steps: usize,
    varying: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let u = SVector::<f64, 0>::zeros();
    for k in 0..steps {
        // with `varying`, a step with jitter that never repeats (no update is reused)
        let dt = if varying {
            0.1 + 1e-3 * (k as f64).sin()
        } else {
            0.1
        };
        filter.predict(&u, dt)?;
        let t = 0.1 * (k + 1) as f64;
        filter.correct(0, &[t, 0.5 * t], &u)?;
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let which = std::env::args().nth(1).unwrap_or_else(|| "ekf".into());
    let varying = std::env::args().nth(3).is_some_and(|a| a == "varying");
    let steps: usize = std::env::args()
        .nth(2)
        .map_or(Ok(1_000_000), |s| s.parse())?;
    // the model of the `cv4_predict_correct` benches
    let model = StateSpaceModel::new(
        ConstantVelocityPlane,
        SVector::zeros(),
        ProcessNoise::PerSecond(SMatrix::<f64, 4, 4>::identity() * 0.1),
    )?
    .with_sensor(
        SensorModel::<_, 2>::new("position", PlanePosition),
        DMatrix::identity(2, 2) * 0.01,
    )?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 1.0, 0.5),
        SMatrix::<f64, 4, 4>::identity(),
    )?;
    let settings = EkfSettings::default();
    let start = std::time::Instant::now();
    let mean = match which.as_str() {
        "ekf" => {
            let mut f = Ekf::new(&model, prior, 0.0, settings)?;
            run(&mut f, steps, varying)?;
            f.belief().mean
        }
        "ukf" => {
            let mut f = Ukf::new(&model, prior, 0.0, settings)?;
            run(&mut f, steps, varying)?;
            f.belief().mean
        }
        "srekf" => {
            let mut f = SquareRootEkf::new(&model, prior, 0.0, settings)?;
            run(&mut f, steps, varying)?;
            f.belief().mean
        }
        other => return Err(format!("unknown filter `{other}` (ekf, ukf or srekf)").into()),
    };
    let per_step = start.elapsed().as_secs_f64() / steps.max(1) as f64;
    println!(
        "{{\"filter\":\"{which}\",\"steps\":{steps},\"ns_per_step\":{:.1},\"mean\":[{}]}}",
        per_step * 1e9,
        mean.iter()
            .map(|v| format!("{v:.6}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    Ok(())
}
