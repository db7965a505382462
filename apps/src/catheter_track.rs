//! Observed control of the quasi-static catheter along a 3D cube (thesis Chapter 4 as reconstructed
//! in docs/decisions/0009): controls `u = [L, B]`, tip targets as pseudo-measurements, a truth with
//! model mismatch (stiffness, dipole, gravity) and a 30 Hz camera, open loop or closed through a
//! disturbance observer (an EKF on a random-walk tip offset).

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use steer_framework::{Actuator, Gaussian, IoError, RandomWalk, Sensor, Signal, Stamped};
use steer_observed_control::{
    ControlBounds, ControlProblem, HorizonSettings, ObservedController, OutputTracking,
};
use steer_observers::{Ekf, EkfSettings, Filter, ProcessNoise, SensorModel, StateSpaceModel};
use steer_plants::catheter::{CatheterParams, CatheterTip, Disturbance};
use steer_runner::{BoxError, ClosedLoop, LogEntry, RunSettings, Runner, Shared, SlotOrder};

use super::StudyError;
use super::gate::TipGate;

/// Settings of the catheter cube run (SI units).
///
/// # Example
/// ```
/// let c = steer_apps::catheter::CatheterTrackSettings::default();
/// assert_eq!((c.cube_side, c.camera_rate), (0.01, 30.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CatheterTrackSettings {
    /// Cube centre, m (insertion along +x from the origin).
    pub cube_center: [f64; 3],
    /// Cube side, m.
    pub cube_side: f64,
    /// Tip speed along the edges, m/s.
    pub speed: f64,
    /// Control period, s.
    pub control_dt: f64,
    /// Camera rate, Hz.
    pub camera_rate: f64,
    /// Camera noise σ per axis, m.
    pub camera_sigma: f64,
    /// Truth stiffness over the model's (1.2: +20 %).
    pub stiffness_ratio: f64,
    /// Truth dipole over the model's (0.9: −10 %).
    pub dipole_ratio: f64,
    /// Gravity in the truth only.
    pub truth_gravity: bool,
    /// Close the loop through the disturbance observer.
    pub closed_loop: bool,
    /// Where the observer's disturbance enters (tip offset by default, or a tip force;
    /// docs/decisions/0009).
    #[serde(skip)]
    pub disturbance: Disturbance,
    /// Disturbance random walk σ_d per √s, in the form's unit (m for the offset, N for the force).
    pub disturbance_sigma: f64,
    /// Target pseudo-measurement σ, m (weight 1/σ²).
    pub target_sigma: f64,
    /// Control random walk per control step: σ_L (m) and σ_B (T).
    pub rate_sigma: [f64; 2],
    /// Horizon.
    pub horizon: HorizonSettings,
    /// Warm-start each horizon from the previous plan (decision 0009: on here, measured).
    pub warm_start: bool,
    /// Free-length limits, m.
    pub length_limits: [f64; 2],
    /// Insertion rate limit, m/s.
    pub length_rate: f64,
    /// Field limit per axis, T.
    pub field_limit: f64,
    /// Field rate limit per axis, T/s.
    pub field_rate: f64,
    /// Noise seed.
    pub seed: u64,
}

impl Default for CatheterTrackSettings {
    fn default() -> Self {
        Self {
            cube_center: [0.046, 0.0, 0.0],
            cube_side: 0.01,
            speed: 2e-3,
            control_dt: 0.1,
            camera_rate: 30.0,
            camera_sigma: 0.05e-3,
            stiffness_ratio: 1.2,
            dipole_ratio: 0.9,
            truth_gravity: true,
            closed_loop: true,
            disturbance: Disturbance::TipOffset,
            disturbance_sigma: 1e-3,
            target_sigma: 0.1e-3,
            rate_sigma: [1e-3, 2e-3],
            horizon: HorizonSettings {
                max_steps: 10,
                min_steps: 2,
                rho_tolerance: f64::INFINITY,
                tau_tolerance: 1e-6,
            },
            warm_start: true,
            length_limits: [0.02, 0.1],
            length_rate: 5.6e-3,
            field_limit: 0.043,
            field_rate: 0.05,
            seed: 1,
        }
    }
}

