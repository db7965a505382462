//! Closed-loop needle tracking with the Lyapunov law (thesis §3.5.7 and Table 3.2): the
//! simulated tip needle (truth by DOP853, camera at 30 Hz), an EKF in the loop, control at 5 Hz.

use std::time::Instant;

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
use serde::Serialize;
use steer_framework::Plant;
use steer_framework::{Actuator, Sensor};
use steer_framework::{Discretized, Gaussian, Rk4, Stamped};
use steer_needle_steering::feasibility::{Feasibility, NeedleLimits, check_path};
use steer_needle_steering::paths::{Circle, Line, Path, Piecewise, Spline, rounded_cube};
use steer_needle_steering::{LyapunovController, LyapunovLaw, LyapunovSettings, SteeringLimits};
use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
use steer_plants::{FullState, TipNeedle, tip_needle::DEFAULT_KAPPA_PER_TESLA};
use steer_runner::{
    BoxError, ClosedLoop, CommandLimits, LogEntry, OutOfLimits, RunLog, RunSettings, Runner,
    Shared, SimulatedPlant,
};

use super::StudyError;
use super::gate::TipGate;

/// The thesis's tracking scenarios.
///
/// # Example
/// ```
/// use steer_apps::needle::TrackTrajectory;
/// assert_eq!(TrackTrajectory::Cube.name(), "cube");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackTrajectory {
    /// Edges of a 100 mm cube with corners rounded at 40 mm radius, 4 mm initial offset.
    Cube,
    /// Half circle at the maximum curvature κ·B_max (radius 51 mm).
    Circle,
    /// S-turn in the xz plane: 60° toward −x and 60° back at the circle's curvature κ·B_max
    /// (51 mm radius), 51 mm across and 88 mm deep, ending along the insertion direction.
    STurn,
    /// Straight line of 60 mm with a 4 mm initial offset.
    StraightOffset,
    /// Half a turn of a helix (radius 60 mm, pitch 2π·30 mm, curvature 13.3 1/m), 1 mm offset:
    /// the observed-control comparison (docs/decisions/0009).
    Helix,
    /// A path given by the caller (`needle track --path plan.json`); [`run_track_path`] runs it.
    Planned,
}

impl crate::Named for TrackTrajectory {
    const WHAT: &'static str = "trajectory";
    const ALL: &'static [Self] = &[
        Self::Cube,
        Self::Circle,
        Self::STurn,
        Self::StraightOffset,
        Self::Helix,
        Self::Planned,
    ];
    fn name(self) -> &'static str {
        TrackTrajectory::name(self)
    }
    fn description(self) -> &'static str {
        match self {
            Self::Cube => {
                "Edges of a 100 mm cube with corners rounded at 40 mm radius, 4 mm initial offset"
            }
            Self::Circle => "Half circle at the maximum curvature κ·B_max (radius 51 mm)",
            Self::STurn => {
                "S-turn in the xz plane: 60° toward −x and 60° back at the circle's curvature κ·B_max (51 mm radius), 51 mm across and 88 mm deep, ending along the insertion direction"
            }
            Self::StraightOffset => "Straight line of 60 mm with a 4 mm initial offset",
            Self::Helix => {
                "Half a turn of a helix (radius 60 mm, pitch 2π·30 mm, curvature 13.3 1/m), 1 mm offset: the observed-control comparison (docs/decisions/0009)"
            }
            Self::Planned => "A path given by the caller (`needle track --path plan.json`)",
        }
    }
}
crate::names::named_text!(TrackTrajectory);

