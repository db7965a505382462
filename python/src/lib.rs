//! Python bindings of steer, built by maturin into the `steer` package (`steer._native`; the
//! Python layer in `pysrc/steer` adds masked arrays, aliases and docs). See `docs/guides/python.md`.

mod arrays;
mod callable_parameters;
mod callables;
mod cartpole;
mod catheter_model;
mod control;
mod counts;
mod emns;
mod engine;
mod errors;
mod json;
mod linear;
mod lyapunov;
mod model;
mod needle;
mod needle_engine;
mod needle_model;
mod observed_control;
mod stepwise;
mod studies;
mod tape;
mod unscented;

use pyo3::prelude::*;

/// The compiled part of the `steer` Python package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SteerError", m.py().get_type::<errors::SteerError>())?;
    m.add("MAX_STATES", engine::MAX_STATES)?;
    m.add_class::<linear::LinearGaussian>()?;
    m.add_class::<model::Model>()?;
    m.add_class::<needle_model::NeedleModel>()?;
    m.add_class::<emns::EmnsCalibration>()?;
    m.add_class::<catheter_model::CatheterModel>()?;
    m.add_class::<lyapunov::LyapunovController>()?;
    m.add_class::<observed_control::ObservedControl>()?;
    m.add_class::<unscented::UnscentedKalmanFilter>()?;
    m.add_class::<tape::Tape>()?;
    m.add_function(wrap_pyfunction!(stepwise::kalman_predict, m)?)?;
    m.add_function(wrap_pyfunction!(stepwise::kalman_update, m)?)?;
    m.add_function(wrap_pyfunction!(cartpole::cartpole_rust_solve, m)?)?;
    m.add_function(wrap_pyfunction!(needle::montecarlo, m)?)?;
    m.add_function(wrap_pyfunction!(needle::montecarlo_merge, m)?)?;
    m.add_function(wrap_pyfunction!(studies::needle_identify, m)?)?;
    m.add_function(wrap_pyfunction!(studies::needle_track, m)?)?;
    m.add_function(wrap_pyfunction!(studies::catheter_shape, m)?)?;
    m.add_function(wrap_pyfunction!(studies::catheter_track, m)?)?;
    Ok(())
}
