//! Input checks shared by the controllers' modules.

use crate::ControlError;

/// `Ok` for a finite, strictly positive setting; otherwise [`ControlError::Settings`] naming it.
pub(crate) fn positive(name: &'static str, v: f64) -> Result<(), ControlError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ControlError::Settings {
            name,
            why: format!("must be finite and > 0, got {v}"),
        })
    }
}

/// `Ok` when every value is finite; otherwise [`ControlError::Input`] naming the input.
pub(crate) fn finite(what: &'static str, v: &[f64]) -> Result<(), ControlError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ControlError::Input {
            what,
            why: format!("not finite: {v:?}"),
        })
    }
}