impl TrackTrajectory {
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cube => "cube",
            Self::Circle => "circle",
            Self::STurn => "s-turn",
            Self::StraightOffset => "straight-offset",
            Self::Helix => "helix",
            Self::Planned => "planned",
        }
    }

    /// The scenario's path.
    ///
    /// # Errors
    /// [`StudyError::Config`] for [`TrackTrajectory::Planned`], whose path comes from a plan.
    ///
    /// # Example
    /// ```
    /// let p = steer_apps::needle::TrackTrajectory::Circle.path()?;
    /// assert!((p.length() - std::f64::consts::PI * 0.0511).abs() < 1e-3);
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn path(self) -> Result<Box<dyn Path>, StudyError> {
        let err = |e: steer_needle_steering::ControlError| StudyError::failed("reference path", e);
        Ok(match self {
            // 100 mm edges, corners rounded at 40 mm ≥ 1/(κ·B_max) = 51 mm·(1/√2 per axis pair)
            Self::Cube => Box::new(rounded_cube(Vector3::zeros(), 0.12, 0.055).map_err(err)?),
            Self::Circle => {
                let radius = 1.0 / (DEFAULT_KAPPA_PER_TESLA * 0.043);
                Box::new(
                    Circle::new(
                        Vector3::new(-radius, 0.0, 0.0),
                        radius,
                        Vector3::x(),
                        Vector3::z(),
                        std::f64::consts::PI,
                    )
                    .map_err(err)?,
                )
            }
            Self::STurn => Box::new(s_turn().map_err(err)?),
            Self::StraightOffset => {
                Box::new(Line::new(Vector3::zeros(), Vector3::z(), 0.06).map_err(err)?)
            }
            Self::Helix => {
                // axis along z, starting at the origin; points every 10° over half a turn
                let (r, c) = (0.06, 0.03);
                let points: Vec<Vector3<f64>> = (0..=18)
                    .map(|i| {
                        let phi = std::f64::consts::PI * f64::from(i) / 18.0;
                        Vector3::new(r * (1.0 - phi.cos()), r * phi.sin(), c * phi)
                    })
                    .collect();
                Box::new(Spline::through(&points).map_err(err)?)
            }
            Self::Planned => {
                return Err(StudyError::Config(
                    "a planned path is given to run_track_path, not chosen by name".into(),
                ));
            }
        })
    }

    /// The needle's start `[p; h]` on `path`: its first point moved by the initial offset
    /// perpendicular to the first heading, heading along the path.
    ///
    /// # Example
    /// ```
    /// let t = steer_apps::needle::TrackTrajectory::StraightOffset;
    /// let x0 = t.start_state(t.path()?.as_ref());
    /// assert!((x0[3] * x0[3] + x0[4] * x0[4] + x0[5] * x0[5] - 1.0).abs() < 1e-12);
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn start_state(self, path: &dyn Path) -> SVector<f64, 6> {
        let start = path.at(0.0);
        let side = if start.h.cross(&Vector3::y()).norm() > 0.5 {
            start.h.cross(&Vector3::y()).normalize()
        } else {
            start.h.cross(&Vector3::x()).normalize()
        };
        let p0 = start.p + side * self.initial_offset();
        SVector::from([p0[0], p0[1], p0[2], start.h[0], start.h[1], start.h[2]])
    }

    fn initial_offset(self) -> f64 {
        match self {
            Self::Cube | Self::StraightOffset => 4e-3,
            Self::Circle | Self::STurn | Self::Helix => 1e-3,
            Self::Planned => 0.0,
        }
    }
}

/// The S-turn of [`TrackTrajectory::STurn`]: from the origin along +z, 60° toward −x at radius
/// `1/(κ B_max)` and 60° back, so that the path changes direction at the largest curvature the
/// saturated field reaches about a coil axis (docs/decisions/0011).
fn s_turn() -> Result<Piecewise, steer_needle_steering::ControlError> {
    let radius = 1.0 / (DEFAULT_KAPPA_PER_TESLA * 0.043);
    let angle = std::f64::consts::FRAC_PI_3;
    let first = Circle::new(
        Vector3::new(-radius, 0.0, 0.0),
        radius,
        Vector3::x(),
        Vector3::z(),
        angle,
    )?;
    let end = first.at(first.length());
    // the second arc turns the other way: its centre lies on the other side of the heading
    let side = Vector3::new(end.h[2], 0.0, -end.h[0]);
    let second = Circle::new(end.p + side * radius, radius, -side, end.h, angle)?;
    Piecewise::new(vec![Box::new(first), Box::new(second)])
}

