//! The needle's closed loop through an eMNS: the law's field command is allocated to coil
//! currents at the EKF's tip estimate, the simulated drivers follow with their L/R dynamics, and
//! the truth integrates the field of the *actual* currents at the *true* tip (its gradient is
//! reported as the force on the tip magnet).

use std::cell::Cell;

use nalgebra::{SVector, Vector3};
use serde::Serialize;
use steer_emns::{
    AllocationSettings, Calibration, CoilArray, CoilLimits, CoilModel, CurrentDriver, FieldFit,
    GradientRequest, SimulatedDriver, mpem::coil_field,
};
use steer_framework::{Actuator, IoError, ModelError, Plant, Scalar, Sensor, Signal, Stamped};
use steer_needle_steering::SteeringLimits;
use steer_needle_steering::paths::{Path, PathPoint};
use steer_plants::{FullState, TipNeedle, tip_needle::DEFAULT_KAPPA_PER_TESLA};
use steer_runner::SimulatedPlant;

use super::tracking::{TrackedDevice, checked, close_loop, truth_noise};
use super::{StudyError, TrackReport, TrackSettings, run_track_path};

/// The coils a loop through an eMNS needs (the truth plant's inputs are `[v, I_0 … I_7]`).
pub const EMNS_COILS: usize = 8;

/// The tip needle in the field of an eMNS: `u = [v, I_0 … I_7]`, the field at the tip is the
/// calibration's `Σ I_k b_k(p)` (plus its offset), then [`TipNeedle`]'s kinematics.
#[derive(Debug, Clone, Copy)]
struct EmnsTipNeedle<'c> {
    calibration: &'c Calibration,
}

const INPUTS: [Signal; EMNS_COILS + 1] = [
    Signal::new("v", "m/s"),
    Signal::new("I0", "A"),
    Signal::new("I1", "A"),
    Signal::new("I2", "A"),
    Signal::new("I3", "A"),
    Signal::new("I4", "A"),
    Signal::new("I5", "A"),
    Signal::new("I6", "A"),
    Signal::new("I7", "A"),
];

impl Plant<6, { EMNS_COILS + 1 }, 1> for EmnsTipNeedle<'_> {
    fn states(&self) -> [Signal; 6] {
        TipNeedle::default().states()
    }
    fn inputs(&self) -> [Signal; EMNS_COILS + 1] {
        INPUTS
    }
    fn parameters(&self) -> [Signal; 1] {
        TipNeedle::default().parameters()
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 6>,
        u: &SVector<D, { EMNS_COILS + 1 }>,
        p: &SVector<D, 1>,
        t: f64,
    ) -> Result<SVector<D, 6>, ModelError> {
        let tip = Vector3::new(x[0], x[1], x[2]);
        let mut b = self
            .calibration
            .offset
            .as_ref()
            .map_or_else(Vector3::zeros, |o| coil_field(o, &tip));
        for (k, coil) in self.calibration.coils.iter().enumerate() {
            b += coil_field(coil, &tip) * u[k + 1];
        }
        TipNeedle::default().derivative(x, &SVector::from([u[0], b[0], b[1], b[2]]), p, t)
    }
}

/// Settings of the loop through an eMNS.
///
/// # Example
/// ```
/// let s = steer_apps::coils::EmnsSettings::default();
/// assert_eq!((s.max_current_a, s.substeps), (60.0, 6));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EmnsSettings {
    /// Each coil and its amplifier.
    pub coil: CoilModel,
    /// Largest current per coil, A (also the driver's limit).
    pub max_current_a: f64,
    /// What the gradient may be.
    pub gradient: GradientRequest,
    /// Driver and truth steps per camera period.
    pub substeps: usize,
    /// Dipole moment of the tip magnet, A·m² (1 × 7 mm NdFeB: B_r V/μ₀ ≈ 5.7e-3).
    pub tip_moment_a_m2: f64,
    /// Margin kept inside the calibrated box when placing the scenario, m.
    pub margin_m: f64,
}