/// One camera frame of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CatheterTrackSample {
    /// Time, s.
    pub t: f64,
    /// Target, m.
    pub target: [f64; 3],
    /// True tip, m.
    pub tip: [f64; 3],
    /// Controls `[L (m), B (T)]` held at this frame.
    pub controls: [f64; 4],
    /// Estimated disturbance (m for the offset, N for the force).
    pub disturbance: [f64; 3],
}

/// The result of a cube run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CatheterTrackReport {
    /// Settings.
    pub config: CatheterTrackSettings,
    /// Mean |tip − target| over all frames, mm.
    pub mean_error_mm: f64,
    /// Largest error, mm.
    pub max_error_mm: f64,
    /// Error at the last frame, mm.
    pub final_error_mm: f64,
    /// Mean control-update time (observed control only), ms.
    pub mean_update_ms: f64,
    /// Mean horizon length.
    pub mean_horizon: f64,
    /// Control updates whose bounds or rate limits moved the control.
    pub limited_updates: usize,
    /// Every frame.
    pub samples: Vec<CatheterTrackSample>,
}

impl CatheterTrackReport {
    /// `catheter track --json`'s object: the report's fields (checked finite), its trajectory,
    /// loop, disturbance form, frame count and units.
    ///
    /// # Errors
    /// As [`super::report_json`].
    ///
    /// # Example
    /// ```no_run
    /// let r = steer_apps::catheter::run_catheter_track(&Default::default())?;
    /// assert_eq!(r.to_json()?["trajectory"], "cube");
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn to_json(&self) -> Result<serde_json::Value, StudyError> {
        let mut v = super::report_json(self)?;
        v["trajectory"] = serde_json::json!("cube");
        v["closed_loop"] = serde_json::json!(self.config.closed_loop);
        v["disturbance"] = serde_json::json!(format!("{:?}", self.config.disturbance));
        v["frames"] = serde_json::json!(self.samples.len());
        v["units"] = serde_json::json!({"t": "s", "target": "m", "tip": "m", "controls": "[L m, Bx T, By T, Bz T]", "disturbance": "m"});
        Ok(v)
    }
}

/// The cube's vertex sequence: every edge once, three retraced (15 segments).
const CUBE_PATH: [[f64; 3]; 16] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, -1.0, -1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, 1.0, 1.0],
    [-1.0, -1.0, 1.0],
];

/// The cube target at time `t` (constant speed along the path; holds the last vertex).
///
/// # Example
/// ```
/// let c = steer_apps::catheter::CatheterTrackSettings::default();
/// let p = steer_apps::catheter::cube_target(&c, 0.0);
/// assert!((p.x - 0.041).abs() < 1e-12 && (p.y + 0.005).abs() < 1e-12);
/// ```
pub fn cube_target(config: &CatheterTrackSettings, t: f64) -> Vector3<f64> {
    let c = Vector3::from(config.cube_center);
    let vertex = |i: usize| c + Vector3::from(CUBE_PATH[i]) * (config.cube_side / 2.0);
    let mut remaining = (t * config.speed).max(0.0);
    for i in 0..CUBE_PATH.len() - 1 {
        let (a, b) = (vertex(i), vertex(i + 1));
        let len = (b - a).norm();
        if remaining <= len {
            return a + (b - a) * (remaining / len);
        }
        remaining -= len;
    }
    vertex(CUBE_PATH.len() - 1)
}

/// The cube's path: its vertices in the order the target visits them, m.
///
/// # Example
/// ```
/// let c = steer_apps::catheter::CatheterTrackSettings::default();
/// let v = steer_apps::catheter::cube_vertices(&c);
/// let start: [f64; 3] = steer_apps::catheter::cube_target(&c, 0.0).into();
/// assert_eq!(v[0], start);
/// ```
pub fn cube_vertices(config: &CatheterTrackSettings) -> Vec<[f64; 3]> {
    let c = Vector3::from(config.cube_center);
    CUBE_PATH
        .iter()
        .map(|v| (c + Vector3::from(*v) * (config.cube_side / 2.0)).into())
        .collect()
}