/// Configuration of a tracking run.
///
/// # Example
/// ```
/// let c = steer_apps::needle::TrackSettings::new(steer_apps::needle::TrackTrajectory::Cube);
/// assert_eq!((c.speed, c.control_period, c.camera_hz), (1e-3, 0.2, 30.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackSettings {
    /// Scenario.
    pub trajectory: TrackTrajectory,
    /// Process noise (thesis Table 2.2) and camera noise (σ = 0.052 mm).
    pub noise: bool,
    /// Hardware limits v ∈ [0, 5.6] mm/s, |B_i| ≤ 43 mT.
    pub saturate: bool,
    /// Control law.
    pub law: LyapunovLaw,
    /// Seed.
    pub seed: u64,
    /// Desired speed v_d, m/s (thesis 1 mm/s).
    pub speed: f64,
    /// Control period, s (thesis ≈ 5 Hz).
    pub control_period: f64,
    /// Camera rate, Hz (thesis 30).
    pub camera_hz: f64,
    /// Length scale ℓ of the gains, m.
    pub length_scale: f64,
    /// const_v of the gains (thesis 0.5).
    pub const_v: f64,
    /// const_B of the gains (thesis simulation 1.0).
    pub const_b: f64,
    /// Noise of the camera's tip-axis measurement (rad) when `noise` is on: the Chapter 3 camera
    /// sees the tip's axis; 0.1 mm pixels over the 7 mm magnet give ≈ 0.014 rad.
    pub heading_std: f64,
    /// Multiplies the Table 2.2 process noise (truth and filter) when `noise` is on (default 1).
    pub process_noise_scale: f64,
    /// Track a path that breaks the needle's limits instead of refusing it (the violation is
    /// still reported).
    pub allow_infeasible: bool,
}

impl TrackSettings {
    /// Defaults for a scenario: no noise, no saturation, blended law, and the gains tuned in
    /// docs/decisions/0007 (ℓ = 30 mm, const_v = 5, const_B = 300).
    pub fn new(trajectory: TrackTrajectory) -> Self {
        Self {
            trajectory,
            noise: false,
            saturate: false,
            law: LyapunovLaw::Blended,
            seed: 1,
            speed: 1e-3,
            control_period: 0.2,
            camera_hz: 30.0,
            length_scale: 0.03,
            const_v: 5.0,
            const_b: 300.0,
            heading_std: 0.014,
            process_noise_scale: 1.0,
            allow_infeasible: false,
        }
    }
}

/// One logged control step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackSample {
    /// Time, s.
    pub t: f64,
    /// Target position, m.
    pub target: [f64; 3],
    /// True tip position, m.
    pub actual: [f64; 3],
    /// The EKF's tip position, m (what the law acted on).
    pub estimate: [f64; 3],
    /// |actual − target|, mm.
    pub error_mm: f64,
    /// Commanded speed, m/s.
    pub v: f64,
    /// Commanded field magnitude, T.
    pub field_t: f64,
    /// Case 1–4.
    pub case: usize,
}

/// Outcome of a tracking run (errors are true tip position against the target, per control step).
#[derive(Debug, Clone, Serialize)]
pub struct TrackReport {
    /// Configuration.
    pub config: TrackSettings,
    /// Path length, m, and duration T, s.
    pub path_length_m: f64,
    /// T = length / v_d, s.
    pub duration_s: f64,
    /// Mean error over the whole run, mm.
    pub avg_error_mm: f64,
    /// Mean error after convergence (error first below 1 mm), mm; `None` if never converged.
    pub converged_avg_error_mm: Option<f64>,
    /// Error at the end, mm.
    pub final_error_mm: f64,
    /// Largest error after convergence, mm.
    pub max_error_mm: Option<f64>,
    /// Time of convergence, s.
    pub converged_at_s: Option<f64>,
    /// Mean distance of the EKF's tip estimate from the true tip, mm: the part of the error
    /// the estimator contributes.
    pub estimation_error_mm: f64,
    /// Mean distance of the EKF's tip estimate from the target, mm: the part the law leaves.
    pub control_error_mm: f64,
    /// The path against the needle's limits (docs/decisions/0011).
    pub feasibility: Feasibility,
    /// Control steps per case 1–4.
    pub case_counts: [usize; 4],
    /// Control steps.
    pub control_steps: usize,
    /// Commands clipped by the actuator limits.
    pub clipped_commands: usize,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// Every control step.
    pub samples: Vec<TrackSample>,
}

