//! The catheter as a framework [`Measurement`]: the tip position as a function of the controls
//! `u = [L, B]` and a disturbance state `d` (quasi-static: no dynamics of its own), so the
//! estimators and observed control use it like any other model (docs/decisions/0008).
//!
//! Each evaluation solves the rod equilibrium at the real parts of `(d, u)`, warm-started from the
//! previous solution; with dual numbers the derivative comes from the implicit-function Jacobians
//! ([`super::tip_jacobian`]): `y = y₀ + J_u (u − u₀) + J_d (d − d₀)`, exact to first order.

use std::sync::Mutex;

use nalgebra::{SMatrix, SVector, Vector3};
use steer_framework::{Measurement, ModelError, Scalar, Signal};

use super::{
    CatheterError, CatheterInput, CatheterParams, CatheterSolution, SolveSettings, solve,
    solve_with_continuation, tip_jacobian,
};

/// Where the three disturbance states enter the catheter model (docs/design/catheter-rod.md).
///
/// # Example
/// ```
/// assert_eq!(steer_plants::catheter::Disturbance::default(), steer_plants::catheter::Disturbance::TipOffset);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Disturbance {
    /// An offset of the measured tip position, m (the default: covers any unmodelled error).
    #[default]
    TipOffset,
    /// A bias of the field, T: the rod sees `B + d`.
    FieldBias,
    /// An external tip force, N (contact, unmodelled weight).
    TipForce,
}

/// The tip position and its Jacobians at one point (see [`CatheterTip::linearize_at`]).
///
/// # Example
/// With the tip-offset disturbance, `y = p_tip + d`, so `∂y/∂d = I`:
/// ```
/// use nalgebra::{SVector, Vector3};
/// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
/// let tip = CatheterTip::new(CatheterParams::default_catheter(), Disturbance::TipOffset);
/// let u = SVector::from([0.05, 0.0, 0.01, 0.01]);
/// let (at0, at1) = (tip.linearize_at(&Vector3::zeros(), &u, 0.0)?, tip.linearize_at(&Vector3::new(1e-3, 0.0, 0.0), &u, 0.0)?);
/// assert!((at0.wrt_disturbance - nalgebra::Matrix3::identity()).norm() < 1e-12);
/// assert!((at1.y - at0.y - Vector3::new(1e-3, 0.0, 0.0)).norm() < 1e-12);
/// assert!(at0.wrt_controls.column(0).norm() > 0.0); // inserting moves the tip
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipLinearization {
    /// Tip position (with the offset disturbance), m.
    pub y: Vector3<f64>,
    /// `∂y/∂d`.
    pub wrt_disturbance: SMatrix<f64, 3, 3>,
    /// `∂y/∂u`, columns `(L, B_x, B_y, B_z)`.
    pub wrt_controls: SMatrix<f64, 3, 4>,
}

/// The tip position of a catheter, `y = p_tip(L, B; d)` (m), as a [`Measurement`] with three
/// disturbance states `x = d`, inputs `u = [L (m), B_x, B_y, B_z (T)]`, and any parameters
/// (ignored).
///
/// # Example
/// ```
/// use nalgebra::{SVector, Vector3};
/// use steer_framework::{linearize_measurement, Measurement};
/// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
/// let tip = CatheterTip::new(CatheterParams::default_catheter(), Disturbance::TipOffset);
/// let u = SVector::from([0.05, 0.0, 0.01, 0.01]);
/// let y = Measurement::<3, 4, 0, 3>::observe(&tip, &SVector::zeros(), &u, &SVector::zeros(), 0.0)?;
/// // docs/design/catheter-rod.md, regression values: p(L) = (46.8471, 12.7913, 7.3423) mm
/// assert!((y - Vector3::new(46.8471e-3, 12.7913e-3, 7.3423e-3)).norm() < 1e-7);
/// // ∂y/∂u by the implicit-function theorem: ∂p_x/∂L = 0.87855 (docs/design/catheter-rod.md, case 8)
/// let lin = linearize_measurement::<_, 3, 4, 0, 3>(&tip, &SVector::zeros(), &u, &SVector::zeros(), 0.0)?;
/// assert!((lin.h - nalgebra::Matrix3::identity()).norm() < 1e-12 && (lin.hu[(0, 0)] - 0.87855).abs() < 1e-4);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug)]
pub struct CatheterTip {
    params: CatheterParams,
    disturbance: Disturbance,
    settings: SolveSettings,
    ramp_steps: usize,
    warm: Mutex<Option<CatheterSolution>>,
}

