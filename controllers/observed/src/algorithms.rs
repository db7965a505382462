//! Algorithms 1–3 of observed control, with EKF and UKF backends and ρ/τ early termination.

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DMatrix, DefaultAllocator, Dim, Dyn, OMatrix, OVector, SMatrix, SVector};
use serde::Serialize;
use steer_framework::{DiscretePlant, Outcome};

use steer_observers::inference::{
    Belief, Factor, Moments, SigmaPoints, SigmaRule, check_definiteness, principal_square_root,
    rts_step, smoother_gain,
};

use super::linalg::finite;
use super::objective::stack;
use super::{ControlProblem, Objective, ObservedControlError};

/// Which observed-control algorithm runs the horizon.
///
/// # Example
/// ```
/// assert_eq!(steer_observed_control::Algorithm::default(), steer_observed_control::Algorithm::Efficient);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub enum Algorithm {
    /// Algorithm 1: filter forward, RTS smoother back (the whole smoothed plan; no early stop).
    Naive,
    /// Algorithm 2: one forward pass with the smoother-gain accumulator Γ (EKF or UKF backend).
    ForwardOnly,
    /// Algorithm 3: one forward pass with the inverse-free G and S (one SPD inverse per step;
    /// EKF backend). The default: the fastest and the best conditioned.
    #[default]
    Efficient,
}

/// How the filter propagates the augmented state.
///
/// # Example
/// ```
/// use steer_observed_control::Backend;
/// assert_eq!(Backend::default(), Backend::Ekf);
/// let ukf = Backend::unscented();
/// assert!(matches!(ukf, Backend::Ukf { alpha, .. } if alpha == 1.0));
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub enum Backend {
    /// Extended Kalman filter: `Φ = [[∂F/∂x, ∂F/∂u], [0, I]]` by automatic differentiation.
    #[default]
    Ekf,
    /// Unscented (sigma-point) prediction with the usual `(α, β, κ)`; the smoother gain is the
    /// sigma-point cross-covariance times `P⁻†` (Algorithms 1 and 2).
    Ukf {
        /// Spread α.
        alpha: f64,
        /// Prior-distribution parameter β (2 for Gaussians).
        beta: f64,
        /// Secondary scaling κ.
        kappa: f64,
    },
}

impl Backend {
    /// The core's sigma rule of the UKF backend (`None` for the EKF).
    pub(crate) fn sigma_rule(&self) -> Option<SigmaRule> {
        match *self {
            Self::Ekf => None,
            Self::Ukf { alpha, beta, kappa } => Some(SigmaRule::Unscented { alpha, beta, kappa }),
        }
    }