/// Tracking-error statistics of a run, mm: convergence is the first error below 1 mm.
pub(crate) struct ErrorStats {
    /// Mean over the run.
    pub(crate) avg: f64,
    /// Mean from convergence on.
    pub(crate) converged_avg: Option<f64>,
    /// Largest from convergence on.
    pub(crate) converged_max: Option<f64>,
    /// The last error.
    pub(crate) final_error: f64,
    /// Index of convergence.
    pub(crate) converged_at: Option<usize>,
}

impl ErrorStats {
    pub(crate) fn of(errors: &[f64]) -> Self {
        let converged_at = errors.iter().position(|e| *e < 1.0);
        let after = converged_at.map(|k| &errors[k..]);
        Self {
            avg: errors.iter().sum::<f64>() / errors.len().max(1) as f64,
            converged_avg: after.map(|a| a.iter().sum::<f64>() / a.len().max(1) as f64),
            converged_max: after.map(|a| a.iter().copied().fold(0.0, f64::max)),
            final_error: errors.last().copied().unwrap_or(f64::NAN),
            converged_at,
        }
    }
}

/// Thesis Table 2.2 noise (per second; the heading block is the MNM's tr(Q_h)/3) and R_p.
const Q_P: f64 = 1.1e-7;
const Q_H: f64 = 6.65e-4;
const R_P: f64 = 2.7e-9;

/// A law that steers the needle from the estimated state: the command `[v, B]` at time `t` and
/// its case (1–4 for the Lyapunov law, 0 for a law without cases). Every law runs through the
/// same runner, truth, camera and EKF (docs/decisions/0013).
pub(crate) trait TrackLaw {
    /// The command for the estimate `x = [p; h]` at `t`.
    fn command(
        &mut self,
        x: &SVector<f64, 6>,
        t: f64,
    ) -> Result<(SVector<f64, 4>, usize), BoxError>;
}

/// The Lyapunov-redesign law along a path.
pub(crate) struct LyapunovTrack<'m> {
    controller: LyapunovController,
    path: &'m dyn Path,
    speed: f64,
    period: f64,
    kappa: f64,
}

impl TrackLaw for LyapunovTrack<'_> {
    fn command(
        &mut self,
        x: &SVector<f64, 6>,
        t: f64,
    ) -> Result<(SVector<f64, 4>, usize), BoxError> {
        let (p, h) = (
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        );
        let r = self.path.reference(t, self.speed);
        let out = self
            .controller
            .control(&p, &h, &r, self.kappa, self.period)?;
        Ok((
            SVector::from([out.v, out.field[0], out.field[1], out.field[2]]),
            out.case.index(),
        ))
    }
}

pub(crate) struct Tracker<'m> {
    ekf: Ekf<'m, Discretized<TipNeedle, Rk4>, 6, 4, 1>,
    law: &'m mut dyn TrackLaw,
    path: &'m dyn Path,
    speed: f64,
    u: SVector<f64, 4>,
    tip: Option<&'m std::cell::Cell<[f64; 3]>>,
    /// The plausibility gate on the camera's tip and the camera's position variances, m².
    gate: Option<(TipGate, Vector3<f64>)>,
}

/// What the tracking loop logs at each control step (SI units).
///
/// # Example
/// ```
/// let s = steer_apps::needle::TrackStep { target: [0.0; 3], v: 1e-3, field_t: 0.01, case: 1, estimate: [0.0; 3], estimate_heading: [0.0, 0.0, 1.0] };
/// assert_eq!(s.case, 1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackStep {
    /// The path's reference position, m.
    pub target: [f64; 3],
    /// Commanded insertion speed, m/s.
    pub v: f64,
    /// Commanded field magnitude, T.
    pub field_t: f64,
    /// The law's case (1–4; 0 for a law without cases).
    pub case: usize,
    /// The EKF's tip estimate, m.
    pub estimate: [f64; 3],
    /// The EKF's heading estimate (unit vector).
    pub estimate_heading: [f64; 3],
}

impl Tracker<'_> {
    /// The estimate's position covariance now, m² (what a display shows as its ellipsoid; the
    /// rig's viewers are its only users).
    #[cfg(feature = "rig")]
    pub(crate) fn position_covariance(&self) -> [[f64; 3]; 3] {
        let cov = self.ekf.belief().cov;
        std::array::from_fn(|i| std::array::from_fn(|j| cov[(i, j)]))
    }
}

