//! The receding-horizon loop: warm start from the previous plan, bounds and rate limits.

use nalgebra::SVector;
use serde::Serialize;
use steer_framework::DiscretePlant;

use super::{
    Algorithm, Backend, ControlProblem, HorizonSettings, Objective, ObservedControlError, Solution,
    solve,
};

/// Box bounds and a rate limit on the applied control (decision 0009: enforced by projection of
/// the solved control; for a box with a diagonal metric the QP projection is the clamp).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// let b = steer_observed_control::ControlBounds::symmetric(SVector::<f64, 1>::from([5.0]));
/// assert_eq!(b.project(&SVector::from([7.0]), &SVector::zeros(), 0.1).0[0], 5.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControlBounds<const NU: usize> {
    /// Lower bound per component.
    pub lower: SVector<f64, NU>,
    /// Upper bound per component.
    pub upper: SVector<f64, NU>,
    /// Maximum rate |du/dt| per component (per second); infinite for none.
    pub rate: SVector<f64, NU>,
}

impl<const NU: usize> ControlBounds<NU> {
    /// No bounds.
    ///
    /// # Example
    /// ```
    /// let b = steer_observed_control::ControlBounds::<2>::none();
    /// assert!(b.upper[0].is_infinite());
    /// ```
    pub fn none() -> Self {
        Self {
            lower: SVector::repeat(f64::NEG_INFINITY),
            upper: SVector::repeat(f64::INFINITY),
            rate: SVector::repeat(f64::INFINITY),
        }
    }

    /// `|u_i| ≤ limit_i`, no rate limit.
    pub fn symmetric(limit: SVector<f64, NU>) -> Self {
        Self {
            lower: -limit,
            upper: limit,
            rate: SVector::repeat(f64::INFINITY),
        }
    }

    /// Checks the bounds: `lower ≤ upper`, no NaN, rates ≥ 0.
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] naming the component.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_observed_control::ControlBounds;
    /// assert!(ControlBounds::symmetric(SVector::<f64, 1>::from([-1.0])).validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), ObservedControlError> {
        for i in 0..NU {
            let (lo, hi, rate) = (self.lower[i], self.upper[i], self.rate[i]);
            if lo.is_nan() || hi.is_nan() || lo > hi || rate.is_nan() || rate < 0.0 {
                return Err(ObservedControlError::Settings {
                    name: "bounds",
                    why: format!(
                        "control {i}: need lower ≤ upper and a rate ≥ 0, got [{lo}, {hi}] at {rate}/s"
                    ),
                });
            }
        }
        Ok(())
    }

    /// Projects `u` onto the bounds and onto `|u − u_last| ≤ rate Δt`; returns the projection and
    /// whether it moved `u`.
    pub fn project(
        &self,
        u: &SVector<f64, NU>,
        u_last: &SVector<f64, NU>,
        dt: f64,
    ) -> (SVector<f64, NU>, bool) {
        let mut out = *u;
        for i in 0..NU {
            let step = self.rate[i] * dt;
            let (lo, hi) = (
                self.lower[i].max(u_last[i] - step),
                self.upper[i].min(u_last[i] + step),
            );
            // an infeasible intersection (u_last outside the box) keeps the box
            let (lo, hi) = if lo <= hi {
                (lo, hi)
            } else {
                (self.lower[i], self.upper[i])
            };
            out[i] = u[i].clamp(lo, hi);
        }
        (out, out != *u)
    }
}

/// One receding-horizon update.
///
/// # Example
/// The first step toward x = 1 wants more than the bound of 0.5 m/s, so it is projected:
/// ```
/// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
/// use steer_observed_control::{ControlBounds, ControlProblem, ObservedController, QuadraticTracking};
/// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
/// struct Integrator;
/// impl DiscretePlant<1, 1> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
/// }
/// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01])),
///     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
/// let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?
///     .with_bounds(ControlBounds::symmetric(SVector::from([0.5])))?;
/// let up = ObservedController::new(problem, SVector::zeros()).update(&SVector::zeros(), 0.0)?;
/// assert!(up.limited && up.unconstrained[0] > 0.5 && up.u[0] == 0.5);
/// assert_eq!(up.solution.u, up.unconstrained);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControlUpdate<const NU: usize> {
    /// The control to apply (projected).
    pub u: SVector<f64, NU>,
    /// The solver's unprojected first control.
    pub unconstrained: SVector<f64, NU>,
    /// Whether the bounds or the rate limit moved it.
    pub limited: bool,
    /// The horizon solve.
    pub solution: Solution<NU>,
}