    /// The UKF with `α = 1, β = 2, κ = 0` (sigma points at `±√η` standard deviations).
    pub fn unscented() -> Self {
        Self::Ukf {
            alpha: 1.0,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

/// The most steps a horizon may have (each step holds a Kalman update's matrices: more would
/// fill memory long before it finished).
pub const MAX_HORIZON_STEPS: usize = 1_000_000;

/// The horizon: its maximum length and the early-termination thresholds (eqs 45–47, 59–60).
///
/// # Example
/// ```
/// let h = steer_observed_control::HorizonSettings::fixed(20);
/// assert_eq!((h.max_steps, h.tau_tolerance), (20, 0.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HorizonSettings {
    /// Maximum horizon N (steps after the current one).
    pub max_steps: usize,
    /// Minimum horizon before early termination is considered.
    pub min_steps: usize,
    /// δ₁ on `ρ_k` (the influence of step k on u₀); `f64::INFINITY` ignores ρ.
    pub rho_tolerance: f64,
    /// δ₂ on `τ_k` (the normalized change of the control covariance); 0 disables early stops.
    pub tau_tolerance: f64,
}

impl Default for HorizonSettings {
    /// Adaptive: up to 200 steps, stop once `τ ≤ 1e-7` (the paper recommends 1e-6 … 1e-8) and
    /// `ρ` is ignored.
    fn default() -> Self {
        Self {
            max_steps: 200,
            min_steps: 1,
            rho_tolerance: f64::INFINITY,
            tau_tolerance: 1e-7,
        }
    }
}

impl HorizonSettings {
    /// Checks the settings (the receding-horizon controller calls it when it is built, `solve`
    /// before it runs).
    ///
    /// # Errors
    /// [`ObservedControlError::Settings`] unless `min_steps ≤ max_steps`, δ₁ is not NaN and
    /// δ₂ is finite and ≥ 0.
    ///
    /// # Example
    /// ```
    /// use steer_observed_control::HorizonSettings;
    /// assert!(HorizonSettings { min_steps: 5, ..HorizonSettings::fixed(3) }.validate().is_err());
    /// assert!(HorizonSettings::default().validate().is_ok());
    /// ```
    pub fn validate(&self) -> Result<(), ObservedControlError> {
        if self.max_steps > MAX_HORIZON_STEPS {
            return Err(ObservedControlError::Settings {
                name: "horizon",
                why: format!(
                    "max_steps = {} is over the {MAX_HORIZON_STEPS} steps a horizon may have",
                    self.max_steps
                ),
            });
        }
        if self.min_steps > self.max_steps
            || self.rho_tolerance.is_nan()
            || !(self.tau_tolerance.is_finite() && self.tau_tolerance >= 0.0)
        {
            return Err(ObservedControlError::Settings {
                name: "horizon",
                why: format!(
                    "need min_steps ≤ max_steps, a δ₁ that is not NaN and a finite δ₂ ≥ 0, got {self:?}"
                ),
            });
        }
        Ok(())
    }

    /// A fixed horizon of `n` steps (no early termination).
    pub fn fixed(n: usize) -> Self {
        Self {
            max_steps: n,
            min_steps: n,
            rho_tolerance: 0.0,
            tau_tolerance: 0.0,
        }
    }
}

/// The result of one horizon solve.
///
/// # Example
/// A scalar integrator driven toward x = 1 by a horizon of 20 steps:
/// ```
/// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
/// use steer_framework::{DiscretePlant, ModelError, Outcome, Scalar, Signal};
/// use steer_observed_control::{solve, ControlProblem, HorizonSettings, QuadraticTracking};
/// struct Integrator;
/// impl DiscretePlant<1, 1> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
/// }
/// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1])),
///     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
/// let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
/// let s = solve(&problem, &SVector::zeros(), &SVector::zeros(), 0.0, &[], &HorizonSettings::fixed(20))?;
/// assert_eq!((s.steps, s.outcome), (20, Outcome::IterationLimit)); // a fixed horizon runs to its end
/// assert_eq!(s.plan.len(), 21); // u_0 … u_N
/// assert!(s.u[0] > 0.0 && s.control_variance.is_some_and(|v| v >= 0.0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Solution<const NU: usize> {
    /// The first control `u₀[s]`.
    pub u: SVector<f64, NU>,
    /// Horizon steps used (N).
    pub steps: usize,
    /// [`Outcome::Converged`] when ρ and τ stopped the pass before `max_steps` (the adaptive
    /// horizon found its length), [`Outcome::IterationLimit`] when it ran to `max_steps`.
    pub outcome: Outcome,
    /// The last `ρ_k` (none for Algorithm 1, which has no accumulator).
    pub rho: Option<f64>,
    /// The last `τ_k` (none for Algorithm 1).
    pub tau: Option<f64>,
    /// `tr P_uu,0[s]`, the remaining uncertainty of the first control (none for Algorithm 1).
    pub control_variance: Option<f64>,
    /// The planned controls `u_0 … u_N`: smoothed (Algorithm 1) or filtered (2, 3); the next
    /// solve's warm start.
    pub plan: Vec<SVector<f64, NU>>,
}

/// Solves the horizon from the current state `x0` and the last applied control `u_last` at time
/// `t0`. `drift[k − 1]` is added to the control's random walk from step k − 1 to k (the warm
/// start: the previous plan's increments; empty for none).
///
/// # Errors
/// [`ObservedControlError`] for model failures, singular innovation covariances, non-finite
/// values, or an invalid horizon. The algorithm and backend are the problem's
/// ([`ControlProblem::with_solver`]).
///
/// # Example
/// A scalar integrator `x⁺ = x + Δt u` driven toward x = 1:
/// ```
/// use nalgebra::{DMatrix, DVector, SMatrix, SVector};
/// use steer_observed_control::{solve, ControlProblem, HorizonSettings, QuadraticTracking};
/// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
/// struct Integrator;
/// impl DiscretePlant<1, 1> for Integrator {
///     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, _: &SVector<D, 0>, _: f64, dt: f64)
///         -> Result<SVector<D, 1>, ModelError> { Ok(x + u * D::from(dt)) }
/// }
/// let cost = QuadraticTracking::new(DMatrix::identity(2, 2), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1])),
///     |_, _| DVector::from_vec(vec![1.0, 0.0]))?;
/// let problem = ControlProblem::new(Integrator, SVector::zeros(), 0.1, cost, SMatrix::<f64, 1, 1>::from([[0.01]]))?;
/// let s = solve(&problem, &SVector::zeros(), &SVector::zeros(), 0.0, &[], &HorizonSettings::default())?;
/// assert!(s.u[0] > 0.0 && s.outcome.is_converged());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn solve<P, O, const NX: usize, const NU: usize, const NP: usize>(
    problem: &ControlProblem<P, O, NX, NU, NP>,
    x0: &SVector<f64, NX>,
    u_last: &SVector<f64, NU>,
    t0: f64,
    drift: &[SVector<f64, NU>],
    horizon: &HorizonSettings,
) -> Result<Solution<NU>, ObservedControlError>
where
    P: DiscretePlant<NX, NU, NP>,
    O: Objective<NX, NU>,
{
    let (algorithm, backend) = problem.solver();
    solve_with(problem, x0, u_last, t0, drift, horizon, algorithm, backend)
}

