//! The studies of the `catheter` command from Python (`steer.catheter.shape`,
//! `steer.catheter.track`): the same library calls and the same JSON keys as `--json`.

use pyo3::prelude::*;
use steer_apps::catheter::{CatheterShapeSettings, CatheterTrackSettings, run_catheter_track};

use crate::conversions::json::to_python;
use crate::errors::{invalid, steer_error};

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
    let options = CatheterShapeSettings {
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
    #[pyo3(from_py_with = crate::conversions::counts::seed)] seed: u64,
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
    let d = CatheterTrackSettings::default();
    let config = CatheterTrackSettings {
        closed_loop: !open_loop,
        seed,
        disturbance,
        cube_side: cube_side_mm.map_or(d.cube_side, |s| s * 1e-3),
        ..d
    };
    let value = py.detach(|| run_catheter_track(&config).and_then(|r| r.to_json()));
    to_python(py, &value.map_err(|e| steer_error(&e))?)
}