/// The coils of the simulated rigs: the default cored coil (1 Ω, 50 mH) behind a 120 V, 60 A
/// amplifier slewing at 2 kA/s.
pub(crate) fn rig_coil() -> CoilModel {
    CoilModel {
        max_current_a: 60.0,
        max_voltage_v: 120.0,
        slew_a_per_s: 2000.0,
        ..CoilModel::default()
    }
}

impl Default for EmnsSettings {
    fn default() -> Self {
        Self {
            coil: rig_coil(),
            max_current_a: 60.0,
            gradient: GradientRequest::Free,
            substeps: 6,
            tip_moment_a_m2: 5.7e-3,
            margin_m: 5e-4,
        }
    }
}

/// Outcome of [`run_track_emns`].
#[derive(Debug, Clone, Serialize)]
pub struct EmnsTrackReport {
    /// The calibration's name.
    pub system_name: String,
    /// Where the scenario was placed (its start), m, and how much of it fits the calibrated box.
    pub start_m: [f64; 3],
    /// Length of the scenario tracked, m, and its full length.
    pub tracked_length_m: f64,
    /// Full length of the scenario, m.
    pub scenario_length_m: f64,
    /// The run through the eMNS.
    pub emns: TrackReport,
    /// The same path with the uniform field the law asks for (no coils).
    pub uniform: TrackReport,
    /// Largest |I| of any coil, A.
    pub peak_current_a: f64,
    /// RMS current over coils and time, A.
    pub rms_current_a: f64,
    /// Mean and largest total power Σ R I², W.
    pub mean_power_w: f64,
    /// Largest total power, W.
    pub peak_power_w: f64,
    /// Field commands out of reach of the currents (the best fit was applied).
    pub saturated_commands: usize,
    /// Insertion speeds clipped to `[0, 5.6]` mm/s.
    pub clipped_speeds: usize,
    /// Field commands.
    pub commands: usize,
    /// Mean and largest `|B_true(p_true, I_actual) − B_commanded|`, T (allocation at the
    /// estimate, driver lag).
    pub mean_field_error_t: f64,
    /// Largest field error, T.
    pub max_field_error_t: f64,
    /// Mean and largest gradient force on the tip magnet, N.
    pub mean_force_n: f64,
    /// Largest gradient force, N.
    pub max_force_n: f64,
    /// Peak coil temperature, °C.
    pub peak_temperature_c: f64,
}

/// The scenario placed in the calibrated box: started `margin` inside its `z` face at the
/// box's centre in `x` and `y`, and cut where it first leaves the box.
pub(crate) struct Placed<P> {
    inner: P,
    /// Where the scenario moved, m.
    pub(crate) offset: Vector3<f64>,
    length: f64,
}

impl<P: std::ops::Deref<Target = dyn Path> + Send + Sync> Path for Placed<P> {
    fn length(&self) -> f64 {
        self.length
    }
    fn at(&self, sigma: f64) -> PathPoint {
        let pt = self.inner.at(sigma.min(self.length));
        PathPoint {
            p: pt.p + self.offset,
            ..pt
        }
    }
}

pub(crate) fn place<P: std::ops::Deref<Target = dyn Path>>(
    path: P,
    calibration: &Calibration,
    margin: f64,
) -> Result<Placed<P>, StudyError> {
    let w = calibration.workspace.unwrap_or([[-0.15, 0.15]; 3]);
    let start = path.at(0.0).p;
    let target = Vector3::new(
        0.5 * (w[0][0] + w[0][1]),
        0.5 * (w[1][0] + w[1][1]),
        w[2][0] + margin,
    );
    let offset = target - start;
    let inside = |p: &Vector3<f64>| {
        (0..3).all(|i| p[i] >= w[i][0] + margin * 0.5 && p[i] <= w[i][1] - margin * 0.5)
    };
    let step = 1e-4;
    let n = (path.length() / step).ceil() as usize;
    let mut length = path.length();
    for k in 0..=n {
        let s = (k as f64 * step).min(path.length());
        if !inside(&(path.at(s).p + offset)) {
            length = s - step;
            break;
        }
    }
    if length < 5e-3 {
        return Err(StudyError::Config(format!(
            "less than 5 mm of the scenario fits the calibrated box of {}",
            calibration.system_name
        )));
    }
    Ok(Placed {
        inner: path,
        offset,
        length,
    })
}

