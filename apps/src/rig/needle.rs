//! `needle track --rig`: the tracking loop driving a needle rig over OpenIGTLink with the code
//! that would drive hardware.

use std::sync::atomic::Ordering;
use std::time::Instant;

use nalgebra::SVector;
use serde::Serialize;
use steer_framework::{Actuator, Sensor};
use steer_igtl::{Extract, IgtlActuator, IgtlSensor, LockStepSync, SlicerStream};
use steer_needle_steering::paths::Path;
use steer_runner::{LogEntry, RunError, RunSummary, Runner, SharedClock};

use super::outcome::{RigLinkReport, rig_outcome};
use super::{RigFile, RigPlant, TRUE_TIP_DEVICE};
use crate::StudyError;
use crate::emns_track::place;
use crate::tracking::{
    TrackSettings, TrackStep, TrackTrajectory, estimator, gated_tracker, lyapunov_law_within,
};

/// Where an eMNS rig places the scenario in its calibrated box: 5 mm inside (as `needle track
/// --emns` does).
const EMNS_MARGIN_M: f64 = 5e-3;

/// The path a needle rig tracks and the needle's start `[p; h]`: the scenario's, placed in the
/// calibrated box (and cut where it leaves it) when the rig has an eMNS, as `rig-sim` places
/// its needle.
///
/// # Errors
/// [`StudyError::Config`] for an unreadable calibration or a box too small for the scenario.
///
/// # Example
/// ```
/// use steer_apps::rig::{needle_rig_scenario, RigFile};
/// use steer_apps::needle::TrackTrajectory;
/// let rig = RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rigs/sim.toml").as_ref())?;
/// let (path, x0) = needle_rig_scenario(&rig, TrackTrajectory::Cube)?;
/// assert!((path.at(0.0).p.x - x0[0]).abs() < 0.01);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn needle_rig_scenario(
    rig: &RigFile,
    trajectory: TrackTrajectory,
) -> Result<(Box<dyn Path>, SVector<f64, 6>), StudyError> {
    let scenario = trajectory.path()?;
    let mut x0 = trajectory.start_state(scenario.as_ref());
    match rig.emns_calibration()? {
        None => Ok((scenario, x0)),
        Some(cal) => {
            let placed = place(scenario, &cal, EMNS_MARGIN_M)?;
            for i in 0..3 {
                x0[i] += placed.offset[i];
            }
            Ok((Box::new(placed), x0))
        }
    }
}

/// `needle track --rig`: the tracking loop (EKF and Lyapunov law) over OpenIGTLink against the
/// rig of `rig`, on the wall clock (times the rig's `speed_up`). The law is always held to the
/// rig file's limits (`max_field_t`, `max_speed_m_per_s`), whatever `cfg.saturate` says: the rig
/// would refuse a command beyond them. Each step's record carries the
/// true tip when the rig publishes [`TRUE_TIP_DEVICE`] (a simulator does). With `slicer`, the
/// planned path goes to 3D Slicer's OpenIGTLinkIF server at that address once, then the
/// estimated tip and the target at every step ([`SlicerStream`]).
///
/// # Errors
/// [`StudyError::Config`] when the rig cannot be reached; [`StudyError::RigRun`] when the run
/// fails or its STOP is not acknowledged (the devices are stopped first; the error says
/// whether STOP was acknowledged).
///
/// # Example
/// The straight line with its 4 mm offset against a simulated rig in lock step (the verdict does
/// not depend on the machine's speed):
/// ```
/// use std::sync::atomic::Ordering;
/// use steer_apps::needle::{TrackSettings, TrackTrajectory};
/// use steer_apps::rig::{run_track_rig, spawn_rig, RigFaults, RigFile, RigStart};
/// let mut rig = RigFile::parse("[link]\naddress = \"127.0.0.1:0\"\n[tracker]\ndevice = \"Tip\"\nrate_hz = 30.0\n\
///     [field]\ndevice = \"Field\"\nmax_field_t = 0.043\nmax_speed_m_per_s = 0.0056\n[simulation]\nlock_step = true\n", "rig.toml")?;
/// let cfg = TrackSettings { saturate: true, ..TrackSettings::new(TrackTrajectory::StraightOffset) };
/// let path = cfg.trajectory.path()?;
/// let x0 = cfg.trajectory.start_state(path.as_ref());
/// let (addr, stop, sim) = spawn_rig(&rig, RigStart::Needle(cfg.trajectory), 120.0, RigFaults::default())?;
/// rig.link.address = addr.link.to_string();
/// let report = run_track_rig(&cfg, path.as_ref(), x0, &rig, None)?;
/// stop.store(true, Ordering::Relaxed);
/// let served = sim.join().map_err(|_| "the rig's thread panicked")??;
/// assert!(report.completed && report.stop_acknowledged && served.stopped);
/// assert!(report.final_error_mm.is_some_and(|e| e < 1.0)); // the offset is steered out
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run_track_rig(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    rig: &RigFile,
    slicer: Option<std::net::SocketAddr>,
) -> Result<RigTrackReport, StudyError> {
    rig.require(RigPlant::Needle)?;
    if let Some(ros2) = &rig.ros2 {
        return super::ros2_track::run_needle(cfg, path, x0, rig, ros2, slicer);
    }
    let address = rig.address()?;
    let sync = LockStepSync::new();
    let camera = IgtlSensor::<6>::connect(
        rig.sensor_link(address, &rig.tracker.device, true, &sync),
        Extract::Pose,
    )
    .map_err(|e| StudyError::failed("rig", e))?;
    let truth = IgtlSensor::<6>::connect(
        rig.sensor_link(address, TRUE_TIP_DEVICE, false, &sync),
        Extract::Pose,
    )
    .map_err(|e| StudyError::failed("rig", e))?;
    let field = IgtlActuator::<4>::connect(rig.link_to(address, &rig.field.device, false))
        .map_err(|e| StudyError::failed("rig", e))?;
    let field_counts = field.counts_handle();
    let tracker_counts = camera.counts_handle();
    let mut view = slicer_view(slicer, &path_points(path))?;
    let mut slicer_failures = 0usize;
    let wall = Instant::now();
    let clock = rig
        .simulation
        .lock_step
        .then(|| field.lock_step_clock(sync.clone()));
    let (result, steps) = drive_needle(
        cfg,
        path,
        x0,
        rig,
        camera,
        truth,
        field,
        clock,
        |t, shown| {
            // the display is not part of the loop: a failed frame is counted, not fatal
            if !show_in_slicer(view.as_mut(), t, shown.step) {
                slicer_failures += 1;
            }
        },
    )?;
    let (summary, link) = rig_outcome(result, &field_counts)?;
    let refused = tracker_counts.refused.load(Ordering::Relaxed)
        + tracker_counts.ignored.load(Ordering::Relaxed);
    Ok(needle_report(
        &summary,
        &steps,
        wall,
        slicer_failures,
        refused,
        link,
    ))
}

