//! Observed-control studies: the paper's mass-spring-damper (§IV-A) and cart-pole swing-up
//! (§IV-D), shared by the examples, the scenario tests and the benches.

use nalgebra::{SMatrix, SVector};
use serde::Serialize;
use steer_framework::{Discretized, ModelError, Plant, Rk4, Scalar, Signal, Substeps};
use steer_observed_control::{
    Algorithm, Backend, ControlBounds, ControlProblem, GradientDescent, HorizonSettings,
    ObservedController, SmoothBounds, StageCost,
};

use steer_framework::Stamped;
use steer_runner::{BoxError, ClosedLoop, LogEntry, RunSettings, Runner, SampledPlant, Shared};

use super::StudyError;

/// The cart-pole of the paper's §IV-D: point mass at the end of a weightless rod, θ from the
/// upright (counter-clockwise positive; the tip is at `(x − l sin θ, l cos θ)`), equations from the
/// Lagrangian with viscous damping on the cart and the joint. State `(x, v, θ, ω)`, input the cart
/// force F (N).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_apps::observed::CartPole;
/// use steer_framework::Plant;
/// // hanging at rest is an equilibrium
/// let d = CartPole::default().derivative(&SVector::from([0.0, 0.0, std::f64::consts::PI, 0.0]), &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert!(d.norm() < 1e-12);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CartPole {
    /// Cart mass m_c, kg.
    pub cart_mass: f64,
    /// Pole (end) mass m_p, kg.
    pub pole_mass: f64,
    /// Pole length l, m.
    pub length: f64,
    /// Cart damping d_v, N·s/m.
    pub cart_damping: f64,
    /// Joint damping d_ω, N·m·s/rad.
    pub joint_damping: f64,
    /// Gravity g, m/s².
    pub gravity: f64,
}

impl Default for CartPole {
    /// The paper's parameters: m_c = 0.25 kg, m_p = 0.2 kg, l = 0.45 m, d_v = 0.05 N·s/m,
    /// d_ω = 0.015 N·m·s/rad, g = 9.81 m/s².
    fn default() -> Self {
        Self {
            cart_mass: 0.25,
            pole_mass: 0.2,
            length: 0.45,
            cart_damping: 0.05,
            joint_damping: 0.015,
            gravity: 9.81,
        }
    }
}

impl CartPole {
    /// Total mechanical energy `½(m_c + m_p)v² − m_p l cos θ v ω + ½ m_p l² ω² + m_p g l cos θ`, J.
    ///
    /// # Example
    /// ```
    /// let e = steer_apps::observed::CartPole::default().energy(&nalgebra::SVector::from([0.0, 0.0, 0.0, 0.0]));
    /// assert!((e - 0.2 * 9.81 * 0.45).abs() < 1e-12);
    /// ```
    pub fn energy(&self, s: &SVector<f64, 4>) -> f64 {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, self.gravity);
        let (v, th, w) = (s[1], s[2], s[3]);
        0.5 * (mc + mp) * v * v - mp * l * th.cos() * v * w
            + 0.5 * mp * l * l * w * w
            + mp * g * l * th.cos()
    }
}

impl Plant<4, 1> for CartPole {
    fn states(&self) -> [Signal; 4] {
        [
            Signal::new("x", "m"),
            Signal::new("v", "m/s"),
            Signal::new("theta", "rad"),
            Signal::new("omega", "rad/s"),
        ]
    }

    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("F", "N")]
    }

    fn derivative<D: Scalar>(
        &self,
        s: &SVector<D, 4>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 4>, ModelError> {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, self.gravity);
        let (v, th, w) = (s[1], s[2], s[3]);
        let (sn, cs) = (th.sin(), th.cos());
        // (m_c + m_p sin²θ) l ẍ = l F − d_v l v − m_p l² ω² sin θ + m_p g l sin θ cos θ − d_ω ω cos θ
        let den = (sn * sn * mp + mc) * l;
        let acc = (u[0] * l - v * (self.cart_damping * l) - w * w * sn * (mp * l * l)
            + sn * cs * (mp * g * l)
            - w * cs * self.joint_damping)
            / den;
        // m_p l² θ̈ = m_p l cos θ ẍ + m_p g l sin θ − d_ω ω
        let alpha =
            (cs * acc * (mp * l) + sn * (mp * g * l) - w * self.joint_damping) / (mp * l * l);
        Ok(SVector::from([v, acc, w, alpha]))
    }
}

