//! Algorithm 4: any-time any-horizon observed control for linear systems. The control is the
//! superposition of a reactive infinite-horizon gain on the current error and an anticipatory
//! term from a forward pass over the reference alone (Theorems 3 and 4), so the pass may stop at
//! any step, even N = 0, and the result is never worse than the reactive LQR.

use nalgebra::{DMatrix, DVector, Dyn, SVector};
use steer_framework::DiscretePlant;

use steer_observers::inference::{Factor, correct};

use super::algorithms::InverseFreeGain;
use super::algorithms::solve_with;
use super::objective::stack;
use super::{Algorithm, Backend, ControlProblem, HorizonSettings, Objective, ObservedControlError};

/// The reactive gain and the linear model of Algorithm 4.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
/// use steer_observed_control::{AnyTimeController, ControlProblem, QuadraticTracking};
/// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
/// struct Integrator;
/// impl DiscretePlant<1, 1> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
/// }
/// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1])),
///     |_, _| DVector::from_vec(vec![0.0, 0.0]))?;
/// let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
/// let any = AnyTimeController::new(&problem, 10_000)?;
/// // N = 0: the reactive control pushes x = 1 back toward 0
/// assert!(any.control(&problem, &SVector::from([1.0]), &SVector::zeros(), 0.0, 0)?[0] < 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AnyTimeController<const NX: usize, const NU: usize> {
    /// `∂u₀[s]/∂χ₀` of the infinite-horizon problem (NU × η).
    reactive: DMatrix<f64>,
    /// Steps the reactive recursion took to converge.
    converged_after: usize,
}

impl<const NX: usize, const NU: usize> AnyTimeController<NX, NU> {
    /// Computes the reactive gain by running the data-independent recursion of Algorithm 3 with
    /// the sensitivity `∂χ_k⁻/∂χ₀` until its contribution falls below 1e-14 (at most
    /// `max_steps`). The plant must be linear (Φ is taken at the origin) and the objective's
    /// `H`, `R̀` constant.
    ///
    /// # Errors
    /// [`ObservedControlError`] for model failures, a singular innovation, or no convergence
    /// within `max_steps` (an unstabilizable system).
    pub fn new<P, O, const NP: usize>(
        problem: &ControlProblem<P, O, NX, NU, NP>,
        max_steps: usize,
    ) -> Result<Self, ObservedControlError>
    where
        P: DiscretePlant<NX, NU, NP>,
        O: Objective<NX, NU>,
    {
        let eta = NX + NU;
        let zero = DVector::zeros(eta);
        let (_, phi) = problem.predict(&zero, &SVector::zeros(), 0.0, 0)?;
        let q = &problem.process_sized::<Dyn>();
        let mut g = InverseFreeGain::<Dyn, NU>::new(q, NX);
        let mut p = q.clone();
        let mut sens = DMatrix::<f64>::identity(eta, eta);
        let mut reactive = DMatrix::zeros(NU, eta);
        reactive.view_mut((0, NX), (NU, NU)).fill_with_identity();
        let eye = DMatrix::<f64>::identity(eta, eta);
        for k in 0..=max_steps {
            if k > 0 {
                p = &phi * &p * phi.transpose() + q;
            }
            let m = problem.measure(&zero, k, 0.0)?;
            let factor = Factor {
                residual: m.residual,
                jacobian: m.sensitivity,
                noise: m.covariance,
            };
            // the covariance recursion is data-independent: the mean is not needed
            let mut mean = zero.clone();
            let c = correct(&mut mean, &mut p, &factor, None)
                .map_err(|source| ObservedControlError::Inference { step: k, source })?;
            let s = c.innovation.solve(&factor.jacobian).transpose();
            let h = &factor.jacobian;
            let term = g.advance((k > 0).then_some(&phi), &s, &c.gain, h).term;
            // r_k = z − H χ_k⁻ with ∂χ_k⁻/∂χ₀ = sens
            let contribution = -(&term * h * &sens);
            reactive += &contribution;
            let ikh = &eye - &c.gain * h;
            sens = &phi * &ikh * &sens;
            if k > 0 && contribution.norm() < 1e-14 * reactive.norm().max(1.0) {
                return Ok(Self {
                    reactive,
                    converged_after: k,
                });
            }
        }
        Err(ObservedControlError::Settings {
            name: "max_steps",
            why: format!(
                "the reactive gain did not converge in {max_steps} steps (is the system stabilizable?)"
            ),
        })
    }