fn path_duration(config: &CatheterTrackSettings) -> f64 {
    config.duration_s()
}

impl CatheterTrackSettings {
    /// How long the cube takes at the configured speed: 15 edges of one side each, s.
    ///
    /// # Example
    /// ```
    /// let c = steer_apps::catheter::CatheterTrackSettings::default();
    /// assert!((c.duration_s() - 75.0).abs() < 1e-9); // 150 mm at 2 mm/s
    /// ```
    pub fn duration_s(&self) -> f64 {
        (CUBE_PATH.len() - 1) as f64 * self.cube_side / self.speed
    }
}

/// The catheter's disturbance as a random walk: three states (named for the tip offset, m) and
/// the inputs `[L, B]`.
///
/// # Example
/// ```
/// use steer_framework::DiscretePlant;
/// let w = steer_apps::catheter::catheter_disturbance_walk();
/// assert_eq!(DiscretePlant::<3, 4>::inputs(&w)[0].name, "L");
/// ```
pub fn catheter_disturbance_walk() -> RandomWalk<3, 4> {
    RandomWalk::new(
        [
            Signal::new("dx", "m"),
            Signal::new("dy", "m"),
            Signal::new("dz", "m"),
        ],
        [
            Signal::new("L", "m"),
            Signal::new("Bx", "T"),
            Signal::new("By", "T"),
            Signal::new("Bz", "T"),
        ],
    )
}

/// Runs the cube, open or closed loop.
///
/// # Errors
/// [`StudyError`] for a failed solve, control update or estimator step.
///
/// # Example
/// ```no_run
/// let r = steer_apps::catheter::run_catheter_track(&steer_apps::catheter::CatheterTrackSettings::default())?;
/// assert!(r.mean_error_mm < 1.0);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_catheter_track(
    config: &CatheterTrackSettings,
) -> Result<CatheterTrackReport, StudyError> {
    run_catheter_loop(config, &mut UniformTruth::new(config))
}

/// The truth catheter: the default catheter with the configured stiffness, dipole and gravity.
pub(crate) fn truth_params(config: &CatheterTrackSettings) -> CatheterParams {
    let mut truth_params = CatheterParams::default_catheter();
    truth_params.ei *= config.stiffness_ratio;
    truth_params.gj *= config.stiffness_ratio;
    truth_params.dipole *= config.dipole_ratio;
    if !config.truth_gravity {
        truth_params.weight_per_length = Vector3::zeros();
        truth_params.magnet_weight = Vector3::zeros();
    }
    truth_params
}

/// Where the truth's tip is at each camera frame, given the held control.
pub(crate) trait CatheterTruth {
    /// The true tip at frame time `t` (`frame` s after the previous one) under the held control
    /// `u`; `update` is true on the frame where the control changed; `estimate` is where the
    /// tip was last seen.
    fn tip(
        &mut self,
        u: &SVector<f64, 4>,
        t: f64,
        frame: f64,
        update: bool,
        estimate: &Vector3<f64>,
    ) -> Result<Vector3<f64>, StudyError>;
}

/// The uniform field the controller asks for: quasi-static, so the tip moves only when the
/// control does.
pub(crate) struct UniformTruth {
    tip: CatheterTip,
    last: Option<Vector3<f64>>,
}

impl UniformTruth {
    /// The truth catheter of `config` in the uniform field of the command.
    pub(crate) fn new(config: &CatheterTrackSettings) -> Self {
        Self {
            tip: CatheterTip::new(truth_params(config), Disturbance::TipOffset),
            last: None,
        }
    }
}

