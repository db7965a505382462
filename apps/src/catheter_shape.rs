//! `catheter shape`: the equilibrium of the clinical catheter for a free length and a uniform
//! field, in the units the command line and the Python package take (mm, mT), and its report
//! with the CLI's JSON keys.

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use steer_plants::catheter::{
    CatheterError, CatheterInput, CatheterParams, RodModel, SolveSettings, solve_with_continuation,
    stability, tip_jacobian,
};

use super::StudyError;

/// The options of `catheter shape` (and `steer.catheter.shape`), in their units.
///
/// # Example
/// ```
/// let shape = steer_apps::catheter::CatheterShapeSettings::default().solve()?;
/// assert_eq!(shape.report["status"], "converged");
/// assert!(shape.report["tip_position_mm"][0].as_f64().unwrap() > 30.0);
/// # Ok::<(), steer_apps::catheter::CatheterShapeError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CatheterShapeSettings {
    /// Free length, mm.
    pub length_mm: f64,
    /// Uniform field, mT.
    pub field_mt: [f64; 3],
    /// External tip force, N.
    pub tip_force_n: [f64; 3],
    /// External tip moment, N·m.
    pub tip_moment_nm: [f64; 3],
    /// Bending stiffness EI, N·m² (`None`: the clinical catheter's 2.8033e-6; GJ scales with it).
    pub ei: Option<f64>,
    /// Magnet dipole along the tip, A·m² (`None`: 3.7312e-3).
    pub dipole: Option<f64>,
    /// Rigid magnet length, mm (0: a point magnet).
    pub magnet_length_mm: f64,
    /// Gravity on.
    pub gravity: bool,
    /// Rod model.
    pub model: RodModel,
    /// Insertion direction at the base (any nonzero length).
    pub base_dir: [f64; 3],
}

impl Default for CatheterShapeSettings {
    fn default() -> Self {
        Self {
            length_mm: 50.0,
            field_mt: [0.0, 10.0, 10.0],
            tip_force_n: [0.0; 3],
            tip_moment_nm: [0.0; 3],
            ei: None,
            dipole: None,
            magnet_length_mm: 0.0,
            gravity: true,
            model: RodModel::Kirchhoff,
            base_dir: [1.0, 0.0, 0.0],
        }
    }
}

/// A solved shape: the report (the CLI's JSON) and the centreline, m.
///
/// # Example
/// The default catheter of 50 mm in its default field: a centreline from the base to the tip.
/// ```
/// let shape = steer_apps::catheter::CatheterShapeSettings::default().solve()?;
/// let (base, tip) = (shape.shape[0], shape.shape[shape.shape.len() - 1]);
/// assert!(base.norm() < 1e-12);
/// assert!((tip.x * 1e3 - shape.report["tip_position_mm"][0].as_f64().unwrap_or(f64::NAN)).abs() < 1e-9);
/// # Ok::<(), steer_apps::catheter::CatheterShapeError>(())
/// ```
#[derive(Debug, Clone)]
pub struct CatheterShape {
    /// `catheter shape --json`'s object.
    pub report: Value,
    /// Centreline points from the base, m.
    pub shape: Vec<Vector3<f64>>,
}

/// Why no shape: invalid options, or a solve that failed (with its outcome, which the CLI
/// writes as its JSON).
///
/// # Example
/// ```
/// let options = steer_apps::catheter::CatheterShapeSettings { length_mm: -60.0, ..Default::default() };
/// let e = options.solve().unwrap_err();
/// assert!(e.to_string().contains("free length"));
/// ```
#[derive(Debug, thiserror::Error)]
pub enum CatheterShapeError {
    /// Invalid options.
    #[error(transparent)]
    Options(#[from] StudyError),
    /// The solve failed; `outcome` is its `{"status": …}` object.
    #[error("{error}")]
    Solve {
        /// The solver's error.
        error: CatheterError,
        /// Its outcome, as JSON.
        outcome: Value,
    },
}

fn finite3(name: &str, v: [f64; 3]) -> Result<Vector3<f64>, StudyError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(Vector3::from(v))
    } else {
        Err(StudyError::Config(format!("{name} {v:?} is not finite")))
    }
}

