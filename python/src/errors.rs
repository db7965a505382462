//! steer's errors as Python exceptions: [`SteerError`] (a `ValueError`) with the Rust error's
//! message and its causes.

use pyo3::PyErr;

pyo3::create_exception!(
    _native,
    SteerError,
    pyo3::exceptions::PyValueError,
    "An invalid input or a failed computation in steer; the message is the Rust error's, with its causes."
);

/// The error and its causes, `a: b: c`, as one [`SteerError`].
pub(crate) fn steer_error(e: &dyn std::error::Error) -> PyErr {
    let mut message = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        if !message.contains(&text) {
            message.push_str(": ");
            message.push_str(&text);
        }
        source = cause.source();
    }
    SteerError::new_err(message)
}

/// An invalid input, named.
pub(crate) fn invalid(what: &str, why: impl std::fmt::Display) -> PyErr {
    SteerError::new_err(format!("{what}: {why}"))
}