impl CatheterTruth for UniformTruth {
    fn tip(
        &mut self,
        u: &SVector<f64, 4>,
        t: f64,
        _frame: f64,
        update: bool,
        _estimate: &Vector3<f64>,
    ) -> Result<Vector3<f64>, StudyError> {
        match self.last {
            Some(p) if !update => Ok(p),
            _ => {
                let p = self
                    .tip
                    .solve_at(&Vector3::zeros(), u, t)
                    .map_err(|e| StudyError::failed(format!("truth at t = {t:.2} s"), e))?
                    .tip_position;
                self.last = Some(p);
                Ok(p)
            }
        }
    }
}

/// The truth behind the runner's ports: the held control, and a 30 Hz camera on the true tip.
pub(crate) struct CatheterRig<'t> {
    truth: &'t mut dyn CatheterTruth,
    u: SVector<f64, 4>,
    /// The control changed since the last frame.
    updated: bool,
    /// Where the camera last saw the tip (the eMNS allocates there).
    seen: Vector3<f64>,
    /// The true tip at the last frame.
    tip: Vector3<f64>,
    rng: StdRng,
    camera_sigma: f64,
    frame: f64,
    next: usize,
    /// A failed truth solve, kept with its message for the report.
    failure: Option<String>,
}

impl<'t> CatheterRig<'t> {
    /// The truth holding `u0`, seen by the camera of `config` (its rate, noise and seed).
    pub(crate) fn new(
        truth: &'t mut dyn CatheterTruth,
        u0: SVector<f64, 4>,
        config: &CatheterTrackSettings,
    ) -> Self {
        Self {
            truth,
            u: u0,
            updated: false,
            seen: Vector3::zeros(),
            tip: Vector3::zeros(),
            rng: StdRng::seed_from_u64(config.seed),
            camera_sigma: config.camera_sigma,
            frame: 1.0 / config.camera_rate,
            next: 0,
            failure: None,
        }
    }

    /// The true tip at the last frame, m.
    pub(crate) fn true_tip(&self) -> Vector3<f64> {
        self.tip
    }

    /// The control it holds.
    #[cfg_attr(
        not(feature = "rig"),
        expect(dead_code, reason = "the rig simulator's")
    )]
    pub(crate) fn held(&self) -> SVector<f64, 4> {
        self.u
    }
}

impl Actuator<4> for CatheterRig<'_> {
    fn command(&mut self, u: &SVector<f64, 4>) -> Result<(), IoError> {
        self.u = *u;
        self.updated = true;
        Ok(())
    }
    fn safe_stop(&mut self) -> Result<(), IoError> {
        Ok(())
    }
}

impl Sensor<3> for CatheterRig<'_> {
    fn read(&mut self) -> Result<Stamped<SVector<f64, 3>>, IoError> {
        let t = self.next as f64 * self.frame;
        let tip = match self
            .truth
            .tip(&self.u, t, self.frame, self.updated, &self.seen)
        {
            Ok(tip) => tip,
            Err(e) => {
                let message = e.to_string();
                self.failure = Some(message.clone());
                return Err(IoError::Device {
                    device: "catheter truth".into(),
                    message,
                });
            }
        };
        self.updated = false;
        let noise = Vector3::from_fn(|_, _| {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            self.camera_sigma * z
        });
        self.tip = tip;
        self.seen = tip + noise;
        self.next += 1;
        Ok(Stamped {
            t,
            value: self.seen,
        })
    }
    fn next_stamp(&self) -> Option<f64> {
        Some(self.next as f64 * self.frame)
    }
}

/// Where the application learns the true tip it records.
pub(crate) enum TrueTip<'t> {
    /// From the in-process rig, at every camera frame.
    Rig(Shared<CatheterRig<'t>>),
    /// From sensor 1 of the runner (a rig simulator's true tip): each of its readings is a
    /// recorded frame.
    #[cfg_attr(
        not(feature = "rig"),
        expect(dead_code, reason = "runs over a rig only")
    )]
    Sensor,
}