/// The simulated rig: truth needle in the eMNS field of the actual currents, coil drivers,
/// allocation at the estimated tip.
pub(crate) struct EmnsDevice<'c> {
    plant: SimulatedPlant<EmnsTipNeedle<'c>, FullState<6>, 6, { EMNS_COILS + 1 }, 1, 6>,
    array: CoilArray<SimulatedDriver>,
    calibration: &'c Calibration,
    tip: &'c Cell<[f64; 3]>,
    settings: EmnsSettings,
    sub_dt: f64,
    v: f64,
    field_cmd: Vector3<f64>,
    saturate: bool,
    clipped_speeds: usize,
    stats: Stats,
}

/// Currents and the gradient force on the tip over a run through an eMNS (shared by the
/// needle and the catheter loops).
#[derive(Debug, Default)]
pub(crate) struct CoilUse {
    samples: usize,
    peak_current: f64,
    sum_current2: f64,
    sum_force: f64,
    max_force: f64,
}

impl CoilUse {
    /// Records one sample of the coil currents (A) and the force on the tip (N).
    pub(crate) fn record(&mut self, currents: &[f64], force: f64) {
        self.samples += 1;
        self.peak_current = currents
            .iter()
            .fold(self.peak_current, |m, i| m.max(i.abs()));
        self.sum_current2 += currents.iter().map(|i| i * i).sum::<f64>() / currents.len() as f64;
        self.sum_force += force;
        self.max_force = self.max_force.max(force);
    }

    fn n(&self) -> f64 {
        self.samples.max(1) as f64
    }

    /// Largest |I|, A.
    pub(crate) fn peak_current_a(&self) -> f64 {
        self.peak_current
    }

    /// RMS current over coils and samples, A.
    pub(crate) fn rms_current_a(&self) -> f64 {
        (self.sum_current2 / self.n()).sqrt()
    }

    /// Mean force, N.
    pub(crate) fn mean_force_n(&self) -> f64 {
        self.sum_force / self.n()
    }

    /// Largest force, N.
    pub(crate) fn max_force_n(&self) -> f64 {
        self.max_force
    }
}

#[derive(Default)]
struct Stats {
    coils: CoilUse,
    sum_power: f64,
    peak_power: f64,
    sum_field_error: f64,
    max_field_error: f64,
    peak_temperature: f64,
}

impl Actuator<4> for EmnsDevice<'_> {
    fn command(&mut self, u: &SVector<f64, 4>) -> Result<(), IoError> {
        let mut v = u[0];
        if self.saturate {
            let s = SteeringLimits::thesis();
            let c = v.clamp(0.0, s.v_max);
            if c.to_bits() != v.to_bits() {
                self.clipped_speeds += 1;
                v = c;
            }
        }
        let tip = self.tip.get();
        self.array.set_tip(Vector3::new(tip[0], tip[1], tip[2]));
        let b = SVector::from([u[1], u[2], u[3]]);
        self.array.command(&b)?;
        self.v = v;
        self.field_cmd = Vector3::new(u[1], u[2], u[3]);
        Ok(())
    }
    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.array.safe_stop()?;
        self.plant.safe_stop()
    }
}