/// [`solve`] with an explicit algorithm and backend (Algorithm 4's anticipatory pass needs
/// Algorithm 3 with the EKF whatever the problem's choice).
pub(crate) fn solve_with<P, O, const NX: usize, const NU: usize, const NP: usize>(
    problem: &ControlProblem<P, O, NX, NU, NP>,
    x0: &SVector<f64, NX>,
    u_last: &SVector<f64, NU>,
    t0: f64,
    drift: &[SVector<f64, NU>],
    horizon: &HorizonSettings,
    algorithm: Algorithm,
    backend: Backend,
) -> Result<Solution<NU>, ObservedControlError>
where
    P: DiscretePlant<NX, NU, NP>,
    O: Objective<NX, NU>,
{
    horizon.validate()?;
    if x0.iter().chain(u_last.iter()).any(|v| !v.is_finite()) {
        return Err(ObservedControlError::NonFinite {
            step: 0,
            what: "current state or last control",
        });
    }
    let run = Run {
        x0,
        u_last,
        t0,
        drift,
        horizon,
        algorithm,
        backend,
    };
    // The augmented state `[x; u]` at a compile-time size where one is compiled (up to 16),
    // so that the horizon's products and factorizations run unrolled, with little allocation
    // (docs/performance.md);
    // only the arm of this problem's size is instantiated.
    macro_rules! sized {
        ($($n:literal)*) => {
            match Augmented::<NX, NU>::SIZE {
                $($n => solve_sized::<P, O, NX, NU, NP, Const<$n>>(problem, &run),)*
                _ => solve_sized::<P, O, NX, NU, NP, Dyn>(problem, &run),
            }
        };
    }
    sized!(2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

/// The size of the augmented state `[x; u]`, as an associated constant: matching on it lets the
/// compiler keep only the arm of one problem's size.
struct Augmented<const NX: usize, const NU: usize>;

impl<const NX: usize, const NU: usize> Augmented<NX, NU> {
    const SIZE: usize = NX + NU;
}

/// The inputs of one horizon solve.
struct Run<'a, const NX: usize, const NU: usize> {
    x0: &'a SVector<f64, NX>,
    u_last: &'a SVector<f64, NU>,
    t0: f64,
    drift: &'a [SVector<f64, NU>],
    horizon: &'a HorizonSettings,
    algorithm: Algorithm,
    backend: Backend,
}

/// [`solve_with`] with the augmented state at dimension `A` (`Const<{NX + NU}>` or `Dyn`).
fn solve_sized<P, O, const NX: usize, const NU: usize, const NP: usize, A>(
    problem: &ControlProblem<P, O, NX, NU, NP>,
    run: &Run<'_, NX, NU>,
) -> Result<Solution<NU>, ObservedControlError>
where
    P: DiscretePlant<NX, NU, NP>,
    O: Objective<NX, NU>,
    A: Dim,
    DefaultAllocator: AugmentedStorage<A, A, NU> + AugmentedStorage<A, Dyn, NU>,
{
    let Run {
        x0,
        u_last,
        t0,
        drift,
        horizon,
        algorithm,
        backend,
    } = *run;
    let eta = A::from_usize(NX + NU);
    let pass = Pass::<P, O, NX, NU, NP, A>::new(problem, backend, drift, t0, horizon.max_steps);
    let q = &pass.process;
    // k = 0: the current state, known exactly, and the last control with covariance R̃⁻¹
    let chi0 = stack::<NX, NU, A>(x0, u_last);
    let mut step = pass.update(chi0, q.clone(), None, 0)?;
    let select_u = {
        let mut s = OMatrix::<f64, Const<NU>, A>::zeros_generic(Const::<NU>, eta);
        s.fixed_view_mut::<NU, NU>(0, NX).fill_with_identity();
        s
    };
    let mut acc = match algorithm {
        Algorithm::Efficient => Accumulator::efficient(&select_u, q),
        Algorithm::ForwardOnly => Accumulator::forward_only(&select_u, q),
        Algorithm::Naive => Accumulator::Naive(Vec::new()),
    };
    let mut u0 = *u_last;
    acc.absorb(&mut u0, &step, true, 0)?;
    let mut plan = vec![split_u::<NX, NU, A>(&step.post.mean)];
    let mut terminated = false;
    let mut k = 0;
    while k < horizon.max_steps {
        k += 1;
        let next = pass.advance(&step, k)?;
        acc.absorb(&mut u0, &next, false, k)?;
        plan.push(split_u::<NX, NU, A>(&next.post.mean));
        let done = std::mem::replace(&mut step, next);
        if let Accumulator::Naive(steps) = &mut acc {
            // the backward pass needs every filtered step: keep it (moved, not copied)
            steps.push(done);
        }
        if let Some((rho, tau)) = acc.metrics()
            && k >= horizon.min_steps
            && rho <= horizon.rho_tolerance
            && tau <= horizon.tau_tolerance
        {
            terminated = k < horizon.max_steps;
            break;
        }
    }
    if let Accumulator::Naive(steps) = &mut acc {
        steps.push(step);
        let smoothed = rts(steps)?;
        u0 = split_u::<NX, NU, A>(&smoothed[0]);
        plan = smoothed.iter().map(split_u::<NX, NU, A>).collect();
    }
    if u0.iter().any(|v| !v.is_finite()) {
        return Err(ObservedControlError::NonFinite {
            step: k,
            what: "first control",
        });
    }
    let metrics = acc.metrics();
    Ok(Solution {
        u: u0,
        steps: k,
        outcome: if terminated {
            Outcome::Converged
        } else {
            Outcome::IterationLimit
        },
        rho: metrics.map(|m| m.0),
        tau: metrics.map(|m| m.1),
        control_variance: acc.control_variance(),
        plan,
    })
}

/// Rejects an algorithm × backend pair that cannot run (Algorithm 3 needs the EKF's Φ) and an
/// invalid sigma-point spread; [`ControlProblem::with_solver`] calls it when the problem is
/// built, so no bad pair reaches an update.
///
/// # Errors
/// [`ObservedControlError::Settings`] naming the problem.
///
/// # Example
/// ```
/// use steer_observed_control::{check_pair, Algorithm, Backend};
/// assert!(check_pair(Algorithm::Efficient, Backend::unscented()).is_err());
/// assert!(check_pair(Algorithm::ForwardOnly, Backend::unscented()).is_ok());
/// ```
pub fn check_pair(algorithm: Algorithm, backend: Backend) -> Result<(), ObservedControlError> {
    if algorithm == Algorithm::Efficient && backend != Backend::Ekf {
        return Err(ObservedControlError::Settings {
            name: "backend",
            why: "Algorithm 3 (Efficient) needs the EKF's Φ; use ForwardOnly or Naive with the UKF"
                .into(),
        });
    }
    if let Backend::Ukf { alpha, beta, kappa } = backend {
        SigmaRule::unscented(alpha, beta, kappa).map_err(|e| ObservedControlError::Settings {
            name: "backend",
            why: e.to_string(),
        })?;
    }
    Ok(())
}

/// The allocations the horizon's matrices need at augmented dimension `A` (`Const<η>` or `Dyn`)
/// with pseudo-measurements at `M` and `NU` controls, in one bound.
pub(crate) trait AugmentedStorage<A: Dim, M: Dim, const NU: usize>:
    Allocator<A>
    + Allocator<A, A>
    + Allocator<M>
    + Allocator<M, M>
    + Allocator<M, A>
    + Allocator<A, M>
    + Allocator<Const<NU>, A>
    + Allocator<A, Const<NU>>
    + Allocator<Const<NU>, M>
    + Allocator<M, Const<NU>>
{
}

impl<T, A: Dim, M: Dim, const NU: usize> AugmentedStorage<A, M, NU> for T where
    T: Allocator<A>
        + Allocator<A, A>
        + Allocator<M>
        + Allocator<M, M>
        + Allocator<M, A>
        + Allocator<A, M>
        + Allocator<Const<NU>, A>
        + Allocator<A, Const<NU>>
        + Allocator<Const<NU>, M>
        + Allocator<M, Const<NU>>
{
}

fn split_u<const NX: usize, const NU: usize, A: Dim>(chi: &OVector<f64, A>) -> SVector<f64, NU>
where
    DefaultAllocator: Allocator<A>,
{
    chi.fixed_rows::<NU>(NX).into_owned()
}

/// One filtered horizon step.
#[derive(Debug, Clone)]
struct Step<A: Dim>
where
    DefaultAllocator: Allocator<A>
        + Allocator<A, A>
        + Allocator<A, Dyn>
        + Allocator<Dyn, A>
        + Allocator<Dyn>
        + Allocator<Dyn, Dyn>,
{
    /// The predicted belief `(χ⁻, P⁻)`.
    prior: Belief<A>,
    /// The corrected belief.
    post: Belief<A>,
    /// The pseudo-measurement's terms, at the size they came in.
    terms: Terms<A>,
    /// `Φ_{k−1}` (EKF) of the prediction into this step.
    phi: Option<OMatrix<f64, A, A>>,
    /// `Cov(χ_{k−1}, χ_k⁻)` of the prediction into this step (the smoother gain's numerator).
    cross: Option<OMatrix<f64, A, A>>,
}

/// A step's pseudo-measurement terms: at the augmented state's size when µ = η (the quadratic
/// mode with `H = I`, the gradient mode, a full-rank SQP Hessian), else at run-time size µ.
/// Each step picks its own, so objectives whose µ changes (a terminal objective, the SQP mode's
/// rank) cost no second pass.
#[derive(Debug, Clone)]
enum Terms<A: Dim>
where
    DefaultAllocator: Allocator<A, A> + Allocator<A, Dyn> + Allocator<Dyn, A> + Allocator<A>,
{
    /// µ = η at a compile-time η.
    Augmented(MeasuredTerms<A, A>),
    /// Any other µ, or a run-time η.
    RunTime(MeasuredTerms<A, Dyn>),
}

/// `K` (η × µ), `H` (µ × η), `S = Hᵀ(HPHᵀ + R̀)⁻¹` (η × µ) and the residual of one step.
#[derive(Debug, Clone)]
struct MeasuredTerms<A: Dim, M: Dim>
where
    DefaultAllocator: Allocator<A, M> + Allocator<M, A> + Allocator<M>,
{
    gain: OMatrix<f64, A, M>,
    h: OMatrix<f64, M, A>,
    s: OMatrix<f64, A, M>,
    residual: OVector<f64, M>,
}

struct Pass<'a, P, O, const NX: usize, const NU: usize, const NP: usize, A: Dim>
where
    DefaultAllocator: Allocator<A, A>,
{
    problem: &'a ControlProblem<P, O, NX, NU, NP>,
    backend: Backend,
    drift: &'a [SVector<f64, NU>],
    t0: f64,
    /// The horizon's last step (where a terminal objective applies).
    last: usize,
    /// `Q̀` at the augmented dimension.
    process: OMatrix<f64, A, A>,
}

impl<'a, P, O, const NX: usize, const NU: usize, const NP: usize, A> Pass<'a, P, O, NX, NU, NP, A>
where
    P: DiscretePlant<NX, NU, NP>,
    O: Objective<NX, NU>,
    A: Dim,
    DefaultAllocator: AugmentedStorage<A, A, NU> + AugmentedStorage<A, Dyn, NU>,
{
    fn new(
        problem: &'a ControlProblem<P, O, NX, NU, NP>,
        backend: Backend,
        drift: &'a [SVector<f64, NU>],
        t0: f64,
        last: usize,
    ) -> Self {
        Self {
            problem,
            backend,
            drift,
            t0,
            last,
            process: problem.process_sized::<A>(),
        }
    }

    fn time(&self, k: usize) -> f64 {
        self.t0 + k as f64 * self.problem.dt()
    }

    /// Predicts from `prev` into step `k`, then updates with the objective.
    fn advance(&self, prev: &Step<A>, k: usize) -> Result<Step<A>, ObservedControlError> {
        let drift = self
            .drift
            .get(k - 1)
            .copied()
            .unwrap_or_else(SVector::zeros);
        let t = self.time(k - 1);
        let q = &self.process;
        let (prior, prior_cov, phi, cross) = match self.backend.sigma_rule() {
            None => {
                let (prior, phi) = self.problem.predict(&prev.post.mean, &drift, t, k)?;
                let cross = &prev.post.cov * phi.transpose();
                let cov = &phi * &cross + q;
                (prior, cov, Some(phi), cross)
            }
            Some(rule) => {
                let core = |source| ObservedControlError::Inference { step: k, source };
                // the principal square root: sigma points independent of the state order
                // (docs/decisions/0010 measures the cart-pole with both)
                let root =
                    principal_square_root(&prev.post.cov, "horizon covariance").map_err(core)?;
                let points =
                    SigmaPoints::from_square_root(&prev.post.mean, &root, rule).map_err(core)?;
                let images = points.images(|p| self.problem.transition(p, &drift, t, k))?;
                let moments = points.transform(&images).map_err(core)?;
                (moments.mean, moments.cov + q, None, moments.cross)
            }
        };
        if !finite(prior_cov.as_slice()) || prior.iter().any(|v| !v.is_finite()) {
            return Err(ObservedControlError::NonFinite {
                step: k,
                what: "prediction",
            });
        }
        check_definiteness(&prior_cov, "predicted covariance")
            .map_err(|source| ObservedControlError::Inference { step: k, source })?;
        let mut step = self.update(prior, prior_cov, phi, k)?;
        step.cross = Some(cross);
        Ok(step)
    }

    /// The measurement update of step `k` at the prior `(χ⁻, P⁻)`.
    fn update(
        &self,
        prior: OVector<f64, A>,
        prior_cov: OMatrix<f64, A, A>,
        phi: Option<OMatrix<f64, A, A>>,
        k: usize,
    ) -> Result<Step<A>, ObservedControlError> {
        let m = self
            .problem
            .measure_step(&prior, k, self.time(k), k == self.last)?;
        let mut post = Belief {
            mean: prior.clone(),
            cov: prior_cov.clone(),
        };
        let terms = if A::try_to_usize() == Some(m.residual.len()) {
            Terms::Augmented(correct_with::<A, A>(&mut post, &m, k)?)
        } else {
            Terms::RunTime(correct_with::<A, Dyn>(&mut post, &m, k)?)
        };
        Ok(Step {
            prior: Belief {
                mean: prior,
                cov: prior_cov,
            },
            post,
            terms,
            phi,
            cross: None,
        })
    }
}

/// Corrects `post` with the pseudo-measurement `m` of step `k` at measurement dimension `M`
/// (`A` only when µ = η), and returns the terms the accumulators fold.
fn correct_with<A: Dim, M: Dim>(
    post: &mut Belief<A>,
    m: &super::PseudoMeasurement,
    k: usize,
) -> Result<MeasuredTerms<A, M>, ObservedControlError>
where
    DefaultAllocator: Allocator<A>
        + Allocator<A, A>
        + Allocator<M>
        + Allocator<M, M>
        + Allocator<M, A>
        + Allocator<A, M>,
{
    let (mu, eta) = (M::from_usize(m.residual.len()), post.mean.shape_generic().0);
    let factor = Factor::<A, M> {
        residual: OVector::from_fn_generic(mu, Const::<1>, |i, _| m.residual[i]),
        jacobian: OMatrix::from_fn_generic(mu, eta, |i, j| m.sensitivity[(i, j)]),
        noise: OMatrix::from_fn_generic(mu, mu, |i, j| m.covariance[(i, j)]),
    };
    let c = post
        .correct::<M>(&factor, None)
        .map_err(|source| ObservedControlError::Inference { step: k, source })?;
    // S = Hᵀ (H P Hᵀ + R̀)⁻¹
    let s: OMatrix<f64, A, M> = c.innovation.solve(&factor.jacobian).transpose();
    Ok(MeasuredTerms {
        gain: c.gain,
        h: factor.jacobian,
        s,
        residual: factor.residual,
    })
}

/// Algorithm 3's inverse-free gain accumulator `G` (NU × η), eqs 54b–54d: `G₋₁ = [0 I] Q̀`,
/// `G_k = G_{k−1} Φ_{k−1}ᵀ (I − K_k H_k)ᵀ` with `Φ₋₁ = I`.
#[derive(Debug, Clone)]
pub(crate) struct InverseFreeGain<A: Dim, const NU: usize>
where
    DefaultAllocator: Allocator<Const<NU>, A>,
{
    g: OMatrix<f64, Const<NU>, A>,
}

/// One step folded into [`InverseFreeGain`]: `term = G_{k−1} Φ_{k−1}ᵀ S_k` (u₀ gains `term r_k`,
/// eq 53) and `psi = term H_k Φ_{k−1} G_{k−1}ᵀ` (the decrease of `P₀[s]`, eq 58).
pub(crate) struct GainStep<M: Dim, const NU: usize>
where
    DefaultAllocator: Allocator<Const<NU>, M>,
{
    pub(crate) term: OMatrix<f64, Const<NU>, M>,
    pub(crate) psi: SMatrix<f64, NU, NU>,
}

impl<A: Dim, const NU: usize> InverseFreeGain<A, NU>
where
    DefaultAllocator: Allocator<Const<NU>, A> + Allocator<A, A> + Allocator<A, Const<NU>>,
{
    /// `G₋₁ = [0 I] Q̀`: the control rows of the augmented process noise (NX states first).
    pub(crate) fn new(q: &OMatrix<f64, A, A>, nx: usize) -> Self {
        Self {
            g: q.fixed_rows::<NU>(nx).into_owned(),
        }
    }

    /// Folds step k with its `Φ_{k−1}` (`None` at k = 0: the identity), `S_k`, `K_k` and `H_k`,
    /// and advances `G` to `G_k`.
    pub(crate) fn advance<M: Dim>(
        &mut self,
        phi: Option<&OMatrix<f64, A, A>>,
        s: &OMatrix<f64, A, M>,
        gain: &OMatrix<f64, A, M>,
        h: &OMatrix<f64, M, A>,
    ) -> GainStep<M, NU>
    where
        DefaultAllocator: Allocator<A, M> + Allocator<M, A> + Allocator<Const<NU>, M>,
    {
        let g_phi = match phi {
            Some(phi) => &self.g * phi.transpose(),
            None => self.g.clone(),
        };
        let term = &g_phi * s;
        let psi = &term * h * g_phi.transpose();
        let (eta, _) = gain.shape_generic();
        let ikh_t = (OMatrix::<f64, A, A>::identity_generic(eta, eta) - gain * h).transpose();
        self.g = g_phi * ikh_t;
        GainStep { term, psi }
    }

    /// [`Self::advance`] with one step's terms: `u₀`'s increment `term r_k`, `psi` and ρ, the
    /// spectral norm of `term`.
    fn fold<M: Dim>(
        &mut self,
        phi: Option<&OMatrix<f64, A, A>>,
        t: &MeasuredTerms<A, M>,
    ) -> (SVector<f64, NU>, SMatrix<f64, NU, NU>, f64)
    where
        DefaultAllocator: Allocator<A, M>
            + Allocator<M, A>
            + Allocator<M>
            + Allocator<Const<NU>, M>
            + Allocator<M, Const<NU>>,
    {
        let GainStep { term, psi } = self.advance::<M>(phi, &t.s, &t.gain, &t.h);
        let du: SVector<f64, NU> = &term * &t.residual;
        (du, psi, spectral_norm::<M, NU>(&term))
    }
}

enum Accumulator<A: Dim, const NU: usize>
where
    DefaultAllocator: AugmentedStorage<A, A, NU> + AugmentedStorage<A, Dyn, NU>,
{
    /// Algorithm 3: `G`, `tr P₀[s]`, and the last metrics.
    Efficient {
        g: InverseFreeGain<A, NU>,
        trace: f64,
        rho: f64,
        tau: f64,
    },
    /// Algorithm 2: `Γ`, `P_uu,0[s]`, and the last metrics.
    ForwardOnly {
        gamma: OMatrix<f64, Const<NU>, A>,
        puu: SMatrix<f64, NU, NU>,
        rho: f64,
        tau: f64,
    },
    /// Algorithm 1: every step, for the backward pass.
    Naive(Vec<Step<A>>),
}

/// The largest singular value of an `NU`-row matrix: the square root of the largest eigenvalue
/// of its `NU × NU` Gram matrix `M Mᵀ` (no decomposition of `M` itself).
fn spectral_norm<C: Dim, const NU: usize>(m: &OMatrix<f64, Const<NU>, C>) -> f64
where
    DefaultAllocator: Allocator<Const<NU>, C> + Allocator<C, Const<NU>>,
{
    // scaled by the largest entry, so that the squares neither overflow nor underflow
    let scale = m.amax();
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    let m = m / scale;
    let gram: SMatrix<f64, NU, NU> = &m * m.transpose();
    let largest = if NU == 1 {
        gram[(0, 0)]
    } else {
        DMatrix::from_column_slice(NU, NU, gram.as_slice())
            .symmetric_eigenvalues()
            .iter()
            .fold(0.0_f64, |a, b| a.max(*b))
    };
    scale * largest.max(0.0).sqrt()
}

impl<A: Dim, const NU: usize> Accumulator<A, NU>
where
    DefaultAllocator: AugmentedStorage<A, A, NU> + AugmentedStorage<A, Dyn, NU>,
{
    fn efficient(select_u: &OMatrix<f64, Const<NU>, A>, q: &OMatrix<f64, A, A>) -> Self {
        Self::Efficient {
            trace: (select_u * q * select_u.transpose()).trace(),
            g: InverseFreeGain::new(q, select_u.ncols() - NU),
            rho: f64::NAN,
            tau: f64::NAN,
        }
    }

    fn forward_only(select_u: &OMatrix<f64, Const<NU>, A>, q: &OMatrix<f64, A, A>) -> Self {
        Self::ForwardOnly {
            gamma: select_u.clone(),
            puu: select_u * q * select_u.transpose(),
            rho: f64::NAN,
            tau: f64::NAN,
        }
    }

    /// Folds step `k` (`first`: k = 0) into `u₀[s]` (Algorithm 1 keeps its steps in `solve`).
    fn absorb(
        &mut self,
        u0: &mut SVector<f64, NU>,
        step: &Step<A>,
        first: bool,
        k: usize,
    ) -> Result<(), ObservedControlError> {
        match self {
            Self::Efficient { g, trace, rho, tau } => {
                if step.phi.is_none() && !first {
                    return Err(ObservedControlError::Settings {
                        name: "backend",
                        why: "Algorithm 3 needs Φ".into(),
                    });
                }
                let (du, psi, norm) = match &step.terms {
                    Terms::Augmented(t) => g.fold::<A>(step.phi.as_ref(), t),
                    Terms::RunTime(t) => g.fold::<Dyn>(step.phi.as_ref(), t),
                };
                *u0 += du;
                *trace -= psi.trace();
                *rho = norm;
                *tau = psi.trace() / *trace;
            }
            Self::ForwardOnly {
                gamma,
                puu,
                rho,
                tau,
            } => {
                if let Some(cross) = &step.cross {
                    let (l, _) = smoother_gain(cross, &step.prior.cov)
                        .map_err(|source| ObservedControlError::Inference { step: k, source })?;
                    *gamma = &*gamma * l;
                }
                *u0 += &*gamma * (&step.post.mean - &step.prior.mean);
                let dp: SMatrix<f64, NU, NU> =
                    &*gamma * (&step.prior.cov - &step.post.cov) * gamma.transpose();
                *puu -= &dp;
                *rho = match &step.terms {
                    Terms::Augmented(t) => spectral_norm::<A, NU>(&(&*gamma * &t.gain)),
                    Terms::RunTime(t) => spectral_norm::<Dyn, NU>(&(&*gamma * &t.gain)),
                };
                *tau = dp.trace() / puu.trace();
            }
            Self::Naive(_) => {}
        }
        Ok(())
    }

    fn metrics(&self) -> Option<(f64, f64)> {
        match self {
            Self::Efficient { rho, tau, .. } | Self::ForwardOnly { rho, tau, .. } => {
                Some((*rho, *tau))
            }
            Self::Naive(_) => None,
        }
    }

    fn control_variance(&self) -> Option<f64> {
        match self {
            Self::Efficient { trace, .. } => Some(*trace),
            Self::ForwardOnly { puu, .. } => Some(puu.trace()),
            Self::Naive(_) => None,
        }
    }
}

/// The RTS backward pass over the filtered steps (Algorithm 1): the smoothed means, by the
/// core's RTS step.
fn rts<A: Dim>(steps: &[Step<A>]) -> Result<Vec<OVector<f64, A>>, ObservedControlError>
where
    DefaultAllocator: Allocator<A>
        + Allocator<A, A>
        + Allocator<A, Dyn>
        + Allocator<Dyn, A>
        + Allocator<Dyn>
        + Allocator<Dyn, Dyn>,
{
    let n = steps.len();
    let Some(last) = steps.last() else {
        return Ok(Vec::new());
    };
    let mut means = vec![last.post.mean.clone(); n];
    let mut cov = last.post.cov.clone();
    for k in (0..n - 1).rev() {
        let next = &steps[k + 1];
        let cross = next.cross.as_ref().ok_or(ObservedControlError::Singular {
            step: k,
            what: "smoother gain",
        })?;
        let step = rts_step(
            steps[k].post.moments(),
            next.prior.moments(),
            cross,
            Moments {
                mean: &means[k + 1],
                cov: &cov,
            },
        )
        .map_err(|source| ObservedControlError::Inference { step: k, source })?;
        means[k] = step.mean;
        cov = step.cov;
    }
    Ok(means)
}