/// Observed control of the tip and the disturbance observer, as the runner's application; it
/// records every frame.
pub(crate) struct CatheterApp<'r, 't> {
    config: &'r CatheterTrackSettings,
    controller: CatheterController,
    observer: Ekf<'r, RandomWalk<3, 4>, 3, 4, 0>,
    /// The observer's model (a refused reading rolls the observer back on it).
    model: &'r CatheterObserverModel,
    /// The plausibility gate on the tip readings.
    gate: Option<TipGate>,
    truth: TrueTip<'t>,
    u: SVector<f64, 4>,
    /// The last camera reading's time (the observer predicts from it).
    last_camera: Option<f64>,
    /// The last tip reading taken, m.
    last_tip: Option<[f64; 3]>,
    samples: Vec<CatheterTrackSample>,
    update_time: f64,
    updates: usize,
    horizon_sum: usize,
    limited: usize,
}

type CatheterController =
    ObservedController<RandomWalk<3, 4>, OutputTracking<CatheterTip, 3>, 3, 4, 0>;

/// What a catheter control step shows (on a rig's displays): the cube's target and the tip as
/// the observer last took it (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub(crate) struct CatheterStep {
    /// The target at the step, m.
    pub(crate) target: [f64; 3],
    /// The last tip reading the observer accepted, m.
    pub(crate) tip: Option<[f64; 3]>,
}

impl ClosedLoop<4> for CatheterApp<'_, '_> {
    type Record = CatheterStep;

    fn control(&mut self, t: f64) -> Result<(SVector<f64, 4>, CatheterStep), BoxError> {
        let d_hat = if self.config.closed_loop {
            self.observer.belief().mean
        } else {
            Vector3::zeros()
        };
        let clock = std::time::Instant::now();
        let up = self
            .controller
            .update(&d_hat, t)
            .map_err(|e| format!("control update at t = {t:.2} s: {e}"))?;
        self.update_time += clock.elapsed().as_secs_f64();
        self.updates += 1;
        self.horizon_sum += up.solution.steps;
        self.limited += usize::from(up.limited);
        self.u = up.u;
        let step = CatheterStep {
            target: cube_target(self.config, t).into(),
            tip: self.last_tip,
        };
        Ok((up.u, step))
    }

    fn measure(&mut self, sensor: usize, reading: &Stamped<&[f64]>) -> Result<(), BoxError> {
        let u = self.u;
        if sensor == 1 {
            // the simulator's true tip: a recorded frame
            let v = reading.value;
            self.record(reading.t, Vector3::new(v[0], v[1], v[2]));
            return Ok(());
        }
        if self.config.closed_loop {
            let before = (
                self.observer.belief(),
                self.observer.time(),
                self.last_camera,
            );
            let dt = match (&self.truth, self.last_camera) {
                // in process the frames are evenly spaced: one camera period
                (TrueTip::Rig(_), Some(_)) => Some(1.0 / self.config.camera_rate),
                (TrueTip::Sensor, Some(last)) => Some(reading.t - last),
                (_, None) => None,
            };
            if let Some(dt) = dt.filter(|dt| *dt > 0.0) {
                self.observer.predict(&u, dt)?;
            }
            let update = self.observer.correct(0, reading.value, &u)?;
            if let Some(gate) = self.gate
                && update.innovation.len() == 3
                && let Err(implausible) = gate.check_along(
                    &Vector3::from_column_slice(&update.innovation),
                    update.nis,
                    reading.t,
                )
            {
                // as if the reading had never come
                self.observer = Ekf::new(self.model, before.0, before.1, EkfSettings::default())?;
                self.last_camera = before.2;
                return Err(implausible.into());
            }
        }
        self.last_camera = Some(reading.t);
        self.last_tip = Some([reading.value[0], reading.value[1], reading.value[2]]);
        if let TrueTip::Rig(rig) = &self.truth {
            let tip = rig
                .with(|r| r.true_tip())
                .ok_or("the rig is in use while recording")?;
            self.record(reading.t, tip);
        }
        Ok(())
    }
}