/// The paper's cart-pole objective (111): `‖χ − 0‖²_W` with `W = diag(1000, 1, 300, 25)` on
/// `(x, v, θ, ω)` (θ wrapped to (−π, π]) and no force penalty (the force rate is weighted by
/// `R̃ = W_f = 20` in the problem).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_apps::observed::CartPoleCost;
/// use steer_observed_control::StageCost;
/// let j = CartPoleCost::default().cost(0, 0.0, &SVector::from([0.1, 0.0, 2.0 * std::f64::consts::PI, 0.0]), &SVector::zeros())?;
/// assert!((j - 1000.0 * 0.01).abs() < 1e-9);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CartPoleCost {
    /// Weights on `(x, v, θ, ω)`.
    pub weights: [f64; 4],
}

impl Default for CartPoleCost {
    fn default() -> Self {
        Self {
            weights: [1000.0, 1.0, 300.0, 25.0],
        }
    }
}

impl StageCost<4, 1> for CartPoleCost {
    fn cost<D: Scalar>(
        &self,
        _k: usize,
        _t: f64,
        x: &SVector<D, 4>,
        _u: &SVector<D, 1>,
    ) -> Result<D, ModelError> {
        let two_pi = 2.0 * std::f64::consts::PI;
        // wrap on the real part: a constant shift leaves the derivatives alone
        let shift = (x[2].re() / two_pi).round() * two_pi;
        let wrapped = [x[0], x[1], x[2] - shift, x[3]];
        Ok(wrapped
            .iter()
            .zip(self.weights)
            .fold(D::zero(), |acc, (v, w)| acc + *v * *v * w))
    }
}

/// Settings of the cart-pole swing-up.
///
/// # Example
/// ```
/// let c = steer_apps::observed::CartPoleSettings::default();
/// assert_eq!((c.dt, c.max_force), (0.05, 10.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CartPoleSettings {
    /// Control period Δt, s.
    pub dt: f64,
    /// Simulated time, s.
    pub duration: f64,
    /// Force bound |F| ≤ max_force, N.
    pub max_force: f64,
    /// The horizon.
    pub horizon: HorizonSettings,
    /// The algorithm.
    pub algorithm: Algorithm,
    /// The backend.
    pub backend: Backend,
    /// Gradient-mode α (the pseudo-measurement variance; larger is more cautious).
    pub alpha: f64,
    /// Bound on the smooth-bound variable v, in units of `max_force` (anti-windup).
    pub windup_limit: f64,
    /// Force-rate weight W_f (R̃).
    pub force_rate_weight: f64,
}

impl Default for CartPoleSettings {
    fn default() -> Self {
        Self {
            dt: 0.05,
            duration: 10.0,
            max_force: 10.0,
            horizon: HorizonSettings {
                max_steps: 100,
                min_steps: 10,
                rho_tolerance: f64::INFINITY,
                tau_tolerance: 1e-7,
            },
            algorithm: Algorithm::ForwardOnly,
            backend: Backend::Ekf,
            alpha: 1e3,
            windup_limit: 3.0,
            force_rate_weight: 20.0,
        }
    }
}

/// One logged control period of the cart-pole.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CartPoleSample {
    /// Time, s.
    pub t: f64,
    /// State `(x, v, θ, ω)`.
    pub state: [f64; 4],
    /// Applied force, N.
    pub force: f64,
    /// Horizon steps used.
    pub horizon: usize,
}

/// The swing-up result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CartPoleReport {
    /// Settings.
    pub config: CartPoleSettings,
    /// First time |θ| < 0.1 rad (wrapped) with |ω| < 1 rad/s, s.
    pub upright_after_s: Option<f64>,
    /// Largest wrapped |θ| over the last 2 s, rad.
    pub final_max_angle_rad: f64,
    /// Largest |x| over the last 2 s, m.
    pub final_max_position_m: f64,
    /// Largest |F| applied, N.
    pub max_force_n: f64,
    /// Mean horizon length.
    pub mean_horizon: f64,
    /// Mean control-update time, ms (this machine, one thread).
    pub mean_update_ms: f64,
    /// The run.
    pub samples: Vec<CartPoleSample>,
}

fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    a - (a / two_pi).round() * two_pi
}

