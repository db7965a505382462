//! The catheter's cube through an eMNS: each field command is allocated to coil currents where
//! the camera last saw the tip, the simulated drivers follow, and the truth rod is solved in the
//! field *and gradient* of the actual currents at its true tip (the gradient pulls on the tip
//! magnet as a force), by a fixed-point iteration on the tip position.

use nalgebra::{SVector, Vector3};
use serde::Serialize;
use steer_emns::{
    AllocationSettings, Calibration, CoilArray, CoilLimits, CoilModel, CurrentDriver, FieldFit,
    GradientRequest, SimulatedDriver,
};
use steer_framework::Actuator;
use steer_plants::catheter::{
    CatheterInput, CatheterParams, CatheterSolution, SolveSettings, solve, solve_with_continuation,
};

use super::catheter_track::{CatheterTruth, run_catheter_loop, truth_params};
use super::emns_track::CoilUse;
use super::{CatheterTrackReport, CatheterTrackSettings, StudyError, run_catheter_track};

/// Settings of the catheter loop through an eMNS.
///
/// # Example
/// ```
/// let s = steer_apps::catheter::CatheterEmnsSettings::default();
/// assert_eq!(s.substeps, 4);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CatheterEmnsSettings {
    /// Each coil and its amplifier.
    pub coil: CoilModel,
    /// Largest current per coil, A.
    pub max_current_a: f64,
    /// What the gradient may be when allocating.
    pub gradient: GradientRequest,
    /// Driver steps per camera frame.
    pub substeps: usize,
    /// Largest fixed-point iterations on the tip position per frame.
    pub iterations: usize,
}

impl Default for CatheterEmnsSettings {
    fn default() -> Self {
        Self {
            coil: super::emns_track::rig_coil(),
            max_current_a: 60.0,
            gradient: GradientRequest::Free,
            substeps: 4,
            iterations: 6,
        }
    }
}

/// Outcome of [`run_catheter_track_emns`].
#[derive(Debug, Clone, Serialize)]
pub struct CatheterEmnsReport {
    /// The calibration's name.
    pub system_name: String,
    /// Where the catheter's base sits in the eMNS's frame, m (the cube's centre at the
    /// calibrated box's centre).
    pub base_m: [f64; 3],
    /// The run through the coils.
    pub emns: CatheterTrackReport,
    /// The same run with the uniform field the controller asks for.
    pub uniform: CatheterTrackReport,
    /// Largest |I|, A, and the RMS over coils and frames.
    pub peak_current_a: f64,
    /// RMS current, A.
    pub rms_current_a: f64,
    /// Mean and largest gradient force on the tip magnet, N.
    pub mean_force_n: f64,
    /// Largest gradient force, N.
    pub max_force_n: f64,
    /// Field commands out of reach (the best fit was applied).
    pub saturated_commands: usize,
    /// Frames whose fixed point did not settle to 1 µm within the iterations.
    pub unsettled_frames: usize,
}

pub(crate) struct EmnsTruth<'c> {
    params: CatheterParams,
    settings: SolveSettings,
    calibration: &'c Calibration,
    array: CoilArray<SimulatedDriver>,
    base: Vector3<f64>,
    substeps: usize,
    iterations: usize,
    warm: Option<CatheterSolution>,
    tip: Vector3<f64>,
    frames: usize,
    coils: CoilUse,
    unsettled: usize,
}

impl CatheterTruth for EmnsTruth<'_> {
    fn tip(
        &mut self,
        u: &SVector<f64, 4>,
        t: f64,
        frame: f64,
        update: bool,
        estimate: &Vector3<f64>,
    ) -> Result<Vector3<f64>, StudyError> {
        if update {
            let seen = if self.frames == 0 {
                self.tip
            } else {
                *estimate
            };
            self.array.set_tip(seen + self.base);
            self.array
                .command(&SVector::from([u[1], u[2], u[3]]))
                .map_err(|e| StudyError::failed(format!("field command at t = {t:.2} s"), e))?;
        }
        if self.frames > 0 {
            for _ in 0..self.substeps {
                self.array
                    .driver_mut()
                    .advance(frame / self.substeps as f64);
            }
        } else {
            // the first frame: the coils settle on the first command (the run starts at rest)
            self.array.driver_mut().advance(0.5);
        }
        let currents = self.array.driver().measured_currents();
        let mut settled = false;
        let mut force = 0.0;
        for _ in 0..self.iterations {
            let at = self
                .calibration
                .field_and_gradient(&currents, &(self.tip + self.base), true)
                .map_err(|e| StudyError::failed(format!("field at t = {t:.2} s"), e))?;
            let input = CatheterInput {
                field_gradient: at.gradient,
                ..CatheterInput::new(u[0], at.field)
            };
            let solved = match self
                .warm
                .as_ref()
                .map(|w| solve(&self.params, &input, Some(w), &self.settings))
            {
                Some(Ok(s)) => s,
                _ => solve_with_continuation(&self.params, &input, 8, &self.settings)
                    .map_err(|e| StudyError::failed(format!("truth solve at t = {t:.2} s"), e))?,
            };
            let moved = (solved.tip_position - self.tip).norm();
            self.tip = solved.tip_position;
            force = at.force(&(solved.end_rotation * self.params.dipole)).norm();
            self.warm = Some(solved);
            if moved < 1e-6 {
                settled = true;
                break;
            }
        }
        self.unsettled += usize::from(!settled);
        self.frames += 1;
        self.coils.record(&currents, force);
        Ok(self.tip)
    }
}