impl Clone for CatheterTip {
    fn clone(&self) -> Self {
        Self {
            params: self.params,
            disturbance: self.disturbance,
            settings: self.settings,
            ramp_steps: self.ramp_steps,
            warm: Mutex::new(self.last_solution()),
        }
    }
}

fn solver_error(e: CatheterError, t: f64) -> ModelError {
    ModelError::Solver {
        model: "catheter",
        reason: e.to_string(),
        t,
    }
}

impl CatheterTip {
    /// A catheter tip model with default solver settings; cold starts ramp the loads in 20 steps.
    pub fn new(params: CatheterParams, disturbance: Disturbance) -> Self {
        Self {
            params,
            disturbance,
            settings: SolveSettings::default(),
            ramp_steps: 20,
            warm: Mutex::new(None),
        }
    }

    /// The rod parameters.
    ///
    /// # Example
    /// ```
    /// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
    /// let tip = CatheterTip::new(CatheterParams::default_catheter(), Disturbance::FieldBias);
    /// assert_eq!(tip.params().steps, 50);
    /// ```
    pub fn params(&self) -> &CatheterParams {
        &self.params
    }

    /// The last converged solution (the warm start of the next evaluation).
    ///
    /// # Example
    /// ```
    /// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
    /// assert!(CatheterTip::new(CatheterParams::default_catheter(), Disturbance::TipOffset).last_solution().is_none());
    /// ```
    pub fn last_solution(&self) -> Option<CatheterSolution> {
        match self.warm.lock() {
            Ok(g) => g.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }

    /// The solver input for a disturbance `d` and controls `u = [L, B]`.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{SVector, Vector3};
    /// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
    /// let tip = CatheterTip::new(CatheterParams::default_catheter(), Disturbance::FieldBias);
    /// let i = tip.input(&Vector3::new(0.0, 1e-3, 0.0), &SVector::from([0.05, 0.0, 0.01, 0.0]));
    /// assert_eq!(i.field, Vector3::new(0.0, 0.011, 0.0));
    /// ```
    pub fn input(&self, d: &Vector3<f64>, u: &SVector<f64, 4>) -> CatheterInput {
        let mut input = CatheterInput::new(u[0], Vector3::new(u[1], u[2], u[3]));
        match self.disturbance {
            Disturbance::TipOffset => {}
            Disturbance::FieldBias => input.field += d,
            Disturbance::TipForce => input.tip_force = *d,
        }
        input
    }

    /// Solves at `(d, u)` from the warm start (or by continuation from rest when there is none or
    /// the warm start fails), and remembers the solution.
    ///
    /// # Errors
    /// [`ModelError::Solver`] with the solver's reason.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{SVector, Vector3};
    /// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
    /// let tip = CatheterTip::new(CatheterParams::default_catheter(), Disturbance::TipOffset);
    /// let s = tip.solve_at(&Vector3::zeros(), &SVector::from([0.05, 0.0, 0.0, 0.0]), 0.0)?;
    /// assert!(s.tip_position.x > 0.04);
    /// # Ok::<(), steer_framework::ModelError>(())
    /// ```
    pub fn solve_at(
        &self,
        d: &Vector3<f64>,
        u: &SVector<f64, 4>,
        t: f64,
    ) -> Result<CatheterSolution, ModelError> {
        let input = self.input(d, u);
        // one lock for the whole warm-started solve: the warm start is read in place, not copied
        let mut warm = match self.warm.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        let solved = match warm
            .as_ref()
            .map(|w| solve(&self.params, &input, Some(w), &self.settings))
        {
            Some(Ok(s)) => Ok(s),
            _ => solve_with_continuation(&self.params, &input, self.ramp_steps, &self.settings),
        }
        .map_err(|e| solver_error(e, t))?;
        *warm = Some(solved.clone());
        Ok(solved)
    }

    fn offset(&self, d: &Vector3<f64>) -> Vector3<f64> {
        match self.disturbance {
            Disturbance::TipOffset => *d,
            _ => Vector3::zeros(),
        }
    }

    /// The tip position and its Jacobians `(∂y/∂d, ∂y/∂u)` at `(d, u)`.
    ///
    /// # Errors
    /// [`ModelError::Solver`] for a failed solve or a singular shooting Jacobian.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{SVector, Vector3};
    /// use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
    /// let tip = CatheterTip::new(CatheterParams::default_catheter(), Disturbance::FieldBias);
    /// let u = SVector::from([0.05, 0.0, 0.01, 0.01]);
    /// let lin = tip.linearize_at(&Vector3::zeros(), &u, 0.0)?;
    /// // a field bias moves the tip like the field itself
    /// assert!((lin.wrt_disturbance - lin.wrt_controls.fixed_columns::<3>(1)).norm() < 1e-12);
    /// # Ok::<(), steer_framework::ModelError>(())
    /// ```
    pub fn linearize_at(
        &self,
        d: &Vector3<f64>,
        u: &SVector<f64, 4>,
        t: f64,
    ) -> Result<TipLinearization, ModelError> {
        let s = self.solve_at(d, u, t)?;
        let input = self.input(d, u);
        let j = tip_jacobian(&self.params, &input, &s).map_err(|e| solver_error(e, t))?;
        let ju = SMatrix::<f64, 3, 4>::from_fn(|r, c| {
            if c == 0 {
                j.position[(r, 3)]
            } else {
                j.position[(r, c - 1)]
            }
        });
        let jd = match self.disturbance {
            Disturbance::TipOffset => SMatrix::identity(),
            Disturbance::FieldBias => j.position_wrt_field(),
            Disturbance::TipForce => j.position_wrt_tip_force(),
        };
        Ok(TipLinearization {
            y: s.tip_position + self.offset(d),
            wrt_disturbance: jd,
            wrt_controls: ju,
        })
    }
}

impl<const NP: usize> Measurement<3, 4, NP, 3> for CatheterTip {
    fn outputs(&self) -> [Signal; 3] {
        [
            Signal::new("tip_x", "m"),
            Signal::new("tip_y", "m"),
            Signal::new("tip_z", "m"),
        ]
    }

    fn observe<D: Scalar>(
        &self,
        x: &SVector<D, 3>,
        u: &SVector<D, 4>,
        _p: &SVector<D, NP>,
        t: f64,
    ) -> Result<SVector<D, 3>, ModelError> {
        let (d0, u0) = (x.map(|v| v.re()), u.map(|v| v.re()));
        if D::NDERIV == 0 {
            let s = self.solve_at(&d0, &u0, t)?;
            return Ok((s.tip_position + self.offset(&d0)).map(D::from));
        }
        let TipLinearization {
            y: y0,
            wrt_disturbance: jd,
            wrt_controls: ju,
        } = self.linearize_at(&d0, &u0, t)?;
        let dd = x - d0.map(D::from);
        let du = u - u0.map(D::from);
        Ok(SVector::from_fn(|r, _| {
            let mut y = D::from(y0[r]);
            for c in 0..3 {
                y += dd[c] * jd[(r, c)];
            }
            for c in 0..4 {
                y += du[c] * ju[(r, c)];
            }
            y
        }))
    }
}