impl Sensor<6> for EmnsDevice<'_> {
    fn next_stamp(&self) -> Option<f64> {
        // a frame is the last of `substeps` plant samples (summed as the plant steps its clock)
        let first = self.plant.next_stamp()?;
        Some((1..self.settings.substeps).fold(first, |t, _| t + self.sub_dt))
    }

    fn read(&mut self) -> Result<Stamped<SVector<f64, 6>>, IoError> {
        let mut last = None;
        for _ in 0..self.settings.substeps {
            self.array.driver_mut().advance(self.sub_dt);
            let currents = self.array.driver().measured_currents();
            let mut u = SVector::<f64, { EMNS_COILS + 1 }>::zeros();
            u[0] = self.v;
            for (k, i) in currents.iter().enumerate() {
                u[k + 1] = *i;
            }
            if !self.plant.is_stopped() {
                self.plant.command(&u)?;
            }
            last = Some(self.plant.read()?);
            self.record(&currents)?;
        }
        last.ok_or_else(|| IoError::Device {
            device: "eMNS rig".into(),
            message: "no sub-steps".into(),
        })
    }
}

impl EmnsDevice<'_> {
    fn record(&mut self, currents: &[f64]) -> Result<(), IoError> {
        let x = self.plant.state();
        let (p, h) = (
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        );
        let at = self
            .calibration
            .field_and_gradient(currents, &p, true)
            .map_err(|e| IoError::Device {
                device: "eMNS rig".into(),
                message: e.to_string(),
            })?;
        let s = &mut self.stats;
        let r = self.settings.coil.resistance_ohm;
        let power: f64 = currents.iter().map(|i| r * i * i).sum();
        s.sum_power += power;
        s.peak_power = s.peak_power.max(power);
        let field_error = (at.field - self.field_cmd).norm();
        s.sum_field_error += field_error;
        s.max_field_error = s.max_field_error.max(field_error);
        let force = at
            .force(&(h.normalize() * self.settings.tip_moment_a_m2))
            .norm();
        s.coils.record(currents, force);
        s.peak_temperature = self
            .array
            .driver()
            .temperatures_c()
            .iter()
            .fold(s.peak_temperature, |m, t| m.max(*t));
        Ok(())
    }
}

impl TrackedDevice for EmnsDevice<'_> {
    fn truth(&self) -> SVector<f64, 6> {
        *self.plant.state()
    }
    fn clipped(&self) -> usize {
        self.clipped_speeds + self.array.saturations().len()
    }
}

/// The needle loop drives eight coils with at least one driver step per frame.
fn check_emns(calibration: &Calibration, settings: &EmnsSettings) -> Result<(), StudyError> {
    if calibration.coils.len() != EMNS_COILS {
        return Err(StudyError::Config(format!(
            "the needle loop through an eMNS drives {EMNS_COILS} coils; {} has {}",
            calibration.system_name,
            calibration.coils.len()
        )));
    }
    if settings.substeps == 0 {
        return Err(StudyError::Config("at least one sub-step".into()));
    }
    Ok(())
}

/// The simulated needle rig through the coils of `calibration` from `x0`: the truth in the field
/// of the actual currents, the drivers, and the allocation at the tip last seen in `tip`.
pub(crate) fn emns_device<'c>(
    cfg: &TrackSettings,
    calibration: &'c Calibration,
    settings: &EmnsSettings,
    x0: SVector<f64, 6>,
    tip: &'c Cell<[f64; 3]>,
) -> Result<EmnsDevice<'c>, StudyError> {
    check_emns(calibration, settings)?;
    let plant = EmnsTipNeedle { calibration };
    let camera = FullState::new(plant.states());
    let mut truth = SimulatedPlant::new(
        plant,
        camera,
        x0,
        SVector::from([DEFAULT_KAPPA_PER_TESLA]),
        cfg.camera_hz * settings.substeps as f64,
        cfg.seed,
    )
    .map_err(|e| StudyError::failed("truth", e))?;
    if let Some(noise) = truth_noise(cfg) {
        truth = truth
            .with_process_noise(nalgebra::SMatrix::from_diagonal(&noise.q_per_second))
            .map_err(|e| StudyError::failed("truth", e))?
            .with_sensor_noise(noise.camera_std);
    }
    let mut driver = SimulatedDriver::new(
        vec![
            CoilModel {
                max_current_a: settings.max_current_a,
                ..settings.coil
            };
            EMNS_COILS
        ],
        0.5,
    );
    driver.enable();
    let array = CoilArray::new(
        calibration.clone(),
        driver,
        AllocationSettings {
            limits: CoilLimits::uniform(EMNS_COILS, settings.max_current_a),
            fit: FieldFit::Exact,
        },
        settings.gradient,
        cfg.saturate,
    );
    Ok(EmnsDevice {
        plant: truth,
        array,
        calibration,
        tip,
        settings: *settings,
        sub_dt: 1.0 / (cfg.camera_hz * settings.substeps as f64),
        v: 0.0,
        field_cmd: Vector3::zeros(),
        saturate: cfg.saturate,
        clipped_speeds: 0,
        stats: Stats::default(),
    })
}