/// The cart-pole model as the controller sees it: RK4 with 5 sub-steps per control period, the
/// force bounded smoothly (`F = F_max tanh(v / F_max)`).
pub type CartPoleModel = SmoothBounds<Discretized<CartPole, Substeps<Rk4>>, 1>;

/// The swing-up as the runner's application: observed control from the exact state.
struct CartPoleLoop<O> {
    controller: ObservedController<CartPoleModel, O, 4, 1, 0>,
    s: SVector<f64, 4>,
    samples: Vec<CartPoleSample>,
    elapsed: f64,
}

impl<O: steer_observed_control::Objective<4, 1>> ClosedLoop<1> for CartPoleLoop<O> {
    type Record = ();

    fn measure(&mut self, _sensor: usize, reading: &Stamped<&[f64]>) -> Result<(), BoxError> {
        self.s = SVector::from_column_slice(reading.value);
        Ok(())
    }

    fn control(&mut self, t: f64) -> Result<(SVector<f64, 1>, ()), BoxError> {
        let start = std::time::Instant::now();
        let up = self
            .controller
            .update(&self.s, t)
            .map_err(|e| format!("control update at t = {t} s: {e}"))?;
        self.elapsed += start.elapsed().as_secs_f64();
        let force = self.controller.problem().plant().applied(&up.u);
        let s = &self.s;
        self.samples.push(CartPoleSample {
            t,
            state: [s[0], s[1], wrap(s[2]), s[3]],
            force: force[0],
            horizon: up.solution.steps,
        });
        Ok((force, ()))
    }
}

/// The cart-pole's observed-control problem.
pub type CartPoleProblem = ControlProblem<CartPoleModel, GradientDescent<CartPoleCost>, 4, 1, 0>;

/// The paper's cart-pole problem of `config`: RK4 in 5 substeps over `dt`, the force bounded
/// smoothly in ±`max_force`, the stage cost in the gradient mode (`alpha`), the force-rate
/// weight. The solver is the problem's default until `with_solver`.
///
/// # Errors
/// [`StudyError::Config`] for invalid settings.
///
/// # Example
/// ```
/// let p = steer_apps::observed::cartpole_problem(&steer_apps::observed::CartPoleSettings::default())?;
/// assert_eq!(p.dt(), 0.05);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn cartpole_problem(config: &CartPoleSettings) -> Result<CartPoleProblem, StudyError> {
    let model: CartPoleModel = SmoothBounds {
        plant: Discretized::new(CartPole::default(), Substeps::new(Rk4, 5)?),
        limit: SVector::from([config.max_force]),
    };
    ControlProblem::new(
        model,
        SVector::zeros(),
        config.dt,
        GradientDescent {
            cost: CartPoleCost::default(),
            alpha: config.alpha,
        },
        SMatrix::from([[config.force_rate_weight]]),
    )
    .map_err(StudyError::from)
}