/// The catheter's truth behind the coils of `calibration`: its base placed so that the cube's
/// centre is the calibrated box's centre, the drivers, and the allocation where the tip was seen.
pub(crate) fn emns_truth<'c>(
    config: &CatheterTrackSettings,
    calibration: &'c Calibration,
    settings: &CatheterEmnsSettings,
) -> Result<EmnsTruth<'c>, StudyError> {
    if settings.substeps == 0 || settings.iterations == 0 {
        return Err(StudyError::Config(
            "sub-steps and iterations must be at least one".into(),
        ));
    }
    let k = calibration.coils.len();
    let w = calibration.workspace.unwrap_or([[-0.15, 0.15]; 3]);
    let centre = Vector3::new(
        0.5 * (w[0][0] + w[0][1]),
        0.5 * (w[1][0] + w[1][1]),
        0.5 * (w[2][0] + w[2][1]),
    );
    let base = centre - Vector3::from(config.cube_center);
    let mut driver = SimulatedDriver::new(
        vec![
            CoilModel {
                max_current_a: settings.max_current_a,
                ..settings.coil
            };
            k
        ],
        0.5,
    );
    driver.enable();
    let array = CoilArray::new(
        calibration.clone(),
        driver,
        AllocationSettings {
            limits: CoilLimits::uniform(k, settings.max_current_a),
            fit: FieldFit::Exact,
        },
        settings.gradient,
        true,
    );
    Ok(EmnsTruth {
        params: truth_params(config),
        settings: SolveSettings::default(),
        calibration,
        array,
        base,
        substeps: settings.substeps,
        iterations: settings.iterations,
        warm: None,
        tip: Vector3::from(config.cube_center),
        frames: 0,
        coils: CoilUse::default(),
        unsettled: 0,
    })
}

/// Runs the catheter's cube through the eMNS of `calibration`, with the base placed so that
/// the cube's centre is the calibrated box's centre, and the same cube with a uniform field.
///
/// # Errors
/// [`StudyError`] from a solve, a refused field command (out of reach with saturation off is
/// not possible here: the array saturates and counts) or the loop.
///
/// # Example
/// ```no_run
/// let cal = steer_emns::Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/emns/octomag.yaml").as_ref())?;
/// let r = steer_apps::catheter::run_catheter_track_emns(
///     &steer_apps::catheter::CatheterTrackSettings::default(), &cal, &Default::default())?;
/// println!("{} mm vs {} mm", r.emns.mean_error_mm, r.uniform.mean_error_mm);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run_catheter_track_emns(
    config: &CatheterTrackSettings,
    calibration: &Calibration,
    settings: &CatheterEmnsSettings,
) -> Result<CatheterEmnsReport, StudyError> {
    if settings.substeps == 0 || settings.iterations == 0 {
        return Err(StudyError::Config(
            "sub-steps and iterations must be at least one".into(),
        ));
    }
    let uniform = run_catheter_track(config)?;
    let mut truth = emns_truth(config, calibration, settings)?;
    let base = truth.base;
    let emns = run_catheter_loop(config, &mut truth)?;
    Ok(CatheterEmnsReport {
        system_name: calibration.system_name.clone(),
        base_m: [base.x, base.y, base.z],
        emns,
        uniform,
        peak_current_a: truth.coils.peak_current_a(),
        rms_current_a: truth.coils.rms_current_a(),
        mean_force_n: truth.coils.mean_force_n(),
        max_force_n: truth.coils.max_force_n(),
        saturated_commands: truth.array.saturations().len(),
        unsettled_frames: truth.unsettled,
    })
}
