//! `catheter track --rig`: observed control of the catheter driving a rig over OpenIGTLink with
//! the code that would drive hardware; the tip comes from the tracker or from two cameras'
//! IMAGE frames.

use std::time::Instant;

use serde::Serialize;
use steer_cameras::StereoStream;
use steer_framework::{Actuator, Sensor};
use steer_igtl::{Extract, IgtlActuator, IgtlSensor, LockStepSync};
use steer_runner::{LogEntry, RunError, RunSummary, Runner, SharedClock, SlotOrder};

use super::outcome::{RigLinkReport, rig_outcome};
use super::{RigFile, RigPlant, TRUE_TIP_DEVICE};
use crate::catheter_track::{
    CatheterApp, CatheterStep, TrueTip, catheter_observer_model, catheter_run_duration,
};
use crate::{CatheterTrackReport, CatheterTrackSettings, StudyError};

/// The catheter run's settings on `rig`: the defaults with the rig's camera rate, field and
/// length limits and seed.
///
/// # Example
/// ```
/// let rig = steer_apps::rig::RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rigs/catheter.toml").as_ref())?;
/// let c = steer_apps::rig::catheter_rig_config(&rig);
/// assert_eq!((c.camera_rate, c.field_limit), (30.0, 0.043));
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn catheter_rig_config(rig: &RigFile) -> CatheterTrackSettings {
    CatheterTrackSettings {
        camera_rate: rig.tracker.rate_hz,
        field_limit: rig.field.max_field_t,
        length_limits: rig.length_limits_m(),
        seed: rig.simulation.seed,
        ..CatheterTrackSettings::default()
    }
}

/// The catheter loop's outcome on a rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CatheterRigReport {
    /// The run, its errors against the true tip the rig publishes as [`TRUE_TIP_DEVICE`] (NaN
    /// without one: see `true_tip`; the JSON writes them as null then).
    pub track: CatheterTrackReport,
    /// Whether the rig published a true tip (a simulator does, a real rig does not): without
    /// one there is no tracking error to report.
    pub true_tip: bool,
    /// Where the tip came from: `"tracker"` or `"cameras"`.
    pub tip_source: String,
    /// Control steps.
    pub control_steps: usize,
    /// Steps that started late.
    pub late_steps: usize,
    /// Tip readings accepted.
    pub tip_readings: usize,
    /// Tip readings rejected.
    pub rejected_readings: usize,
    /// Camera frame pairs where the tip was not found (with cameras).
    pub missed_frames: usize,
    /// Steps whose display frames (RViz on ROS 2) could not be sent (the run went on).
    pub display_failures: usize,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// The field device acknowledged STOP at the end (a run that did not is a
    /// [`StudyError::RigRun`]).
    pub stop_acknowledged: bool,
    /// What the field device's link carried besides the replies.
    pub link: RigLinkReport,
}

impl CatheterRigReport {
    /// `catheter track --rig --json`'s object: the track's JSON (errors `null` without a true
    /// tip, with `true_tip` saying so) and the rig's counts under `rig`.
    ///
    /// # Errors
    /// [`StudyError::NotFinite`] for a non-finite result other than the errors a rig without a
    /// true tip cannot have.
    ///
    /// # Example
    /// After a run against a rig (here the repository's catheter rig, served by `rig-sim`):
    /// ```no_run
    /// use steer_apps::rig::{catheter_rig_config, run_catheter_track_rig, RigFile};
    /// let file = std::path::Path::new("data/rigs/catheter.toml");
    /// let rig = RigFile::load(file)?;
    /// let report = run_catheter_track_rig(&catheter_rig_config(&rig), &rig)?;
    /// let json = report.to_json(file, &rig.link.address)?;
    /// assert_eq!(json["stop_acknowledged"], true);
    /// println!("{} control steps", json["rig"]["control_steps"]);
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn to_json(
        &self,
        file: &std::path::Path,
        address: &str,
    ) -> Result<serde_json::Value, StudyError> {
        let mut out = if self.true_tip {
            self.track.to_json()?
        } else {
            let mut known = self.track.clone();
            (
                known.mean_error_mm,
                known.max_error_mm,
                known.final_error_mm,
            ) = (0.0, 0.0, 0.0);
            let mut v = known.to_json()?;
            for key in ["mean_error_mm", "max_error_mm", "final_error_mm"] {
                v[key] = serde_json::Value::Null;
            }
            v
        };
        out["true_tip"] = serde_json::json!(self.true_tip);
        out["completed"] = serde_json::json!(true);
        out["stop_acknowledged"] = serde_json::json!(self.stop_acknowledged);
        out["rig"] = serde_json::json!({
            "file": file,
            "address": address,
            "tip_source": self.tip_source,
            "control_steps": self.control_steps,
            "late_steps": self.late_steps,
            "tip_readings": self.tip_readings,
            "rejected_readings": self.rejected_readings,
            "missed_frames": self.missed_frames,
            "display_failures": self.display_failures,
            "wall_seconds": self.wall_seconds,
            "link": self.link,
        });
        Ok(out)
    }
}