/// Observed control of the cart-pole from hanging at rest (θ = π), through the runner.
///
/// # Errors
/// [`StudyError`] for bad settings or a failed update.
///
/// # Example
/// ```no_run
/// let r = steer_apps::observed::run_cartpole(&steer_apps::observed::CartPoleSettings::default())?;
/// assert!(r.upright_after_s.is_some());
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_cartpole(config: &CartPoleSettings) -> Result<CartPoleReport, StudyError> {
    let plant = CartPole::default();
    let problem = cartpole_problem(config)?;
    let problem = problem
        .with_solver(config.algorithm, config.backend)?
        // anti-windup: the smooth bound's variable v stays where tanh still has slope
        .with_bounds(ControlBounds::symmetric(SVector::from([
            config.max_force * config.windup_limit,
        ])))?;
    let controller =
        ObservedController::new(problem, SVector::zeros()).with_horizon(config.horizon)?;
    // truth: the same plant, RK4 at 1 ms under zero-order hold, read exactly every period
    let truth = Discretized::new(plant, Substeps::new(Rk4, 50)?);
    let s0 = SVector::<f64, 4>::from([0.0, 0.0, std::f64::consts::PI, 0.0]);
    let steps = (config.duration / config.dt).round() as usize;
    if steps < 2 {
        return Err(StudyError::Config(format!(
            "duration {} s holds fewer than two control periods of {} s",
            config.duration, config.dt
        )));
    }
    let device = Shared::new(
        "cart-pole",
        SampledPlant::new(truth, s0, SVector::zeros(), config.dt)
            .map_err(|e| StudyError::failed("cart-pole truth", e))?,
    );
    let mut app = CartPoleLoop {
        controller,
        s: s0,
        samples: Vec::with_capacity(steps),
        elapsed: 0.0,
    };
    Runner::<1>::new(RunSettings::simulated(
        config.dt,
        (steps - 1) as f64 * config.dt,
    ))
    .map(|r| {
        r.with_sensor::<_, 4>(device.clone())
            .with_actuator::<_, 1>(device.clone())
    })
    .and_then(|mut r| r.run(&mut app, &mut |_: &LogEntry<'_, ()>| Ok(())))
    .map_err(|e| StudyError::failed("cart-pole loop", e))?;
    let CartPoleLoop {
        samples, elapsed, ..
    } = app;
    let tail_from = config.duration - 2.0;
    let tail = samples.iter().filter(|x| x.t >= tail_from);
    let (final_max_angle_rad, final_max_position_m) = tail.fold((0.0_f64, 0.0_f64), |(a, p), x| {
        (a.max(x.state[2].abs()), p.max(x.state[0].abs()))
    });
    Ok(CartPoleReport {
        config: *config,
        upright_after_s: samples
            .iter()
            .find(|x| x.state[2].abs() < 0.1 && x.state[3].abs() < 1.0)
            .map(|x| x.t),
        final_max_angle_rad,
        final_max_position_m,
        max_force_n: samples.iter().fold(0.0, |m, x| m.max(x.force.abs())),
        mean_horizon: samples.iter().map(|x| x.horizon as f64).sum::<f64>()
            / samples.len().max(1) as f64,
        mean_update_ms: elapsed * 1e3 / samples.len().max(1) as f64,
        samples,
    })
}

/// Settings of the needle tracked by observed control (the Chapter 3 tip model, full-state
/// feedback, no noise).
///
/// # Example
/// ```
/// let c = steer_apps::observed::NeedleObservedSettings::default();
/// assert_eq!(c.control_period, 0.2);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NeedleObservedSettings {
    /// Scenario (the helix by default).
    pub trajectory: super::TrackTrajectory,
    /// Desired speed, m/s.
    pub speed: f64,
    /// Control period, s.
    pub control_period: f64,
    /// Horizon.
    pub horizon: HorizonSettings,
    /// Target σ, m.
    pub target_sigma: f64,
    /// Control random walk per step: σ_v (m/s), σ_B (T).
    pub rate_sigma: [f64; 2],
    /// Apply the hardware limits v ∈ [0, 5.6] mm/s, |B_i| ≤ 43 mT (projection).
    pub saturate: bool,
}

impl Default for NeedleObservedSettings {
    fn default() -> Self {
        Self {
            trajectory: super::TrackTrajectory::Helix,
            speed: 1e-3,
            control_period: 0.2,
            horizon: HorizonSettings {
                max_steps: 50,
                min_steps: 5,
                rho_tolerance: f64::INFINITY,
                tau_tolerance: 1e-6,
            },
            target_sigma: 0.1e-3,
            rate_sigma: [0.5e-3, 5e-3],
            saturate: true,
        }
    }
}

/// The control-rate weight `R̃ = diag(1/σ₀², 1/σ_B², 1/σ_B², 1/σ_B²)` of a control `[u₀, B]`
/// from its per-step random-walk σ's `[σ₀, σ_B]` (speed or length, then the field).
pub(crate) fn first_and_field_rate_weight([first, field]: [f64; 2]) -> SMatrix<f64, 4, 4> {
    let (a, b) = (1.0 / (first * first), 1.0 / (field * field));
    SMatrix::from_diagonal(&SVector::from([a, b, b, b]))
}

/// Outcome of the needle run (errors are the true tip against the target, per control step).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NeedleObservedReport {
    /// Settings.
    pub config: NeedleObservedSettings,
    /// Mean error, mm.
    pub avg_error_mm: f64,
    /// Mean error after it first falls below 1 mm, mm.
    pub converged_avg_error_mm: Option<f64>,
    /// Final error, mm.
    pub final_error_mm: f64,
    /// Largest error after convergence, mm.
    pub max_error_mm: Option<f64>,
    /// Mean control-update time, ms.
    pub mean_update_ms: f64,
    /// Mean horizon.
    pub mean_horizon: f64,
    /// Errors per control step, mm.
    pub errors_mm: Vec<f64>,
}

