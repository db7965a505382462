//! Python bindings of steer, built by maturin into the `steer` package (`steer._native`; the
//! Python layer in `pysrc/steer` adds masked arrays, aliases and docs). See `docs/guides/python.md`.

// One module per part of the Python API (docs/guides/python.md): the models a user builds, the
// needle's and catheter's bundled pieces, control, coil arrays; what they share (estimation,
// conversions, errors) apart from them.
mod catheter;
mod control;
mod conversions;
mod emns;
mod errors;
mod estimation;
mod linear;
mod needle;
mod nonlinear;

use pyo3::prelude::*;

/// The compiled part of the `steer` Python package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SteerError", m.py().get_type::<errors::SteerError>())?;
    m.add("MAX_STATES", estimation::MAX_STATES)?;
    m.add_class::<linear::gaussian::LinearGaussian>()?;
    m.add_class::<nonlinear::model::Model>()?;
    m.add_class::<needle::model::NeedleModel>()?;
    m.add_class::<emns::EmnsCalibration>()?;
    m.add_class::<catheter::model::CatheterModel>()?;
    m.add_class::<needle::lyapunov::LyapunovController>()?;
    m.add_class::<control::observed::ObservedControl>()?;
    m.add_class::<nonlinear::unscented::UnscentedKalmanFilter>()?;
    m.add_class::<nonlinear::tape::Tape>()?;
    m.add_function(wrap_pyfunction!(linear::stepwise::kalman_predict, m)?)?;
    m.add_function(wrap_pyfunction!(linear::stepwise::kalman_update, m)?)?;
    m.add_function(wrap_pyfunction!(control::cartpole::cartpole_rust_solve, m)?)?;
    m.add_function(wrap_pyfunction!(needle::montecarlo::montecarlo, m)?)?;
    m.add_function(wrap_pyfunction!(needle::montecarlo::montecarlo_merge, m)?)?;
    m.add_function(wrap_pyfunction!(needle::studies::needle_identify, m)?)?;
    m.add_function(wrap_pyfunction!(needle::studies::needle_track, m)?)?;
    m.add_function(wrap_pyfunction!(catheter::studies::catheter_shape, m)?)?;
    m.add_function(wrap_pyfunction!(catheter::studies::catheter_track, m)?)?;
    Ok(())
}
