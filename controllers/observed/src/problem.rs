//! The augmented model of observed control: plant, objective, control-rate weight.

use nalgebra::allocator::Allocator;
use nalgebra::{DMatrix, DefaultAllocator, Dim, OMatrix, OVector, SMatrix, SVector};
use steer_framework::{DiscretePlant, linearize};

use std::sync::Arc;

use super::linalg::spd_inverse;
use super::objective::stack;
use super::{Algorithm, Backend, ControlBounds, Objective, ObservedControlError};

/// A predictive-control problem: a discrete plant `x⁺ = F(x, u, p, t, Δt)`, an [`Objective`], the
/// step `Δt`, and the control-rate weight `R̃` (the paper's `R̃[lqr]`: the cost `‖u_k − u_{k−1}‖²_R̃`,
/// i.e. the controls' random-walk covariance `Q̀_u = R̃⁻¹` per step).
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
/// use steer_observed_control::{ControlProblem, QuadraticTracking};
/// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
/// struct Integrator; // x⁺ = x + Δt u
/// impl DiscretePlant<1, 1> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
/// }
/// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1])),
///     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
/// let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
/// assert_eq!(problem.dt(), 0.1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct ControlProblem<P, O, const NX: usize, const NU: usize, const NP: usize> {
    plant: P,
    params: SVector<f64, NP>,
    dt: f64,
    objective: O,
    /// `Q̀` (η × η): `diag(state_noise · I, R̃⁻¹)`.
    process: DMatrix<f64>,
    /// The objective of the last step of a horizon that runs to its end.
    terminal: Option<Terminal<NX, NU>>,
    /// Box bounds and rate limits of the applied control.
    bounds: ControlBounds<NU>,
    /// The algorithm and backend that solve the horizon (a valid pair, checked when set).
    algorithm: Algorithm,
    backend: Backend,
}

/// A terminal objective, shared by clones of the problem.
/// The augmented prediction `(χ⁻, Φ)` at dimension `A`.
pub(crate) type AugmentedPrediction<A> = (OVector<f64, A>, OMatrix<f64, A, A>);

#[derive(Clone)]
struct Terminal<const NX: usize, const NU: usize>(Arc<dyn Objective<NX, NU>>);

impl<const NX: usize, const NU: usize> std::fmt::Debug for Terminal<NX, NU> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Terminal(objective)")
    }
}