/// `catheter track --rig`: the cube of `config` (see [`catheter_rig_config`]) by observed control
/// and the disturbance observer over OpenIGTLink, on the wall clock (times the rig's
/// `speed_up`). The tip comes from the rig's cameras when it has a `[cameras]` section, from its
/// tracker otherwise; the commands `[L (m), B (T)]` go to the field device, and `safe_stop`
/// zeroes the field and holds the length.
///
/// # Errors
/// [`StudyError::Config`] when the rig is a needle rig or cannot be reached;
/// [`StudyError::RigRun`] when the run fails or its STOP is not acknowledged (the devices are
/// stopped first).
///
/// # Example
/// Against `rig-sim --rig data/rigs/catheter.toml` running beside it:
/// ```no_run
/// use steer_apps::rig::{catheter_rig_config, run_catheter_track_rig, RigFile};
/// let rig = RigFile::load("data/rigs/catheter.toml".as_ref())?;
/// let report = run_catheter_track_rig(&catheter_rig_config(&rig), &rig)?;
/// assert!(report.stop_acknowledged && report.tip_readings > 0);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_catheter_track_rig(
    config: &CatheterTrackSettings,
    rig: &RigFile,
) -> Result<CatheterRigReport, StudyError> {
    rig.require(RigPlant::Catheter)?;
    if let Some(ros2) = &rig.ros2 {
        return super::ros2_track::run_catheter(config, rig, ros2);
    }
    let address = rig.address()?;
    let sync = LockStepSync::new();
    let (tip, tip_source) = match (&rig.cameras, rig.camera_models()?) {
        (Some(c), Some((left, right))) => {
            let cameras: std::net::SocketAddr = c
                .address
                .parse()
                .map_err(|e| StudyError::failed("rig", e))?;
            let stream = StereoStream {
                pixel_std: c.pixel_std_px,
                ..StereoStream::new(left, right, &c.left.device, &c.right.device)
            };
            let sensor = stream
                .connect(rig.sensor_link(cameras, "stereo camera", true, &sync))
                .map_err(|e| StudyError::failed("rig", e))?;
            (sensor, "cameras")
        }
        _ => (
            IgtlSensor::<3>::connect(
                rig.sensor_link(address, &rig.tracker.device, true, &sync),
                Extract::Position,
            )
            .map_err(|e| StudyError::failed("rig", e))?,
            "tracker",
        ),
    };
    let truth = IgtlSensor::<3>::connect(
        rig.sensor_link(address, TRUE_TIP_DEVICE, false, &sync),
        Extract::Position,
    )
    .map_err(|e| StudyError::failed("rig", e))?;
    let field = IgtlActuator::<4>::connect(rig.link_to(address, &rig.field.device, false))
        .map_err(|e| StudyError::failed("rig", e))?
        .holding_on_stop(1);
    let field_counts = field.counts_handle();
    let missed = tip.counts_handle();
    let clock = rig
        .simulation
        .lock_step
        .then(|| field.lock_step_clock(sync.clone()));
    let wall = Instant::now();
    let (result, track) = drive_catheter(config, rig, (tip, truth, field), clock, |_, _| {})?;
    let (summary, link) = rig_outcome(result, &field_counts)?;
    let missed = missed.ignored.load(std::sync::atomic::Ordering::Relaxed);
    Ok(catheter_report(
        &summary, track, tip_source, missed, wall, link,
    ))
}

/// Observed control of the catheter (held to the rig's limits, the tip gated) on a rig's
/// devices, whatever their link: `tip` the tracker or the cameras, `truth` the simulator's
/// true tip (a monitor), `field` the commanded device, `clock` the lock-step clock if any;
/// `on_step` sees each control step's time (s) and what it shows. The run's outcome and the
/// loop's report.
pub(super) fn drive_catheter<S, M, A, C>(
    config: &CatheterTrackSettings,
    rig: &RigFile,
    devices: (S, M, A),
    clock: Option<C>,
    mut on_step: impl FnMut(f64, &CatheterStep),
) -> Result<(Result<RunSummary, RunError>, CatheterTrackReport), StudyError>
where
    S: Sensor<3>,
    M: Sensor<3>,
    A: Actuator<4>,
    C: SharedClock,
{
    let (tip, truth, field) = devices;
    let observer_model = catheter_observer_model(config)?;
    let mut app = CatheterApp::gated(
        config,
        &observer_model,
        TrueTip::Sensor,
        Some(rig.tip_gate()),
    )?;
    let mut run = rig.run_settings(config.control_dt, catheter_run_duration(config));
    run.slot_order = SlotOrder::ControlFirst;
    let runner = Runner::<4>::new(run).map_err(|e| StudyError::failed("rig", e))?;
    let mut runner = match rig.workspace(3)? {
        Some(bounds) => runner.with_sensor_within(tip, bounds),
        None => runner.with_sensor(tip),
    }
    .with_monitor(truth)
    .with_actuator(field);
    if let Some(clock) = clock {
        runner = runner.with_shared_clock(clock);
    }
    let result = runner.run(&mut app, &mut |e: &LogEntry<'_, CatheterStep>| {
        if let LogEntry::Step { t, record, .. } = e {
            on_step(*t, record);
        }
        Ok(())
    });
    drop(runner);
    Ok((result, app.report()))
}

/// The report of a completed catheter run on a rig.
pub(super) fn catheter_report(
    summary: &RunSummary,
    track: CatheterTrackReport,
    tip_source: &str,
    missed_frames: usize,
    wall: Instant,
    link: RigLinkReport,
) -> CatheterRigReport {
    CatheterRigReport {
        true_tip: !track.samples.is_empty(),
        track,
        tip_source: tip_source.into(),
        control_steps: summary.control_steps,
        late_steps: summary.late_steps,
        tip_readings: summary.sensors[0].accepted,
        rejected_readings: summary.sensors[0].rejected(),
        missed_frames,
        display_failures: 0,
        wall_seconds: wall.elapsed().as_secs_f64(),
        stop_acknowledged: true,
        link,
    }
}