/// Receding-horizon observed control: solve, apply the first control, shift the plan.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
/// use steer_observed_control::{ControlBounds, ControlProblem, ObservedController, QuadraticTracking};
/// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
/// struct Integrator;
/// impl DiscretePlant<1, 1> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
/// }
/// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01])),
///     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
/// let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?
///     .with_bounds(ControlBounds::symmetric(SVector::from([0.5])))?;
/// let mut ctl = ObservedController::new(problem, SVector::zeros());
/// let mut x = SVector::<f64, 1>::zeros();
/// for k in 0..100 {
///     let up = ctl.update(&x, k as f64 * 0.1)?;
///     assert!(up.u[0].abs() <= 0.5);
///     x += up.u * 0.1;
/// }
/// assert!((x[0] - 1.0).abs() < 0.05);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct ObservedController<P, O, const NX: usize, const NU: usize, const NP: usize> {
    problem: ControlProblem<P, O, NX, NU, NP>,
    horizon: HorizonSettings,
    warm_start: bool,
    u_last: SVector<f64, NU>,
    plan: Vec<SVector<f64, NU>>,
}

impl<P, O, const NX: usize, const NU: usize, const NP: usize> ObservedController<P, O, NX, NU, NP>
where
    P: DiscretePlant<NX, NU, NP>,
    O: Objective<NX, NU>,
{
    /// A controller with the default horizon, Algorithm 3, the EKF, no bounds, and no warm start
    /// (decision 0009: the shifted plan as the controls' drift destabilized the cart-pole).
    pub fn new(problem: ControlProblem<P, O, NX, NU, NP>, u_initial: SVector<f64, NU>) -> Self {
        Self {
            problem,
            horizon: HorizonSettings::default(),
            warm_start: false,
            u_last: u_initial,
            plan: Vec::new(),
        }
    }

    /// Sets the horizon, validated ([`HorizonSettings::validate`]).
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] for an invalid horizon.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// # use steer_observed_control::*;
    /// # use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// # #[derive(Debug, Clone, PartialEq)]
    /// # struct Integrator;
    /// # impl DiscretePlant<1, 1> for Integrator {
    /// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    /// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    /// #     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    /// #         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// # }
    /// # let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01])),
    /// #     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
    /// # let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let ctl = ObservedController::new(problem, SVector::zeros()).with_horizon(HorizonSettings::fixed(20))?;
    /// let mut ctl = ctl;
    /// assert_eq!(ctl.update(&SVector::zeros(), 0.0)?.solution.steps, 20); // a fixed horizon runs to its end
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_horizon(mut self, horizon: HorizonSettings) -> Result<Self, ObservedControlError> {
        horizon.validate()?;
        self.horizon = horizon;
        Ok(self)
    }

    /// Sets the algorithm and backend of the controller's problem
    /// ([`ControlProblem::with_solver`], checked as a pair). The problem is the one place for
    /// them: set them there before building the controller.
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] for a pair that cannot run (Algorithm 3 with the UKF)
    /// or an invalid sigma-point spread.
    ///
    /// Deprecated: [`ControlProblem::with_solver`] sets the same pair, and its example shows it.
    #[deprecated(note = "set the solver on the problem: `ControlProblem::with_solver`")]
    pub fn with_algorithm(
        mut self,
        algorithm: Algorithm,
        backend: Backend,
    ) -> Result<Self, ObservedControlError> {
        self.problem = self.problem.with_solver(algorithm, backend)?;
        Ok(self)
    }

    /// Sets the bounds and rate limits (stored in the problem, [`ControlProblem::with_bounds`],
    /// the one place for them: set them there before building the controller).
    ///
    /// # Errors
    /// As [`ControlProblem::with_bounds`].
    #[deprecated(note = "set the bounds on the problem: `ControlProblem::with_bounds`")]
    pub fn with_bounds(mut self, bounds: ControlBounds<NU>) -> Result<Self, ObservedControlError> {
        self.problem = self.problem.with_bounds(bounds)?;
        Ok(self)
    }

    /// Turns the warm start (the previous plan's increments as the controls' drift) on or off
    /// (default off).
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// # use steer_observed_control::*;
    /// # use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// # #[derive(Debug, Clone, PartialEq)]
    /// # struct Integrator;
    /// # impl DiscretePlant<1, 1> for Integrator {
    /// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    /// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    /// #     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    /// #         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// # }
    /// # let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01])),
    /// #     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
    /// # let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let mut ctl = ObservedController::new(problem, SVector::zeros()).with_warm_start(true);
    /// let first = ctl.update(&SVector::zeros(), 0.0)?;
    /// assert!(first.u[0] > 0.0); // toward the target at 1
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_warm_start(mut self, on: bool) -> Self {
        self.warm_start = on;
        self
    }

    /// The problem.
    pub fn problem(&self) -> &ControlProblem<P, O, NX, NU, NP> {
        &self.problem
    }

    /// Mutable access to the problem (e.g. to move a reference or a disturbance estimate).
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// # use steer_observed_control::*;
    /// # use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// # #[derive(Debug, Clone, PartialEq)]
    /// # struct Integrator;
    /// # impl DiscretePlant<1, 1> for Integrator {
    /// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    /// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    /// #     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    /// #         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// # }
    /// # let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01])),
    /// #     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
    /// # let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let mut ctl = ObservedController::new(problem, SVector::zeros());
    /// let bounded = ctl.problem().clone().with_bounds(ControlBounds::symmetric(SVector::from([0.1])))?;
    /// *ctl.problem_mut() = bounded; // e.g. a new limit between updates
    /// assert!(ctl.update(&SVector::zeros(), 0.0)?.u[0] <= 0.1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn problem_mut(&mut self) -> &mut ControlProblem<P, O, NX, NU, NP> {
        &mut self.problem
    }

    /// The last applied control.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// # use steer_observed_control::*;
    /// # use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// # #[derive(Debug, Clone, PartialEq)]
    /// # struct Integrator;
    /// # impl DiscretePlant<1, 1> for Integrator {
    /// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    /// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    /// #     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    /// #         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// # }
    /// # let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01])),
    /// #     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
    /// # let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let mut ctl = ObservedController::new(problem, SVector::from([0.2]));
    /// assert_eq!(ctl.last_control()[0], 0.2);
    /// let up = ctl.update(&SVector::zeros(), 0.0)?;
    /// assert_eq!(ctl.last_control(), &up.u);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn last_control(&self) -> &SVector<f64, NU> {
        &self.u_last
    }

    /// Solves from the estimated state `x` at time `t` and returns the control to apply now.
    ///
    /// # Errors
    /// [`ObservedControlError`] from the solve; the controller's state is unchanged then.
    pub fn update(
        &mut self,
        x: &SVector<f64, NX>,
        t: f64,
    ) -> Result<ControlUpdate<NU>, ObservedControlError> {
        // the previous plan shifted by one step: its increments from the new first control
        let drift: Vec<SVector<f64, NU>> = if self.warm_start && self.plan.len() > 2 {
            self.plan[1..].windows(2).map(|w| w[1] - w[0]).collect()
        } else {
            Vec::new()
        };
        let solution = solve(&self.problem, x, &self.u_last, t, &drift, &self.horizon)?;
        let (u, limited) =
            self.problem
                .bounds()
                .project(&solution.u, &self.u_last, self.problem.dt());
        self.u_last = u;
        self.plan = solution.plan.clone();
        Ok(ControlUpdate {
            u,
            unconstrained: solution.u,
            limited,
            solution,
        })
    }
}