impl<P, O, const NX: usize, const NU: usize, const NP: usize> ControlProblem<P, O, NX, NU, NP>
where
    P: DiscretePlant<NX, NU, NP>,
    O: Objective<NX, NU>,
{
    /// A problem with the dynamics enforced exactly (no state process noise).
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] for `Δt ≤ 0`, non-finite parameters, or an `R̃` that is
    /// not symmetric positive definite (the paper's remark: it cannot be zero, but may be orders
    /// of magnitude below the other weights).
    pub fn new(
        plant: P,
        params: SVector<f64, NP>,
        dt: f64,
        objective: O,
        rate_weight: SMatrix<f64, NU, NU>,
    ) -> Result<Self, ObservedControlError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ObservedControlError::Settings {
                name: "dt",
                why: format!("the step must be finite and > 0, got {dt}"),
            });
        }
        if params.iter().any(|v| !v.is_finite()) {
            return Err(ObservedControlError::Settings {
                name: "params",
                why: "parameters must be finite".into(),
            });
        }
        let rw = DMatrix::from_column_slice(NU, NU, rate_weight.as_slice());
        let qu =
            spd_inverse(&rw, 0, "rate weight R̃").map_err(|_| ObservedControlError::Settings {
                name: "rate_weight",
                why: "the control-rate weight R̃ must be symmetric positive definite".into(),
            })?;
        let mut process = DMatrix::zeros(NX + NU, NX + NU);
        process.view_mut((NX, NX), (NU, NU)).copy_from(&qu);
        Ok(Self {
            plant,
            params,
            dt,
            objective,
            process,
            terminal: None,
            bounds: ControlBounds::none(),
            algorithm: Algorithm::default(),
            backend: Backend::default(),
        })
    }

    /// Chooses the algorithm and backend that solve the horizon (default Algorithm 3 with the
    /// EKF), checked as a pair when the problem is built, so a pair that cannot run
    /// (Algorithm 3 with the UKF) never reaches an update.
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] from [`super::check_pair`].
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// use steer_observed_control::{Algorithm, Backend, ControlProblem, QuadraticTracking};
    /// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// struct Integrator;
    /// impl DiscretePlant<1, 1> for Integrator {
    ///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    ///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    ///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    ///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// }
    /// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::identity(2, 2), |_, _| DVector::zeros(2))?;
    /// let p = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// assert!(p.with_solver(Algorithm::Efficient, Backend::unscented()).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_solver(
        mut self,
        algorithm: Algorithm,
        backend: Backend,
    ) -> Result<Self, ObservedControlError> {
        super::check_pair(algorithm, backend)?;
        self.algorithm = algorithm;
        self.backend = backend;
        Ok(self)
    }

    /// The algorithm and backend that solve the horizon.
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
    /// let problem = problem.with_solver(Algorithm::Naive, Backend::Ekf)?;
    /// assert_eq!(problem.solver(), (Algorithm::Naive, Backend::Ekf));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn solver(&self) -> (Algorithm, Backend) {
        (self.algorithm, self.backend)
    }

    /// Adds a terminal objective: at the last step of a horizon that runs to its
    /// `max_steps` (a fixed horizon, or an adaptive one that did not stop early) its
    /// pseudo-measurement replaces the stage objective's — the terminal cost of MPC.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// use steer_observed_control::{solve, ControlProblem, HorizonSettings, QuadraticTracking};
    /// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// #[derive(Clone)]
    /// struct Integrator;
    /// impl DiscretePlant<1, 1> for Integrator {
    ///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    ///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    ///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    ///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// }
    /// let weights = |w: f64| DMatrix::from_diagonal(&DVector::from_vec(vec![w, 0.1]));
    /// let goal = |_: usize, _: f64| DVector::from_vec(vec![1.0, 0.0]);
    /// let stage = QuadraticTracking::new(DMatrix::identity(2, 2), weights(1e-3), goal)?;
    /// let terminal = QuadraticTracking::new(DMatrix::identity(2, 2), weights(1e3), goal)?;
    /// let plain = ControlProblem::new(Integrator, SVector::zeros(), 0.1, stage.clone(), SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let with_end = plain.clone().with_terminal(terminal);
    /// let h = HorizonSettings::fixed(10);
    /// let u = |p: &ControlProblem<_, _, 1, 1, 0>| solve(p, &SVector::zeros(), &SVector::zeros(), 0.0, &[], &h)
    ///     .map(|s| s.u[0]);
    /// assert!(u(&with_end)? > 2.0 * u(&plain)?); // the heavy end weight pushes harder
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn with_terminal(mut self, objective: impl Objective<NX, NU> + 'static) -> Self {
        self.terminal = Some(Terminal(Arc::new(objective)));
        self
    }

    /// Sets the bounds and rate limits of the applied control (the receding-horizon controller
    /// projects onto them, decision 0009).
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] for a lower bound above an upper one, a NaN bound, or
    /// a negative or NaN rate.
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
    /// let problem = problem.with_bounds(ControlBounds::symmetric(SVector::from([0.5])))?;
    /// assert_eq!(problem.bounds().upper[0], 0.5);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_bounds(mut self, bounds: ControlBounds<NU>) -> Result<Self, ObservedControlError> {
        bounds.validate()?;
        self.bounds = bounds;
        Ok(self)
    }

    /// The bounds and rate limits of the applied control.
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
    /// assert!(problem.bounds().upper[0].is_infinite()); // none until set
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn bounds(&self) -> &ControlBounds<NU> {
        &self.bounds
    }

    /// Adds a state process noise `β⁻¹ I` (the paper's finite-β relaxation of the dynamics; the
    /// default 0 enforces them exactly).
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] unless `variance` is finite and ≥ 0.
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
    /// let relaxed = problem.with_state_noise(1e-9)?; // the dynamics as a soft constraint
    /// assert!(relaxed.clone().with_state_noise(-1.0).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_state_noise(mut self, variance: f64) -> Result<Self, ObservedControlError> {
        if !(variance.is_finite() && variance >= 0.0) {
            return Err(ObservedControlError::Settings {
                name: "state_noise",
                why: format!("the state process noise must be finite and ≥ 0, got {variance}"),
            });
        }
        for i in 0..NX {
            self.process[(i, i)] = variance;
        }
        Ok(self)
    }

    /// The step Δt, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The objective.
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
    /// // the pseudo-measurement at step 3 from x = 0, u = 0: the residual to the target x = 1
    /// let m = problem.objective().measure(3, 0.3, &SVector::<f64, 1>::zeros(), &SVector::<f64, 1>::zeros())?;
    /// assert_eq!(m.residual[0], 1.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn objective(&self) -> &O {
        &self.objective
    }

    /// The plant.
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
    /// assert_eq!(problem.plant(), &Integrator);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// Splits `χ` into `(x, u)`.
    pub(crate) fn split<A: Dim>(chi: &OVector<f64, A>) -> (SVector<f64, NX>, SVector<f64, NU>)
    where
        DefaultAllocator: Allocator<A>,
    {
        (
            chi.fixed_rows::<NX>(0).into_owned(),
            chi.fixed_rows::<NU>(NX).into_owned(),
        )
    }

    /// `Q̀` at the augmented dimension `A` (η × η).
    pub(crate) fn process_sized<A: Dim>(&self) -> OMatrix<f64, A, A>
    where
        DefaultAllocator: Allocator<A, A>,
    {
        let a = A::from_usize(NX + NU);
        OMatrix::from_fn_generic(a, a, |i, j| self.process[(i, j)])
    }

    /// The augmented prediction from step `k − 1` (time `t`): `χ⁻ = [F(x, u); u + drift]` and
    /// `Φ = [[A, B], [0, I]]`.
    pub(crate) fn predict<A: Dim>(
        &self,
        chi: &OVector<f64, A>,
        drift: &SVector<f64, NU>,
        t: f64,
        step: usize,
    ) -> Result<AugmentedPrediction<A>, ObservedControlError>
    where
        DefaultAllocator: Allocator<A> + Allocator<A, A>,
    {
        let (x, u) = Self::split(chi);
        let lin = linearize(&self.plant, &x, &u, &self.params, t, self.dt)
            .map_err(|source| ObservedControlError::Model { step, source })?;
        let a = A::from_usize(NX + NU);
        let mut phi = OMatrix::<f64, A, A>::identity_generic(a, a);
        phi.fixed_view_mut::<NX, NX>(0, 0).copy_from(&lin.a);
        phi.fixed_view_mut::<NX, NU>(0, NX).copy_from(&lin.b);
        Ok((stack(&lin.next, &(u + drift)), phi))
    }

    /// The augmented transition without Jacobians (sigma points).
    pub(crate) fn transition<A: Dim>(
        &self,
        chi: &OVector<f64, A>,
        drift: &SVector<f64, NU>,
        t: f64,
        step: usize,
    ) -> Result<OVector<f64, A>, ObservedControlError>
    where
        DefaultAllocator: Allocator<A>,
    {
        let (x, u) = Self::split(chi);
        let next = self
            .plant
            .transition(&x, &u, &self.params, t, self.dt)
            .map_err(|source| ObservedControlError::Model { step, source })?;
        Ok(stack(&next, &(u + drift)))
    }

    /// The objective's pseudo-measurement at step `k`.
    pub(crate) fn measure<A: Dim>(
        &self,
        chi: &OVector<f64, A>,
        k: usize,
        t: f64,
    ) -> Result<super::PseudoMeasurement, ObservedControlError>
    where
        DefaultAllocator: Allocator<A>,
    {
        self.measure_with(&self.objective, chi, k, t)
    }

    /// The pseudo-measurement at step `k`, the terminal objective's when `last` and one is set.
    pub(crate) fn measure_step<A: Dim>(
        &self,
        chi: &OVector<f64, A>,
        k: usize,
        t: f64,
        last: bool,
    ) -> Result<super::PseudoMeasurement, ObservedControlError>
    where
        DefaultAllocator: Allocator<A>,
    {
        match (&self.terminal, last) {
            (Some(Terminal(end)), true) => self.measure_with(end.as_ref(), chi, k, t),
            _ => self.measure(chi, k, t),
        }
    }

    fn measure_with<A: Dim>(
        &self,
        objective: &(impl Objective<NX, NU> + ?Sized),
        chi: &OVector<f64, A>,
        k: usize,
        t: f64,
    ) -> Result<super::PseudoMeasurement, ObservedControlError>
    where
        DefaultAllocator: Allocator<A>,
    {
        let (x, u) = Self::split(chi);
        let m = objective
            .measure(k, t, &x, &u)
            .map_err(|source| ObservedControlError::Model { step: k, source })?;
        let (mu, eta) = (m.residual.len(), NX + NU);
        if m.sensitivity.nrows() != mu
            || m.sensitivity.ncols() != eta
            || m.covariance.nrows() != mu
            || m.covariance.ncols() != mu
        {
            return Err(ObservedControlError::Settings {
                name: "objective",
                why: format!(
                    "pseudo-measurement sizes at step {k}: r {mu}, H {}×{} (want {mu}×{eta}), R̀ {}×{}",
                    m.sensitivity.nrows(),
                    m.sensitivity.ncols(),
                    m.covariance.nrows(),
                    m.covariance.ncols()
                ),
            });
        }
        Ok(m)
    }
}