impl<'r, 't> CatheterApp<'r, 't> {
    /// The application of `config` on `model` (from [`catheter_observer_model`]), starting
    /// from `u0`, recording the true tip from `truth`.
    pub(crate) fn new(
        config: &'r CatheterTrackSettings,
        model: &'r CatheterObserverModel,
        truth: TrueTip<'t>,
    ) -> Result<Self, StudyError> {
        Self::gated(config, model, truth, None)
    }

    /// [`CatheterApp::new`] that refuses a tip reading the gate finds implausible (the runner
    /// counts it as implausible; the observer is as it was before the reading).
    pub(crate) fn gated(
        config: &'r CatheterTrackSettings,
        model: &'r CatheterObserverModel,
        truth: TrueTip<'t>,
        gate: Option<TipGate>,
    ) -> Result<Self, StudyError> {
        let (controller, u0) = catheter_controller(config)?;
        // prior: ±10 mm of offset, or ±0.3 mN of force (≈ 5 mm of tip deflection here)
        let prior_sd = match config.disturbance {
            Disturbance::TipForce => 3e-4,
            _ => 1e-2,
        };
        let prior = Gaussian::new(Vector3::zeros(), Matrix3::identity() * prior_sd * prior_sd)
            .map_err(|e| StudyError::failed("prior", e))?;
        let observer = Ekf::new(model, prior, 0.0, EkfSettings::default())
            .map_err(|e| StudyError::failed("disturbance observer", e))?;
        let frames = (path_duration(config) * config.camera_rate).ceil() as usize;
        Ok(Self {
            config,
            controller,
            observer,
            model,
            gate,
            truth,
            u: u0,
            last_camera: None,
            last_tip: None,
            samples: Vec::with_capacity(frames + 1),
            update_time: 0.0,
            updates: 0,
            horizon_sum: 0,
            limited: 0,
        })
    }

    fn record(&mut self, t: f64, tip: Vector3<f64>) {
        self.samples.push(CatheterTrackSample {
            t,
            target: cube_target(self.config, t).into(),
            tip: tip.into(),
            controls: self.u.into(),
            disturbance: self.observer.belief().mean.into(),
        });
    }

    /// The report of what was recorded.
    pub(crate) fn report(self) -> CatheterTrackReport {
        let Self {
            config,
            samples,
            update_time,
            updates,
            horizon_sum,
            limited,
            ..
        } = self;
        let errors: Vec<f64> = samples
            .iter()
            .map(|s| (Vector3::from(s.tip) - Vector3::from(s.target)).norm() * 1e3)
            .collect();
        CatheterTrackReport {
            config: *config,
            // no frame with a true tip (a real rig): no error, not a zero one
            mean_error_mm: if errors.is_empty() {
                f64::NAN
            } else {
                errors.iter().sum::<f64>() / errors.len() as f64
            },
            max_error_mm: errors.iter().copied().reduce(f64::max).unwrap_or(f64::NAN),
            final_error_mm: errors.last().copied().unwrap_or(f64::NAN),
            mean_update_ms: update_time * 1e3 / updates.max(1) as f64,
            mean_horizon: horizon_sum as f64 / updates.max(1) as f64,
            limited_updates: limited,
            samples,
        }
    }
}

/// The controller's model: the default catheter without gravity (the truth differs).
fn model_params() -> CatheterParams {
    let mut model_params = CatheterParams::default_catheter();
    model_params.weight_per_length = Vector3::zeros();
    model_params.magnet_weight = Vector3::zeros();
    model_params.steps = 20;
    model_params
}