/// Runs `cfg`'s scenario through the eMNS of `calibration` (8 coils), placed in its calibrated
/// box, and the same placed path with a uniform field for comparison.
///
/// # Errors
/// [`StudyError::Config`] for a calibration without 8 coils or a box too small for 5 mm of the
/// scenario; otherwise as [`run_track_path`] (a refused field command ends the run when
/// `cfg.saturate` is off).
///
/// # Example
/// ```no_run
/// use steer_apps::coils::{run_track_emns, EmnsSettings};
/// use steer_apps::needle::{TrackSettings, TrackTrajectory};
/// let cal = steer_emns::Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/emns/clinical_cube8.yaml").as_ref())?;
/// let r = run_track_emns(&TrackSettings::new(TrackTrajectory::Cube), &cal, &EmnsSettings::default())?;
/// println!("{} vs {} mm", r.emns.avg_error_mm, r.uniform.avg_error_mm);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run_track_emns(
    cfg: &TrackSettings,
    calibration: &Calibration,
    settings: &EmnsSettings,
) -> Result<EmnsTrackReport, StudyError> {
    check_emns(calibration, settings)?;
    let scenario = cfg.trajectory.path()?;
    let placed = place(scenario.as_ref(), calibration, settings.margin_m)?;
    let mut x0 = cfg.trajectory.start_state(scenario.as_ref());
    for i in 0..3 {
        x0[i] += placed.offset[i];
    }
    let uniform = run_track_path(
        &TrackSettings {
            allow_infeasible: true,
            ..*cfg
        },
        &placed,
        x0,
    )?;
    let feasibility = checked(cfg, &placed)?;
    let tip = Cell::new([x0[0], x0[1], x0[2]]);
    let device = emns_device(cfg, calibration, settings, x0, &tip)?;
    let (emns, device) = close_loop(
        cfg,
        &placed,
        x0,
        feasibility,
        device,
        Some(&tip),
        None,
        None,
    )?;
    let s = &device.stats;
    let n = s.coils.n();
    Ok(EmnsTrackReport {
        system_name: calibration.system_name.clone(),
        start_m: [x0[0], x0[1], x0[2]],
        tracked_length_m: placed.length,
        scenario_length_m: scenario.length(),
        emns,
        uniform,
        peak_current_a: s.coils.peak_current_a(),
        rms_current_a: s.coils.rms_current_a(),
        mean_power_w: s.sum_power / n,
        peak_power_w: s.peak_power,
        saturated_commands: device.array.saturations().len(),
        clipped_speeds: device.clipped_speeds,
        commands: device.array.commands(),
        mean_field_error_t: s.sum_field_error / n,
        max_field_error_t: s.max_field_error,
        mean_force_n: s.coils.mean_force_n(),
        max_force_n: s.coils.max_force_n(),
        peak_temperature_c: s.peak_temperature,
    })
}