impl ClosedLoop<4> for Tracker<'_> {
    type Record = TrackStep;

    fn measure(&mut self, sensor: usize, reading: &Stamped<&[f64]>) -> Result<(), BoxError> {
        let dt = reading.t - self.ekf.time();
        if dt > 0.0 {
            self.ekf.predict(&self.u, dt)?;
        }
        if let Some((gate, r)) = &self.gate
            && sensor == 0
            && reading.value.len() >= 3
        {
            // the camera sees the state itself: the innovation is the reading less the
            // prediction, its covariance the prediction's spread and the camera's noise
            let b = self.ekf.belief();
            let nu = Vector3::from_fn(|i, _| reading.value[i] - b.mean[i]);
            let s = b.cov.fixed_view::<3, 3>(0, 0) + Matrix3::from_diagonal(r);
            gate.check(&nu, &s, reading.t)?;
        }
        self.ekf.correct(sensor, reading.value, &self.u)?;
        Ok(())
    }

    fn control(&mut self, t: f64) -> Result<(SVector<f64, 4>, TrackStep), BoxError> {
        let x = self.ekf.belief().mean;
        if let Some(tip) = self.tip {
            tip.set([x[0], x[1], x[2]]);
        }
        let (u, case) = self.law.command(&x, t)?;
        self.u = u;
        let r = self.path.reference(t, self.speed);
        let record = TrackStep {
            target: [r.p[0], r.p[1], r.p[2]],
            v: u[0],
            field_t: Vector3::new(u[1], u[2], u[3]).norm(),
            case,
            estimate: [x[0], x[1], x[2]],
            estimate_heading: [x[3], x[4], x[5]],
        };
        Ok((u, record))
    }
}

/// Runs a tracking scenario.
///
/// # Errors
/// [`StudyError`] for invalid settings or a failed run (the device is stopped first).
///
/// # Example
/// ```no_run
/// use steer_apps::needle::{run_track, TrackSettings, TrackTrajectory};
/// let r = run_track(&TrackSettings::new(TrackTrajectory::StraightOffset))?;
/// assert!(r.final_error_mm < 1.0);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_track(cfg: &TrackSettings) -> Result<TrackReport, StudyError> {
    let path = cfg.trajectory.path()?;
    let x0 = cfg.trajectory.start_state(path.as_ref());
    run_track_path(cfg, path.as_ref(), x0)
}

/// The limits `needle track` checks a path against: the thesis's hardware (κ = 455 1/(m·T),
/// 43 mT per axis) and wire, whole limits (docs/decisions/0011).
///
/// # Example
/// ```
/// assert_eq!(steer_apps::needle::track_limits().b_max, 0.043);
/// ```
pub fn track_limits() -> NeedleLimits {
    NeedleLimits {
        kappa: DEFAULT_KAPPA_PER_TESLA,
        b_max: SteeringLimits::thesis().b_max,
        ..NeedleLimits::thesis()
    }
}

/// Runs the closed loop on any `path` from the needle state `x0 = [p; h]` (`cfg.trajectory` only
/// labels the report). The path is first checked against [`track_limits`].
///
/// # Errors
/// [`StudyError::Infeasible`] when the path breaks a limit and `cfg.allow_infeasible` is off;
/// otherwise as [`run_track`].
///
/// # Example
/// ```no_run
/// use nalgebra::{SVector, Vector3};
/// use steer_apps::needle::{run_track_path, TrackSettings, TrackTrajectory};
/// let line = steer_needle_steering::paths::Line::new(Vector3::zeros(), Vector3::z(), 0.02)?;
/// let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
/// let r = run_track_path(&TrackSettings::new(TrackTrajectory::Planned), &line, x0)?;
/// assert!(r.final_error_mm < 0.1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run_track_path(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
) -> Result<TrackReport, StudyError> {
    run_track_with(cfg, path, x0, None, None)
}

/// [`run_track_path`], writing the run's log (every control step and camera reading) to `log`,
/// e.g. a [`steer_runner::JsonLinesLog`] for `needle replay`.
///
/// # Errors
/// As [`run_track_path`].
///
/// # Example
/// ```no_run
/// use nalgebra::{SVector, Vector3};
/// use steer_apps::needle::{run_track_recorded, TrackSettings, TrackTrajectory};
/// let line = steer_needle_steering::paths::Line::new(Vector3::zeros(), Vector3::z(), 0.02)?;
/// let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
/// let mut log = steer_runner::JsonLinesLog::new(Vec::new());
/// run_track_recorded(&TrackSettings::new(TrackTrajectory::Planned), &line, x0, &mut log)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run_track_recorded(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    log: &mut dyn RunLog<TrackStep>,
) -> Result<TrackReport, StudyError> {
    run_track_with(cfg, path, x0, None, Some(log))
}

