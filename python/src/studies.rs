//! The studies of the `needle` and `catheter` commands from Python: the same library calls and
//! the same JSON keys as `--json` (the reports are built by `steer-apps`, once for both).

use std::path::PathBuf;

use pyo3::prelude::*;
use steer_apps::Named;
use steer_apps::catheter::{CatheterShapeOptions, CatheterTrackConfig, run_catheter_track};
use steer_apps::needle::{TrackConfig, TrackTrajectory, run_track};
use steer_apps::recorded::{RecordedData, RecordedFitSettings, RecordedLimits, fit_recorded};
use steer_apps::thesis::{NeedleModelKind, Table21Config, run_table21};
use steer_controllers::LyapunovLaw;

use crate::errors::{invalid, steer_error};
use crate::json::to_python;

fn choice<T: Named>(what: &str, name: &str) -> PyResult<T> {
    T::from_name(name)
        .map_err(|e| invalid(what, format!("`{name}`: one of {}", e.names.join(", "))))
}

/// `needle identify`: EM of κ (or 1/ℓ), Q and R on the Table 2.1 simulation (`data=None`) or
/// on a recorded CSV file; the dict has `--json`'s keys.
#[pyfunction]
#[pyo3(signature = (data=None, *, model="mnm", kappa_true=None, kappa_guess=15.0, q_true=None,
    q_guess_factor=None, r_guess_factor=None, n=None, seed=None, max_iterations=100,
    tolerance=1e-3, ieks_tolerance=1e-2, ieks_passes=20))]
#[expect(clippy::too_many_arguments, reason = "the CLI's options, as keywords")]
pub(crate) fn needle_identify(
    py: Python<'_>,
    data: Option<PathBuf>,
    model: &str,
    kappa_true: Option<f64>,
    kappa_guess: f64,
    q_true: Option<f64>,
    q_guess_factor: Option<f64>,
    r_guess_factor: Option<f64>,
    #[pyo3(from_py_with = crate::counts::n)] n: Option<usize>,
    #[pyo3(from_py_with = crate::counts::seed_or_none)] seed: Option<u64>,
    #[pyo3(from_py_with = crate::counts::max_iterations)] max_iterations: usize,
    tolerance: f64,
    ieks_tolerance: f64,
    #[pyo3(from_py_with = crate::counts::ieks_passes)] ieks_passes: usize,
) -> PyResult<Py<PyAny>> {
    let model: NeedleModelKind = choice("model", model)?;
    let fit = RecordedFitSettings {
        model,
        parameter_guess: kappa_guess,
        max_iterations,
        tolerance,
        ieks_tolerance,
        ieks_passes,
    };
    fit.validate().map_err(|e| steer_error(&e))?;
    if let Some(path) = data {
        let simulation_only = [
            ("kappa_true", kappa_true.is_some()),
            ("q_true", q_true.is_some()),
            ("q_guess_factor", q_guess_factor.is_some()),
            ("r_guess_factor", r_guess_factor.is_some()),
            ("n", n.is_some()),
            ("seed", seed.is_some()),
        ];
        if let Some((name, _)) = simulation_only.iter().find(|(_, given)| *given) {
            return Err(invalid(
                name,
                "is an option of the simulation, not of data=…",
            ));
        }
        let value = py.detach(|| {
            let loaded = RecordedData::load(&path, &RecordedLimits::default())?;
            let start = std::time::Instant::now();
            let result = fit_recorded(&loaded, &fit)?;
            result.to_json(model, &path, start.elapsed().as_secs_f64())
        });
        return to_python(py, &value.map_err(|e| steer_error(&e))?);
    }
    let d = Table21Config::default();
    let q = q_true.unwrap_or(d.q_true);
    let cfg = Table21Config {
        kappa_true: kappa_true.unwrap_or(d.kappa_true),
        kappa_guess,
        q_true: q,
        r_true: q,
        q_guess_factor: q_guess_factor.unwrap_or(d.q_guess_factor),
        r_guess_factor: r_guess_factor.unwrap_or(d.r_guess_factor),
        samples: n.unwrap_or(d.samples),
        seed: seed.unwrap_or(d.seed),
        max_iterations,
        tolerance,
        ieks_tolerance,
        ieks_max_passes: ieks_passes,
        ..d
    };
    let value = py.detach(|| run_table21(&cfg, model).and_then(|r| r.to_json()));
    to_python(py, &value.map_err(|e| steer_error(&e))?)
}

/// `needle track`: the Lyapunov law in closed loop on a scenario; the dict has `--json`'s keys
/// (the per-step samples included).
#[pyfunction]
#[pyo3(signature = (trajectory="cube", *, noise=false, saturate=false, law="blended", seed=1,
    length_scale=0.03, const_v=5.0, const_b=300.0, process_noise_scale=1.0,
    allow_infeasible=false))]