    /// Steps the reactive recursion needed.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// # use steer_observed_control::{AnyTimeController, ControlProblem, QuadraticTracking};
    /// # use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// # struct Integrator;
    /// # impl DiscretePlant<1, 1> for Integrator {
    /// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    /// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    /// #     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    /// #         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// # }
    /// # let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1])),
    /// #     |_, _| DVector::from_vec(vec![0.0, 0.0]))?;
    /// # let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let any = AnyTimeController::new(&problem, 10_000)?;
    /// assert!(any.converged_after() > 0 && any.converged_after() < 10_000);
    /// assert!(AnyTimeController::new(&problem, 1).is_err()); // too few steps to converge
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn converged_after(&self) -> usize {
        self.converged_after
    }

    /// The reactive gain `∂u₀/∂χ₀` (NU × η).
    ///
    /// # Example
    /// The gain acts on `χ₀ = [x; u_last]`; for the integrator it pushes `x` back toward 0:
    /// ```
    /// # use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    /// # use steer_observed_control::{AnyTimeController, ControlProblem, QuadraticTracking};
    /// # use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
    /// # struct Integrator;
    /// # impl DiscretePlant<1, 1> for Integrator {
    /// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
    /// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
    /// #     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
    /// #         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
    /// # }
    /// # let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1])),
    /// #     |_, _| DVector::from_vec(vec![0.0, 0.0]))?;
    /// # let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
    /// let any = AnyTimeController::new(&problem, 10_000)?;
    /// let g = any.reactive_gain();
    /// assert_eq!(g.shape(), (1, 2));
    /// assert!(g[(0, 0)] < 0.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn reactive_gain(&self) -> &DMatrix<f64> {
        &self.reactive
    }

    /// The control for the current state and last control at time `t0`, with an anticipatory
    /// pass of `steps` horizon steps over the problem's reference (0: purely reactive).
    /// Requires the objective's `H₀ = I` (the quadratic mode with every component referenced).
    ///
    /// # Errors
    /// [`ObservedControlError`] for model failures or a singular innovation.
    pub fn control<P, O, const NP: usize>(
        &self,
        problem: &ControlProblem<P, O, NX, NU, NP>,
        x0: &SVector<f64, NX>,
        u_last: &SVector<f64, NU>,
        t0: f64,
        steps: usize,
    ) -> Result<SVector<f64, NU>, ObservedControlError>
    where
        P: DiscretePlant<NX, NU, NP>,
        O: Objective<NX, NU>,
    {
        let eta = NX + NU;
        let chi0 = stack::<NX, NU, Dyn>(x0, u_last);
        // z₀ as an augmented state: the residual at χ = 0 is z₀ (H₀ = I)
        let zero = DVector::zeros(eta);
        let z0 = problem.measure(&zero, 0, t0)?.residual;
        if z0.len() != eta {
            return Err(ObservedControlError::Settings {
                name: "objective",
                why: "Algorithm 4 needs H₀ = I (every state and control referenced)".into(),
            });
        }
        // the anticipatory pass is Algorithm 3 from χ₀⁻ = z₀ (Algorithm 4's loop): it returns
        // z₀,u + u_a
        let (zx, zu) = ControlProblem::<P, O, NX, NU, NP>::split(&z0);
        let anticipatory = solve_with(
            problem,
            &zx,
            &zu,
            t0,
            &[],
            &HorizonSettings::fixed(steps),
            Algorithm::Efficient,
            Backend::Ekf,
        )?
        .u;
        // u₀ = z₀,u + u_a + (∂u₀/∂χ₀)(χ₀ − z₀)
        let react = &self.reactive * (&chi0 - &z0);
        Ok(SVector::from_fn(|i, _| anticipatory[i] + react[i]))
    }
}