impl CatheterShapeSettings {
    /// The rod and the loads these options describe (SI units).
    ///
    /// # Errors
    /// [`StudyError::Config`] for a non-finite or non-positive value or a zero base direction.
    ///
    /// # Example
    /// ```
    /// let (params, input) = steer_apps::catheter::CatheterShapeSettings::default().params_and_input()?;
    /// assert!((input.length - 0.05).abs() < 1e-15 && params.ei > 0.0);
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn params_and_input(&self) -> Result<(CatheterParams, CatheterInput), StudyError> {
        let bad = |why: String| Err(StudyError::Config(why));
        let mut params = CatheterParams::default_catheter();
        if let Some(ei) = self.ei {
            if !(ei.is_finite() && ei > 0.0) {
                return bad(format!("EI {ei} must be finite and > 0"));
            }
            params.gj *= ei / params.ei;
            params.ei = ei;
        }
        if let Some(mu) = self.dipole {
            if !mu.is_finite() {
                return bad(format!("dipole {mu} is not finite"));
            }
            params.dipole = Vector3::z() * mu;
        }
        if !self.magnet_length_mm.is_finite() {
            return bad(format!(
                "magnet length {} mm is not finite",
                self.magnet_length_mm
            ));
        }
        params.magnet_length = self.magnet_length_mm * 1e-3;
        if !self.gravity {
            params.weight_per_length = Vector3::zeros();
            params.magnet_weight = Vector3::zeros();
        }
        params.model = self.model;
        let dir = finite3("base direction", self.base_dir)?;
        // scaled before normalizing, so that 1e300,1e300,0 is the diagonal, not an overflow
        let largest = dir.amax();
        if largest <= 0.0 {
            return bad("the base direction must be nonzero".into());
        }
        let dir = (dir / largest).normalize();
        params.base_rotation =
            Rotation3::rotation_between(&Vector3::z(), &dir).unwrap_or_else(|| {
                Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        if !self.length_mm.is_finite() {
            return bad(format!("free length {} mm is not finite", self.length_mm));
        }
        let input = CatheterInput {
            tip_force: finite3("tip force", self.tip_force_n)?,
            tip_moment: finite3("tip moment", self.tip_moment_nm)?,
            ..CatheterInput::new(
                self.length_mm * 1e-3,
                finite3("field", self.field_mt)? * 1e-3,
            )
        };
        Ok((params, input))
    }

    /// Solves the equilibrium (continuation in 20 steps) and builds the report: status, the
    /// stability and conjugate point, the tip pose (mm), the base wrench, the centreline (mm),
    /// the tip Jacobians and the wall time.
    ///
    /// # Errors
    /// [`CatheterShapeError::Options`] for invalid options, [`CatheterShapeError::Solve`] for
    /// one the solver refuses (a length out of its range, named) or a failed solve or tip
    /// Jacobian.
    pub fn solve(&self) -> Result<CatheterShape, CatheterShapeError> {
        let (params, input) = self.params_and_input()?;
        let failed = |error: CatheterError| {
            let outcome = serde_json::to_value(error.outcome()).unwrap_or(Value::Null);
            CatheterShapeError::Solve { error, outcome }
        };
        let start = std::time::Instant::now();
        let s = solve_with_continuation(&params, &input, 20, &SolveSettings::default())
            .map_err(failed)?;
        let wall = start.elapsed().as_secs_f64();
        // a shape without its Jacobian is not a result to report as one
        let jac = tip_jacobian(&params, &input, &s).map_err(failed)?;
        steer_framework::check_finite(&s).map_err(|e| {
            CatheterShapeError::Options(StudyError::Config(format!(
                "the solution is not finite: {e}"
            )))
        })?;
        let mm = |v: &Vector3<f64>| [v[0] * 1e3, v[1] * 1e3, v[2] * 1e3];
        let st = stability(&params, &input, &s).ok();
        let report = json!({
            "status": "converged",
            "stable": st.as_ref().map(|st| st.stable),
            "conjugate_point_mm": st.as_ref().and_then(|st| st.conjugate_point).map(|c| c * 1e3),
            "tip_position_mm": mm(&s.tip_position),
            "tip_heading": [s.tip_heading[0], s.tip_heading[1], s.tip_heading[2]],
            "base_force_n": [s.base_force[0], s.base_force[1], s.base_force[2]],
            "base_moment_nm": [s.base_moment[0], s.base_moment[1], s.base_moment[2]],
            "iterations": s.iterations,
            "residual": s.residual,
            "shape_mm": s.shape.iter().map(mm).collect::<Vec<_>>(),
            "jacobian_tip_m_per_t": (0..3).map(|r| (0..3).map(|c| jac.position[(r, c)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
            "jacobian_tip_per_length": [jac.position[(0, 3)], jac.position[(1, 3)], jac.position[(2, 3)]],
            "wall_seconds": wall,
        });
        Ok(CatheterShape {
            report,
            shape: s.shape,
        })
    }
}