#[expect(clippy::too_many_arguments, reason = "the CLI's options, as keywords")]
pub(crate) fn needle_track(
    py: Python<'_>,
    trajectory: &str,
    noise: bool,
    saturate: bool,
    law: &str,
    #[pyo3(from_py_with = crate::counts::seed)] seed: u64,
    length_scale: f64,
    const_v: f64,
    const_b: f64,
    process_noise_scale: f64,
    allow_infeasible: bool,
) -> PyResult<Py<PyAny>> {
    let trajectory: TrackTrajectory = choice("trajectory", trajectory)?;
    if trajectory == TrackTrajectory::Planned {
        return Err(invalid(
            "trajectory",
            "`planned` needs a plan: run `needle track --path PLAN.json`",
        ));
    }
    let law = match law {
        "literal" => LyapunovLaw::Literal,
        "blended" => LyapunovLaw::Blended,
        other => return Err(invalid("law", format!("`{other}`: literal or blended"))),
    };
    let cfg = TrackConfig {
        noise,
        saturate,
        law,
        seed,
        length_scale,
        const_v,
        const_b,
        process_noise_scale,
        allow_infeasible,
        ..TrackConfig::new(trajectory)
    };
    let value = py.detach(|| run_track(&cfg).and_then(|r| steer_apps::report_json(&r)));
    to_python(py, &value.map_err(|e| steer_error(&e))?)
}

/// The rod model named `name`: `kirchhoff` or `cosserat`.
pub(crate) fn rod_model(name: &str) -> PyResult<steer_plants::catheter::RodModel> {
    match name {
        "kirchhoff" => Ok(steer_plants::catheter::RodModel::Kirchhoff),
        "cosserat" => Ok(steer_plants::catheter::RodModel::Cosserat),
        other => Err(invalid(
            "model",
            format!("`{other}`: kirchhoff or cosserat"),
        )),
    }
}

/// `catheter shape`: the equilibrium for a free length (mm) and a uniform field (mT); the dict
/// has `--json`'s keys.
#[pyfunction]
#[pyo3(signature = (length_mm=50.0, field_mt=(0.0, 10.0, 10.0), *, tip_force_n=(0.0, 0.0, 0.0),
    tip_moment_nm=(0.0, 0.0, 0.0), ei=None, dipole=None, magnet_length_mm=0.0, gravity=true,
    model="kirchhoff", base_dir=(1.0, 0.0, 0.0)))]
#[expect(clippy::too_many_arguments, reason = "the CLI's options, as keywords")]
pub(crate) fn catheter_shape(
    py: Python<'_>,
    length_mm: f64,
    field_mt: (f64, f64, f64),
    tip_force_n: (f64, f64, f64),
    tip_moment_nm: (f64, f64, f64),
    ei: Option<f64>,
    dipole: Option<f64>,
    magnet_length_mm: f64,
    gravity: bool,
    model: &str,
    base_dir: (f64, f64, f64),
) -> PyResult<Py<PyAny>> {
    let model = rod_model(model)?;
    let v = |t: (f64, f64, f64)| [t.0, t.1, t.2];
    let options = CatheterShapeOptions {
        length_mm,
        field_mt: v(field_mt),
        tip_force_n: v(tip_force_n),
        tip_moment_nm: v(tip_moment_nm),
        ei,
        dipole,
        magnet_length_mm,
        gravity,
        model,
        base_dir: v(base_dir),
    };
    let shape = py.detach(|| options.solve()).map_err(|e| steer_error(&e))?;
    to_python(py, &shape.report)
}

/// `catheter track`: observed control of the catheter on the 10 mm cube (closed loop with the
/// disturbance observer, or open loop); the dict has `--json`'s keys.
#[pyfunction]
#[pyo3(signature = (*, open_loop=false, seed=1, disturbance="offset", cube_side_mm=None))]
pub(crate) fn catheter_track(
    py: Python<'_>,
    open_loop: bool,
    #[pyo3(from_py_with = crate::counts::seed)] seed: u64,
    disturbance: &str,
    cube_side_mm: Option<f64>,
) -> PyResult<Py<PyAny>> {
    use steer_plants::catheter::Disturbance;
    let disturbance = match disturbance {
        "offset" => Disturbance::TipOffset,
        "force" => Disturbance::TipForce,
        other => {
            return Err(invalid(
                "disturbance",
                format!("`{other}`: offset or force"),
            ));
        }
    };
    let d = CatheterTrackConfig::default();
    let config = CatheterTrackConfig {
        closed_loop: !open_loop,
        seed,
        disturbance,
        cube_side: cube_side_mm.map_or(d.cube_side, |s| s * 1e-3),
        ..d
    };
    let value = py.detach(|| run_catheter_track(&config).and_then(|r| r.to_json()));
    to_python(py, &value.map_err(|e| steer_error(&e))?)
}
