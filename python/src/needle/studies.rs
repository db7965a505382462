//! The studies of the `needle` command from Python (`steer.needle.identify`, `steer.needle.track`):
//! the same library calls and the same JSON keys as `--json` (the reports are built by
//! `steer-apps`, once for both).

use std::path::PathBuf;

use pyo3::prelude::*;
use steer_apps::Named;
use steer_apps::needle::{TrackSettings, TrackTrajectory, run_track};
use steer_apps::recorded::{RecordedData, RecordedFitSettings, RecordedLimits, fit_recorded};
use steer_apps::thesis::{NeedleModelKind, Table21Settings, run_table21};
use steer_controllers::LyapunovLaw;

use crate::conversions::json::to_python;
use crate::errors::{invalid, steer_error};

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
    #[pyo3(from_py_with = crate::conversions::counts::n)] n: Option<usize>,
    #[pyo3(from_py_with = crate::conversions::counts::seed_or_none)] seed: Option<u64>,
    #[pyo3(from_py_with = crate::conversions::counts::max_iterations)] max_iterations: usize,
    tolerance: f64,
    ieks_tolerance: f64,
    #[pyo3(from_py_with = crate::conversions::counts::ieks_passes)] ieks_passes: usize,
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
    let d = Table21Settings::default();
    let q = q_true.unwrap_or(d.q_true);
    let cfg = Table21Settings {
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
    #[pyo3(from_py_with = crate::conversions::counts::seed)] seed: u64,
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
    let cfg = TrackSettings {
        noise,
        saturate,
        law,
        seed,
        length_scale,
        const_v,
        const_b,
        process_noise_scale,
        allow_infeasible,
        ..TrackSettings::new(trajectory)
    };
    let value = py.detach(|| run_track(&cfg).and_then(|r| steer_apps::report_json(&r)));
    to_python(py, &value.map_err(|e| steer_error(&e))?)
}