/// Observed control as a tracking law: one receding-horizon update per control step from the
/// EKF's estimate, timed.
struct ObservedTrack<P, O> {
    controller: ObservedController<P, O, 6, 4, 1>,
    elapsed: f64,
    horizon: usize,
    updates: usize,
}

impl<P, O> super::tracking::TrackLaw for ObservedTrack<P, O>
where
    P: steer_framework::DiscretePlant<6, 4, 1>,
    O: steer_observed_control::Objective<6, 4>,
{
    fn command(
        &mut self,
        x: &SVector<f64, 6>,
        t: f64,
    ) -> Result<(SVector<f64, 4>, usize), steer_runner::BoxError> {
        let clock = std::time::Instant::now();
        let up = self
            .controller
            .update(x, t)
            .map_err(|e| format!("control update at t = {t:.1} s: {e}"))?;
        self.elapsed += clock.elapsed().as_secs_f64();
        self.horizon += up.solution.steps;
        self.updates += 1;
        Ok((up.u, 0))
    }
}

/// Tracks the scenario's path with observed control on `TipNeedle` (output tracking of the tip
/// position, Algorithm 3, EKF backend), from the same offset start as `needle track`, through
/// the same runner, truth (DOP853, 30 Hz camera) and EKF as the Lyapunov law.
///
/// # Errors
/// [`StudyError`] for a failed update or simulation.
///
/// # Example
/// ```no_run
/// let r = steer_apps::observed::run_needle_observed(&steer_apps::observed::NeedleObservedSettings::default())?;
/// assert!(r.final_error_mm < 1.0);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_needle_observed(
    config: &NeedleObservedSettings,
) -> Result<NeedleObservedReport, StudyError> {
    use steer_observed_control::OutputTracking;
    use steer_plants::{PositionCamera, TipNeedle, tip_needle::DEFAULT_KAPPA_PER_TESLA};
    let path: std::sync::Arc<dyn steer_needle_steering::paths::Path> =
        config.trajectory.path()?.into();
    let x = config.trajectory.start_state(path.as_ref());
    let kappa = SVector::from([DEFAULT_KAPPA_PER_TESLA]);
    let model = Discretized::new(TipNeedle::default(), Substeps::new(Rk4, 4)?);
    let speed = config.speed;
    let reference = std::sync::Arc::clone(&path);
    let tracking = OutputTracking::new(
        PositionCamera,
        SMatrix::<f64, 3, 3>::identity() / config.target_sigma.powi(2),
        move |_, t| reference.reference(t, speed).p,
    )?;
    let rate = first_and_field_rate_weight(config.rate_sigma);
    let mut problem = ControlProblem::new(model, kappa, config.control_period, tracking, rate)?;
    if config.saturate {
        problem = problem.with_bounds(ControlBounds {
            lower: SVector::from([0.0, -0.043, -0.043, -0.043]),
            upper: SVector::from([5.6e-3, 0.043, 0.043, 0.043]),
            rate: SVector::repeat(f64::INFINITY),
        })?;
    }
    let controller = ObservedController::new(problem, SVector::from([speed, 0.0, 0.0, 0.0]))
        .with_horizon(config.horizon)?;
    // the same runner, DOP853 truth, 30 Hz camera and EKF as `needle track` (docs/decisions/0013)
    let mut law = ObservedTrack {
        controller,
        elapsed: 0.0,
        horizon: 0,
        updates: 0,
    };
    let track = super::tracking::run_track_with(
        &super::TrackSettings {
            speed,
            control_period: config.control_period,
            saturate: config.saturate,
            allow_infeasible: true,
            ..super::TrackSettings::new(config.trajectory)
        },
        path.as_ref(),
        x,
        Some(&mut law),
        None,
    )?;
    let errors: Vec<f64> = track.samples.iter().map(|s| s.error_mm).collect();
    let (elapsed, horizon) = (law.elapsed, law.horizon);
    let stats = super::tracking::ErrorStats::of(&errors);
    let n = errors.len().max(1) as f64;
    Ok(NeedleObservedReport {
        config: *config,
        avg_error_mm: stats.avg,
        converged_avg_error_mm: stats.converged_avg,
        final_error_mm: stats.final_error,
        max_error_mm: stats.converged_max,
        mean_update_ms: elapsed * 1e3 / n,
        mean_horizon: horizon as f64 / n,
        errors_mm: errors,
    })
}