/// [`run_track_path`] with `law` in place of the Lyapunov law (the same truth, camera and EKF).
pub(crate) fn run_track_with(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    law: Option<&mut dyn TrackLaw>,
    record: Option<&mut dyn RunLog<TrackStep>>,
) -> Result<TrackReport, StudyError> {
    let feasibility = checked(cfg, path)?;
    let plant = TipNeedle::default();
    // the camera sees the tip position and axis (thesis Chapter 3)
    let camera = FullState::new(plant.states());
    let mut device = SimulatedPlant::<_, _, 6, 4, 1, 6>::new(
        plant,
        camera,
        x0,
        SVector::from([DEFAULT_KAPPA_PER_TESLA]),
        cfg.camera_hz,
        cfg.seed,
    )
    .map_err(|e| StudyError::failed("truth", e))?;
    if let Some(noise) = truth_noise(cfg) {
        device = device
            .with_process_noise(SMatrix::from_diagonal(&noise.q_per_second))
            .map_err(|e| StudyError::failed("truth", e))?
            .with_sensor_noise(noise.camera_std);
    }
    if cfg.saturate {
        let s = SteeringLimits::thesis();
        device = device.with_limits(
            CommandLimits {
                lower: SVector::from([0.0, -s.b_max, -s.b_max, -s.b_max]),
                upper: SVector::from([s.v_max, s.b_max, s.b_max, s.b_max]),
            },
            OutOfLimits::Saturate,
        );
    }
    close_loop(cfg, path, x0, feasibility, device, None, law, record).map(|(report, _)| report)
}

/// The path's feasibility, or the refusal when it breaks a limit and `allow_infeasible` is off.
pub(crate) fn checked(cfg: &TrackSettings, path: &dyn Path) -> Result<Feasibility, StudyError> {
    let feasibility = check_path(path, &track_limits())
        .map_err(|e| StudyError::failed("feasibility check", e))?;
    if let Some(violation) = feasibility.violation()
        && !cfg.allow_infeasible
    {
        return Err(StudyError::Infeasible(Box::new(violation)));
    }
    Ok(feasibility)
}

/// The Table 2.2 process noise per second (diagonal, scaled) and the camera's standard deviations
/// and variances (`R_P` exactly, not the square of its root), when `cfg.noise` is on; the
/// truth simulates them and the EKF assumes them.
pub(crate) struct TrackNoise {
    pub(crate) q_per_second: SVector<f64, 6>,
    pub(crate) camera_std: SVector<f64, 6>,
    pub(crate) camera_variance: SVector<f64, 6>,
}

pub(crate) fn truth_noise(cfg: &TrackSettings) -> Option<TrackNoise> {
    cfg.noise.then(|| {
        let (rs, hs) = (R_P.sqrt(), cfg.heading_std);
        let rh = hs * hs;
        TrackNoise {
            q_per_second: SVector::from([Q_P, Q_P, Q_P, Q_H, Q_H, Q_H]) * cfg.process_noise_scale,
            camera_std: SVector::from([rs, rs, rs, hs, hs, hs]),
            camera_variance: SVector::from([R_P, R_P, R_P, rh, rh, rh]),
        }
    })
}

/// What the tracking loop needs of a simulated device besides commands and readings: the true
/// state for the log, and how many commands its limits clipped.
pub(crate) trait TrackedDevice: Actuator<4> + Sensor<6> {
    /// The true `[p; h]`.
    fn truth(&self) -> SVector<f64, 6>;
    /// Commands clipped by the device's limits.
    fn clipped(&self) -> usize;
}

impl<P: Plant<6, 4, 1>, M: steer_framework::Measurement<6, 4, 1, 6>> TrackedDevice
    for SimulatedPlant<P, M, 6, 4, 1, 6>
{
    fn truth(&self) -> SVector<f64, 6> {
        *self.state()
    }
    fn clipped(&self) -> usize {
        self.clipped_commands()
    }
}

