//! `steer.EmnsCalibration`: an eMNS coil array from its calibration file (the MPEM model):
//! the field and its gradient for given currents, the actuation matrix, and the currents for
//! a field by the allocation the `emns` binary uses.

use nalgebra::Vector3;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use steer_emns::{
    AllocationSettings, Calibration, CoilLimits, FieldFit, GradientRequest, allocate,
};

use crate::conversions::arrays::{array, matrix_out, vector};
use crate::errors::{invalid, steer_error};

/// An eMNS calibration (mag_manip's YAML format; positions in m, fields in T per A).
#[pyclass(module = "steer._native", name = "EmnsCalibration")]
#[derive(Debug)]
pub(crate) struct EmnsCalibration {
    calibration: Calibration,
}

/// The farthest point from a calibration's origin taken, m (an eMNS's workspace is well under a
/// metre; past this the expansion is meaningless and the allocation does not end).
const MAX_DISTANCE_M: f64 = 10.0;

fn point(name: &str, p: &Bound<'_, PyAny>) -> PyResult<Vector3<f64>> {
    let v = vector(name, p, 3)?;
    if v.iter().any(|c| c.abs() > MAX_DISTANCE_M) {
        return Err(crate::errors::invalid(
            name,
            format!(
                "{:?} m is not within ±{MAX_DISTANCE_M} m of the calibration's origin",
                v.as_slice()
            ),
        ));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

fn vector3_out<'py>(py: Python<'py>, v: &Vector3<f64>) -> PyResult<Bound<'py, PyAny>> {
    array(py, v.iter().copied().collect(), &[3])
}

impl EmnsCalibration {
    fn currents_in(&self, currents: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        Ok(vector("currents", currents, self.calibration.coils.len())?
            .iter()
            .copied()
            .collect())
    }
}

#[pymethods]
impl EmnsCalibration {
    /// `EmnsCalibration(path)`: reads a calibration file; errors name the file and line.
    #[new]
    fn new(path: &str) -> PyResult<Self> {
        let calibration =
            Calibration::load(std::path::Path::new(path)).map_err(|e| steer_error(&e))?;
        Ok(Self { calibration })
    }

    /// A calibration from YAML text; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin="inline"))]
    fn from_yaml(text: &str, origin: &str) -> PyResult<Self> {
        let calibration = Calibration::from_yaml_str(text, origin).map_err(|e| steer_error(&e))?;
        Ok(Self { calibration })
    }

    /// `System_Name`.
    #[getter]
    fn system_name(&self) -> String {
        self.calibration.system_name.clone()
    }
    /// The coils' names, in the order of the currents.
    #[getter]
    fn coil_names(&self) -> Vec<String> {
        self.calibration
            .coils
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }
    /// The calibrated box `[[xmin, xmax], [ymin, ymax], [zmin, zmax]]`, m, or None.
    #[getter]
    fn workspace(&self) -> Option<[[f64; 2]; 3]> {
        self.calibration.workspace
    }
    /// What the reader repaired (e.g. directions normalized).
    #[getter]
    fn repairs(&self) -> Vec<String> {
        self.calibration.repairs.clone()
    }

    /// The field (T) at `position` (m) for `currents` (A), with the offset field if the file
    /// has one and `with_offset`.
    #[pyo3(signature = (currents, position, with_offset=true))]
    fn field<'py>(
        &self,
        py: Python<'py>,
        currents: &Bound<'py, PyAny>,
        position: &Bound<'py, PyAny>,
        with_offset: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let b = self
            .calibration
            .field(
                &self.currents_in(currents)?,
                &point("position", position)?,
                with_offset,
            )
            .map_err(|e| steer_error(&e))?;
        vector3_out(py, &b)
    }

    /// The field (T) and its gradient `G[i, j] = dB_i/dp_j` (T/m, by automatic
    /// differentiation) at `position`.
    #[pyo3(signature = (currents, position, with_offset=true))]
    fn field_and_gradient<'py>(
        &self,
        py: Python<'py>,
        currents: &Bound<'py, PyAny>,
        position: &Bound<'py, PyAny>,
        with_offset: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let at = self
            .calibration
            .field_and_gradient(
                &self.currents_in(currents)?,
                &point("position", position)?,
                with_offset,
            )
            .map_err(|e| steer_error(&e))?;
        let g = nalgebra::DMatrix::from_column_slice(3, 3, at.gradient.as_slice());
        PyTuple::new(py, [vector3_out(py, &at.field)?, matrix_out(py, &g)?])
    }

    /// The actuation matrix at `position`: `[B; g5] = A I`, 8 × coils (field in T per A, then
    /// the 5 gradient entries `[dBx/dx, dBx/dy, dBx/dz, dBy/dy, dBy/dz]` in T/(m·A)).
    fn actuation<'py>(
        &self,
        py: Python<'py>,
        position: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let a = self.calibration.actuation(&point("position", position)?);
        let a = nalgebra::DMatrix::from_column_slice(8, a.ncols(), a.as_slice());
        matrix_out(py, &a)
    }

    /// The currents (A) for `field` (T) at `position` (m) within ±`max_current` A per coil:
    /// `gradient` is `"zero"` (no force), `"free"` or 5 entries in T/m; `fit` is `"exact"` or
    /// a weight for the weighted least-squares fit. Returns the allocation as a dict
    /// (`currents_a`, `achieved_field_t`, `miss_t`, `status`, …: the keys of `emns allocate
    /// --json`).
    #[pyo3(signature = (field, position, *, gradient=None, max_current=8.0, fit=None))]
    fn currents(
        &self,
        py: Python<'_>,
        field: &Bound<'_, PyAny>,
        position: &Bound<'_, PyAny>,
        gradient: Option<&Bound<'_, PyAny>>,
        max_current: f64,
        fit: Option<f64>,
    ) -> PyResult<Py<PyAny>> {
        let request = match gradient.filter(|g| !g.is_none()) {
            None => GradientRequest::Zero,
            Some(g) => match g.extract::<String>() {
                Ok(text) => GradientRequest::parse(&text).map_err(|e| invalid("gradient", e))?,
                Err(_) => {
                    let v = vector("gradient", g, 5)?;
                    GradientRequest::Specified([v[0], v[1], v[2], v[3], v[4]])
                }
            },
        };
        let settings = AllocationSettings {
            limits: CoilLimits::uniform(self.calibration.coils.len(), max_current),
            fit: match fit {
                None => FieldFit::Exact,
                Some(weight) => FieldFit::WeightedLeastSquares { weight },
            },
        };
        let (b, p) = (point("field", field)?, point("position", position)?);
        let allocation = allocate(&self.calibration, &b, &request, &p, &settings)
            .map_err(|e| steer_error(&e))?;
        // the keys of `emns allocate --json`
        let mut out = steer_apps::report_json(&allocation).map_err(|e| steer_error(&e))?;
        out["in_workspace"] = self.calibration.in_workspace(&p).into();
        out["position_m"] = serde_json::json!([p.x, p.y, p.z]);
        out["asked_field_t"] = serde_json::json!([b.x, b.y, b.z]);
        crate::conversions::json::to_python(py, &out)
    }
}