/// Bounds by reparametrization: the plant sees `u = ū ⊙ tanh(v ⊘ ū)` of the controller's
/// unbounded variable `v`, so every control in the horizon — not only the applied one — stays
/// inside `|u_i| < ū_i`, and the Jacobians stay smooth (decision 0009). Apply
/// [`SmoothBounds::applied`] to the controller's output.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_observed_control::SmoothBounds;
/// let b = SmoothBounds { plant: (), limit: SVector::<f64, 1>::from([5.0]) };
/// assert!((b.applied(&SVector::from([1e3]))[0] - 5.0).abs() < 1e-12);
/// assert!((b.applied(&SVector::from([0.01]))[0] - 0.01).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothBounds<P, const NU: usize> {
    /// The plant.
    pub plant: P,
    /// The bound ū per component (> 0).
    pub limit: SVector<f64, NU>,
}

impl<P, const NU: usize> SmoothBounds<P, NU> {
    /// The physical control for the controller's variable `v`.
    pub fn applied(&self, v: &SVector<f64, NU>) -> SVector<f64, NU> {
        v.zip_map(&self.limit, |v, l| l * (v / l).tanh())
    }
}

impl<P, const NX: usize, const NU: usize, const NP: usize> DiscretePlant<NX, NU, NP>
    for SmoothBounds<P, NU>
where
    P: DiscretePlant<NX, NU, NP>,
{
    fn states(&self) -> [steer_framework::Signal; NX] {
        self.plant.states()
    }

    fn inputs(&self) -> [steer_framework::Signal; NU] {
        self.plant.inputs()
    }

    fn parameters(&self) -> [steer_framework::Signal; NP] {
        self.plant.parameters()
    }

    fn transition<D: steer_framework::Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, NX>, steer_framework::ModelError> {
        if self.limit.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(steer_framework::ModelError::InvalidParameter {
                name: "limit",
                value: self.limit.min(),
                why: "smooth bounds must be finite and > 0",
            });
        }
        // tanh(z) = sign(z) (1 − e^{−2|z|}) / (1 + e^{−2|z|}): finite with its derivative for any
        // |z| (the dual-number sinh/cosh form overflows to NaN past |z| ≈ 355)
        let bounded = SVector::<D, NU>::from_fn(|i, _| {
            let l = self.limit[i];
            let z = u[i] / l;
            let sign = if z.re() < 0.0 { -1.0 } else { 1.0 };
            let e = (z * (-2.0 * sign)).exp();
            (D::one() - e) / (D::one() + e) * (sign * l)
        });
        self.plant.transition(x, &bounded, p, t, dt)
    }
}