/// The EKF's process noise per second and camera variances: Table 2.2's when `cfg.noise`, else
/// a numerical floor of 1e-12.
fn filter_noise(cfg: &TrackSettings) -> (SVector<f64, 6>, SVector<f64, 6>) {
    match truth_noise(cfg) {
        Some(noise) => (noise.q_per_second, noise.camera_variance),
        None => (SVector::repeat(1e-12), SVector::repeat(1e-12)),
    }
}

/// The EKF's model of the tracking loop (Table 2.2 noise scaled as in `cfg`, or nearly none)
/// and its prior at `x0`.
pub(crate) fn estimator(
    cfg: &TrackSettings,
    x0: SVector<f64, 6>,
) -> Result<(TrackModel, Gaussian<6>), StudyError> {
    let plant = TipNeedle::default();
    let camera = FullState::new(plant.states());
    let (q, r) = filter_noise(cfg);
    let model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([DEFAULT_KAPPA_PER_TESLA]),
        ProcessNoise::PerSecond(SMatrix::from_diagonal(&q)),
    )?
    .with_sensor(
        SensorModel::<_, 6>::new("camera", camera),
        DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(r.as_slice())),
    )?;
    let prior = Gaussian::new(x0, SMatrix::<f64, 6, 6>::identity() * 1e-10)
        .map_err(steer_observers::EstimationError::from)?;
    Ok((model, prior))
}

/// The EKF's model in the tracking loop.
pub(crate) type TrackModel = StateSpaceModel<Discretized<TipNeedle, Rk4>, 6, 4, 1>;

/// The Lyapunov law of `cfg` along `path` (saturated when `cfg.saturate`).
pub(crate) fn lyapunov_law<'p>(
    cfg: &TrackSettings,
    path: &'p dyn Path,
) -> Result<LyapunovTrack<'p>, StudyError> {
    lyapunov_law_within(cfg, path, cfg.saturate.then(SteeringLimits::thesis))
}

/// The law of [`lyapunov_law`] held to `saturation` (a rig's own limits) instead of the
/// configuration's.
pub(crate) fn lyapunov_law_within<'p>(
    cfg: &TrackSettings,
    path: &'p dyn Path,
    saturation: Option<SteeringLimits>,
) -> Result<LyapunovTrack<'p>, StudyError> {
    let duration = path.length() / cfg.speed;
    let settings = LyapunovSettings {
        law: cfg.law,
        saturation,
        length_scale: cfg.length_scale,
        const_v: cfg.const_v,
        const_b: cfg.const_b,
        ..LyapunovSettings::for_duration(duration)
    };
    let controller =
        LyapunovController::new(settings).map_err(|e| StudyError::failed("Lyapunov law", e))?;
    Ok(LyapunovTrack {
        controller,
        path,
        speed: cfg.speed,
        period: cfg.control_period,
        kappa: DEFAULT_KAPPA_PER_TESLA,
    })
}

/// The tracking application (EKF and law) over `path` from `x0`, for a runner whose sensor 0
/// is the camera.
pub(crate) fn tracker<'m>(
    model: &'m TrackModel,
    prior: Gaussian<6>,
    law: &'m mut dyn TrackLaw,
    path: &'m dyn Path,
    cfg: &TrackSettings,
) -> Result<Tracker<'m>, StudyError> {
    gated_tracker(model, prior, law, path, cfg, None)
}

/// [`tracker`] that refuses a camera reading the gate finds implausible (a rig's tracker that
/// jumps or flips an axis): the runner counts it as implausible, and a tracker that stays
/// implausible falls silent and stops the run.
pub(crate) fn gated_tracker<'m>(
    model: &'m TrackModel,
    prior: Gaussian<6>,
    law: &'m mut dyn TrackLaw,
    path: &'m dyn Path,
    cfg: &TrackSettings,
    gate: Option<TipGate>,
) -> Result<Tracker<'m>, StudyError> {
    let (_, camera_variance) = filter_noise(cfg);
    let positions = Vector3::new(camera_variance[0], camera_variance[1], camera_variance[2]);
    Ok(Tracker {
        ekf: Ekf::new(model, prior, 0.0, EkfSettings::default())?,
        gate: gate.map(|g| (g, positions)),
        law,
        path,
        speed: cfg.speed,
        u: SVector::zeros(),
        tip: None,
    })
}

