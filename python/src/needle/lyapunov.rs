//! `steer.LyapunovController`: the thesis's Lyapunov-redesign needle law (Chapter 3) as a
//! controller object: the tip pose and the reference in, the insertion speed and the field out.

use nalgebra::Vector3;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use steer_controllers::{
    LyapunovController as Law, LyapunovLaw, LyapunovSettings, Reference, SteeringLimits,
};

use crate::conversions::arrays::vector;
use crate::errors::{invalid, steer_error};

fn vec3(name: &str, v: &Bound<'_, PyAny>) -> PyResult<Vector3<f64>> {
    let d = vector(name, v, 3)?;
    Ok(Vector3::new(d[0], d[1], d[2]))
}

/// The Lyapunov law with the thesis's settings for a path of `total_time` seconds.
#[pyclass(module = "steer._native", name = "LyapunovController")]
#[derive(Debug)]
pub(crate) struct LyapunovController {
    law: Law,
}

#[pymethods]
impl LyapunovController {
    /// `LyapunovController(total_time, *, alpha=3, beta_tilde=4, length_scale=0.01 m,
    /// const_v=0.5, const_b=1, gamma_p=1, law="blended", guard=True, saturation=None)`;
    /// `saturation=(v_min, v_max, b_max)` in m/s and T.
    #[new]
    #[pyo3(signature = (total_time, *, alpha=3.0, beta_tilde=4.0, length_scale=0.01, const_v=0.5,
        const_b=1.0, gamma_p=1.0, law="blended", guard=true, saturation=None))]
    #[expect(clippy::too_many_arguments, reason = "the law's settings, as keywords")]
    fn new(
        total_time: f64,
        alpha: f64,
        beta_tilde: f64,
        length_scale: f64,
        const_v: f64,
        const_b: f64,
        gamma_p: f64,
        law: &str,
        guard: bool,
        saturation: Option<(f64, f64, f64)>,
    ) -> PyResult<Self> {
        let law = match law {
            "blended" => LyapunovLaw::Blended,
            "literal" => LyapunovLaw::Literal,
            other => return Err(invalid("law", format!("`{other}`: blended or literal"))),
        };
        let settings = LyapunovSettings {
            alpha,
            beta_tilde,
            length_scale,
            const_v,
            const_b,
            gamma_p,
            law,
            guard,
            saturation: saturation.map(|(v_min, v_max, b_max)| SteeringLimits {
                v_min,
                v_max,
                b_max,
            }),
            ..LyapunovSettings::for_duration(total_time)
        };
        Ok(Self {
            law: Law::new(settings).map_err(|e| steer_error(&e))?,
        })
    }

    /// The command at tip position `p` (m) and heading `h`, for the reference `p_ref`,
    /// `h_ref`, `h_rate_ref` (1/s) and speed `v_ref` (m/s), with the model's `kappa` (1/m) and
    /// the control period `dt` (s): a dict with `v` (m/s), `field` (T), `case`, `lyapunov`,
    /// `lyapunov_rate`, `saturated`, `guarded`.
    #[pyo3(signature = (p, h, p_ref, h_ref, h_rate_ref, v_ref, kappa, dt))]
    #[expect(clippy::too_many_arguments, reason = "the law's inputs")]
    fn control(
        &self,
        py: Python<'_>,
        p: &Bound<'_, PyAny>,
        h: &Bound<'_, PyAny>,
        p_ref: &Bound<'_, PyAny>,
        h_ref: &Bound<'_, PyAny>,
        h_rate_ref: &Bound<'_, PyAny>,
        v_ref: f64,
        kappa: f64,
        dt: f64,
    ) -> PyResult<Py<PyAny>> {
        let reference = Reference {
            p: vec3("p_ref", p_ref)?,
            h: vec3("h_ref", h_ref)?,
            h_rate: vec3("h_rate_ref", h_rate_ref)?,
            v: v_ref,
        };
        let out = self
            .law
            .control(&vec3("p", p)?, &vec3("h", h)?, &reference, kappa, dt)
            .map_err(|e| steer_error(&e))?;
        let d = PyDict::new(py);
        d.set_item("v", out.v)?;
        d.set_item(
            "field",
            crate::conversions::arrays::array(py, out.field.iter().copied().collect(), &[3])?,
        )?;
        d.set_item("case", out.case.index())?;
        d.set_item("lyapunov", out.lyapunov)?;
        d.set_item("lyapunov_rate", out.lyapunov_rate)?;
        d.set_item("saturated", out.saturated)?;
        d.set_item("guarded", out.guarded)?;
        Ok(d.into_any().unbind())
    }
}