/// 3D Slicer's view at `slicer`, if any, shown the planned path once.
///
/// # Errors
/// [`StudyError::Config`] when 3D Slicer cannot be reached.
pub(super) fn slicer_view(
    slicer: Option<std::net::SocketAddr>,
    points: &[[f64; 3]],
) -> Result<Option<SlicerStream>, StudyError> {
    let Some(addr) = slicer else {
        return Ok(None);
    };
    let mut s = SlicerStream::connect(addr).map_err(|e| StudyError::failed("rig", e))?;
    s.path(0.0, points)
        .map_err(|e| StudyError::failed("rig", e))?;
    Ok(Some(s))
}

/// Shows a step's estimate and target in 3D Slicer (when it is there); false when the frames
/// could not be sent.
pub(super) fn show_in_slicer(view: Option<&mut SlicerStream>, t: f64, step: &TrackStep) -> bool {
    view.is_none_or(|s| {
        s.tip(t, step.estimate, step.estimate_heading).is_ok() && s.target(t, step.target).is_ok()
    })
}

/// 200 points along `path`, m (what a display shows of it).
pub(super) fn path_points(path: &dyn Path) -> Vec<[f64; 3]> {
    let n = 200;
    (0..=n)
        .map(|k| {
            let p = path.at(path.length() * f64::from(k) / f64::from(n)).p;
            [p[0], p[1], p[2]]
        })
        .collect()
}

/// One control step of a rig run: its time, the tracker's record and the true tip if known.
pub(super) type RigStep = (f64, TrackStep, Option<[f64; 3]>);

/// What a display is shown of a step: the tracker's record and the estimate's position
/// covariance, m².
pub(super) struct ShownStep<'s> {
    /// The step.
    pub(super) step: &'s TrackStep,
    /// The estimate's position covariance, m².
    pub(super) covariance: [[f64; 3]; 3],
}