/// The closed loop of [`run_track_path`] on any device, through the runner: the EKF (Table 2.2
/// noise scaled as in `cfg`), `law` or else the Lyapunov law (saturated when `cfg.saturate`),
/// control every `cfg.control_period`. When `tip` is given, the EKF's tip position is written
/// there before every command (where an eMNS allocates the field). The device comes back with
/// the report.
pub(crate) fn close_loop<Dev: TrackedDevice>(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    feasibility: Feasibility,
    device: Dev,
    tip: Option<&std::cell::Cell<[f64; 3]>>,
    law: Option<&mut dyn TrackLaw>,
    mut record: Option<&mut dyn RunLog<TrackStep>>,
) -> Result<(TrackReport, Dev), StudyError> {
    let duration = path.length() / cfg.speed;
    let (model, prior) = estimator(cfg, x0)?;
    let mut lyapunov = lyapunov_law(cfg, path)?;
    let law: &mut dyn TrackLaw = match law {
        Some(l) => l,
        None => &mut lyapunov,
    };
    let mut app = tracker(&model, prior, law, path, cfg)?;
    app.tip = tip;
    let mut samples = Vec::new();
    let wall = Instant::now();
    let device = Shared::new("needle rig", device);
    let truth = device.clone();
    let mut settings = RunSettings::simulated(cfg.control_period, duration);
    settings.safety.log_readings = record.is_some();
    let mut runner = Runner::<4>::new(settings)
        .map_err(|e| StudyError::failed("runner", e))?
        .with_sensor::<_, 6>(device.clone())
        .with_actuator::<_, 4>(device.clone());
    let summary = runner
        .run(&mut app, &mut |entry: &LogEntry<'_, TrackStep>| {
            if let Some(log) = record.as_mut() {
                log.write(entry)?;
            }
            if let LogEntry::Step { t, record, .. } = entry {
                let x = truth
                    .with(|d| d.truth())
                    .ok_or_else(|| std::io::Error::other("the device is in use while logging"))?;
                let target = record.target;
                let err = ((x[0] - target[0]).powi(2)
                    + (x[1] - target[1]).powi(2)
                    + (x[2] - target[2]).powi(2))
                .sqrt();
                samples.push(TrackSample {
                    t: *t,
                    target,
                    actual: [x[0], x[1], x[2]],
                    estimate: record.estimate,
                    error_mm: err * 1e3,
                    v: record.v,
                    field_t: record.field_t,
                    case: record.case,
                });
            }
            Ok(())
        })
        .map_err(|e| StudyError::failed("closed loop", e))?;
    drop((runner, truth));
    let steps = summary.control_steps;
    let device = device
        .into_inner()
        .map_err(|_| StudyError::Config("the device is still shared after the run".into()))?;
    let wall_seconds = wall.elapsed().as_secs_f64();
    let errors: Vec<f64> = samples.iter().map(|s| s.error_mm).collect();
    let distance_mm = |a: &[f64; 3], b: &[f64; 3]| {
        1e3 * ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mean = |f: &dyn Fn(&TrackSample) -> f64| {
        samples.iter().map(f).sum::<f64>() / samples.len().max(1) as f64
    };
    let estimation_error_mm = mean(&|s| distance_mm(&s.estimate, &s.actual));
    let control_error_mm = mean(&|s| distance_mm(&s.estimate, &s.target));
    let stats = ErrorStats::of(&errors);
    let mut case_counts = [0usize; 4];
    for s in &samples {
        if (1..=4).contains(&s.case) {
            case_counts[s.case - 1] += 1;
        }
    }
    Ok((
        TrackReport {
            config: *cfg,
            path_length_m: path.length(),
            duration_s: duration,
            avg_error_mm: stats.avg,
            converged_avg_error_mm: stats.converged_avg,
            final_error_mm: stats.final_error,
            max_error_mm: stats.converged_max,
            converged_at_s: stats.converged_at.map(|k| samples[k].t),
            estimation_error_mm,
            control_error_mm,
            feasibility,
            case_counts,
            control_steps: steps,
            clipped_commands: device.clipped(),
            wall_seconds,
            samples,
        },
        device,
    ))
}