/// The observed controller of `config` and its first control: a straight rod at the first
/// target's length.
fn catheter_controller(
    config: &CatheterTrackSettings,
) -> Result<(CatheterController, SVector<f64, 4>), StudyError> {
    let cfg = *config;
    let tracking = OutputTracking::new(
        CatheterTip::new(model_params(), config.disturbance),
        SMatrix::<f64, 3, 3>::identity() / (config.target_sigma * config.target_sigma),
        move |_, t| cube_target(&cfg, t),
    )
    .map_err(|e| StudyError::failed("objective", e))?;
    let rate_weight = crate::observed_studies::first_and_field_rate_weight(config.rate_sigma);
    let problem = ControlProblem::new(
        catheter_disturbance_walk(),
        SVector::<f64, 0>::zeros(),
        config.control_dt,
        tracking,
        rate_weight,
    )
    .map_err(|e| StudyError::failed("problem", e))?;
    let bounds = ControlBounds {
        lower: SVector::from([
            config.length_limits[0],
            -config.field_limit,
            -config.field_limit,
            -config.field_limit,
        ]),
        upper: SVector::from([
            config.length_limits[1],
            config.field_limit,
            config.field_limit,
            config.field_limit,
        ]),
        rate: SVector::from([
            config.length_rate,
            config.field_rate,
            config.field_rate,
            config.field_rate,
        ]),
    };
    let u0 = catheter_start(config);
    let controller = ObservedController::new(problem.with_bounds(bounds)?, u0)
        .with_horizon(config.horizon)?
        .with_warm_start(config.warm_start);
    Ok((controller, u0))
}

/// The first control: a straight rod at the first target's length, no field.
pub(crate) fn catheter_start(config: &CatheterTrackSettings) -> SVector<f64, 4> {
    let start = cube_target(config, 0.0);
    SVector::from([start.x, 0.0, 0.0, 0.0])
}

/// The disturbance observer's model: a random walk seen through the model catheter's tip.
pub(crate) type CatheterObserverModel = StateSpaceModel<RandomWalk<3, 4>, 3, 4, 0>;

/// The disturbance observer's model of `config`.
pub(crate) fn catheter_observer_model(
    config: &CatheterTrackSettings,
) -> Result<CatheterObserverModel, StudyError> {
    Ok(StateSpaceModel::new(
        catheter_disturbance_walk(),
        SVector::<f64, 0>::zeros(),
        ProcessNoise::PerSecond(Matrix3::identity() * config.disturbance_sigma.powi(2)),
    )?
    .with_sensor(
        SensorModel::<_, 3>::new(
            "camera",
            CatheterTip::new(model_params(), Disturbance::TipOffset),
        ),
        DMatrix::identity(3, 3) * config.camera_sigma.powi(2),
    )?)
}

/// The duration the cube loop runs: whole camera frames over the path, s.
pub(crate) fn catheter_run_duration(config: &CatheterTrackSettings) -> f64 {
    let frame = 1.0 / config.camera_rate;
    (path_duration(config) / frame).ceil() * frame
}

/// The cube loop of [`run_catheter_track`] against any truth, through the runner.
pub(crate) fn run_catheter_loop(
    config: &CatheterTrackSettings,
    truth: &mut dyn CatheterTruth,
) -> Result<CatheterTrackReport, StudyError> {
    let observer_model = catheter_observer_model(config)?;
    let u0 = catheter_start(config);
    // the camera on the truth: the quasi-static rod settles at once, so a frame at a control
    // instant sees that step's command (`SlotOrder::ControlFirst`)
    let rig = Shared::new("catheter rig", CatheterRig::new(truth, u0, config));
    let mut app = CatheterApp::new(config, &observer_model, TrueTip::Rig(rig.clone()))?;
    let settings = RunSettings {
        slot_order: SlotOrder::ControlFirst,
        ..RunSettings::simulated(config.control_dt, catheter_run_duration(config))
    };
    let result = Runner::<4>::new(settings)
        .map(|r| {
            r.with_sensor::<_, 3>(rig.clone())
                .with_actuator::<_, 4>(rig.clone())
        })
        .and_then(|mut r| r.run(&mut app, &mut |_: &LogEntry<'_, CatheterStep>| Ok(())));
    if let Err(e) = result {
        // a failed truth solve surfaces with its own message
        let failure = rig.with(|r| r.failure.clone()).flatten();
        return Err(StudyError::Config(
            failure.unwrap_or_else(|| format!("catheter loop: {e}")),
        ));
    }
    Ok(app.report())
}