/// The tracking loop (EKF and Lyapunov law, held to the rig's limits) on a rig's devices,
/// whatever their link: `camera` the tracker, `truth` the simulator's true tip (a monitor),
/// `field` the commanded device, `clock` the lock-step clock if any; `on_step` sees each
/// step (for a display). The run's outcome and each step.
#[expect(
    clippy::too_many_arguments,
    reason = "the loop's settings and each of the rig's devices"
)]
pub(super) fn drive_needle<S, M, A, C>(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    rig: &RigFile,
    camera: S,
    truth: M,
    field: A,
    clock: Option<C>,
    mut on_step: impl FnMut(f64, ShownStep<'_>),
) -> Result<(Result<RunSummary, RunError>, Vec<RigStep>), StudyError>
where
    S: Sensor<6>,
    M: Sensor<6>,
    A: Actuator<4>,
    C: SharedClock,
{
    let duration = path.length() / cfg.speed;
    let (model, prior) = estimator(cfg, x0)?;
    let limits = steer_needle_steering::SteeringLimits {
        b_max: rig.field.max_field_t,
        v_max: rig.field.max_speed_m_per_s.unwrap_or(0.0),
        ..steer_needle_steering::SteeringLimits::thesis()
    };
    let mut law = lyapunov_law_within(cfg, path, Some(limits))?;
    let app = gated_tracker(&model, prior, &mut law, path, cfg, Some(rig.tip_gate()))?;
    let mut app = WithTruth {
        inner: app,
        truth: None,
    };
    let run = rig.run_settings(cfg.control_period, duration);
    let mut steps = Vec::new();
    let runner = Runner::<4>::new(run).map_err(|e| StudyError::failed("rig", e))?;
    let mut runner = match rig.workspace(6)? {
        Some(bounds) => runner.with_sensor_within(camera, bounds),
        None => runner.with_sensor(camera),
    }
    .with_monitor(truth)
    .with_actuator(field);
    if let Some(clock) = clock {
        runner = runner.with_shared_clock(clock);
    }
    let result = runner.run(&mut app, &mut |e: &LogEntry<'_, TruthStep>| {
        if let LogEntry::Step { t, record, .. } = e {
            steps.push((*t, record.step, record.truth));
            on_step(
                *t,
                ShownStep {
                    step: &record.step,
                    covariance: record.covariance,
                },
            );
        }
        Ok(())
    });
    Ok((result, steps))
}

/// The report of a completed needle run on a rig.
pub(super) fn needle_report(
    summary: &RunSummary,
    steps: &[RigStep],
    wall: Instant,
    slicer_failures: usize,
    refused_samples: usize,
    link: RigLinkReport,
) -> RigTrackReport {
    let errors: Vec<f64> = steps
        .iter()
        .filter_map(|(_, s, truth)| {
            let p = (*truth)?;
            Some(
                ((p[0] - s.target[0]).powi(2)
                    + (p[1] - s.target[1]).powi(2)
                    + (p[2] - s.target[2]).powi(2))
                .sqrt()
                    * 1e3,
            )
        })
        .collect();
    let stats = crate::tracking::ErrorStats::of(&errors);
    RigTrackReport {
        control_steps: summary.control_steps,
        late_steps: summary.late_steps,
        camera_readings: summary.sensors[0].accepted,
        rejected_readings: summary.sensors[0].rejected(),
        refused_samples,
        // no true tip (a real rig): no error to report, said so
        avg_error_mm: (!errors.is_empty()).then_some(stats.avg),
        final_error_mm: (!errors.is_empty()).then_some(stats.final_error),
        errors_mm: errors,
        slicer_failures,
        wall_seconds: wall.elapsed().as_secs_f64(),
        completed: true,
        stop_acknowledged: true,
        link,
    }
}

/// The tracking loop's outcome on a rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigTrackReport {
    /// Control steps.
    pub control_steps: usize,
    /// Steps that started late.
    pub late_steps: usize,
    /// Camera readings accepted.
    pub camera_readings: usize,
    /// Camera readings rejected.
    pub rejected_readings: usize,
    /// Tracker samples refused on the link before the runner saw them: malformed frames or
    /// samples, and messages with nothing to read (on ROS 2, poses in another frame).
    pub refused_samples: usize,
    /// Mean error of the true tip against the target, mm (`None` without a true tip).
    pub avg_error_mm: Option<f64>,
    /// Error at the end, mm (`None` without a true tip).
    pub final_error_mm: Option<f64>,
    /// Error per control step, mm.
    pub errors_mm: Vec<f64>,
    /// Steps whose frames to 3D Slicer could not be sent (the run went on).
    pub slicer_failures: usize,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// The run lasted its duration (a failed run is a [`StudyError::RigRun`]).
    pub completed: bool,
    /// The field device acknowledged STOP at the end.
    pub stop_acknowledged: bool,
    /// What the field device's link carried besides the replies.
    pub link: RigLinkReport,
}

/// The tracking application, with the simulator's true tip (sensor 1) kept for the record.
struct WithTruth<'m> {
    inner: crate::tracking::Tracker<'m>,
    truth: Option<[f64; 3]>,
}

/// A step's record with the true tip and the estimate's position covariance.
struct TruthStep {
    step: TrackStep,
    truth: Option<[f64; 3]>,
    covariance: [[f64; 3]; 3],
}

impl steer_runner::ClosedLoop<4> for WithTruth<'_> {
    type Record = TruthStep;

    fn measure(
        &mut self,
        sensor: usize,
        reading: &steer_framework::Stamped<&[f64]>,
    ) -> Result<(), steer_runner::BoxError> {
        if sensor == 1 {
            let v = reading.value;
            self.truth = Some([v[0], v[1], v[2]]);
            return Ok(());
        }
        self.inner.measure(sensor, reading)
    }

    fn control(
        &mut self,
        t: f64,
    ) -> Result<(SVector<f64, 4>, Self::Record), steer_runner::BoxError> {
        let (u, step) = self.inner.control(t)?;
        let covariance = self.inner.position_covariance();
        Ok((
            u,
            TruthStep {
                step,
                truth: self.truth,
                covariance,
            },
        ))
    }
}
