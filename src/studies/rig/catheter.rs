//! `catheter track --rig`: observed control of the catheter driving a rig over OpenIGTLink with
//! the code that would drive hardware; the tip comes from the tracker or from two cameras'
//! IMAGE frames.

use std::time::Instant;

use serde::Serialize;
use steer_adapters::camera::StereoStream;
use steer_adapters::igtl::{Extract, IgtlActuator, IgtlSensor};
use steer_adapters::{LogEntry, Runner, SlotOrder};

use super::{RigFile, RigPlant, TRUE_TIP_DEVICE};
use crate::studies::catheter_track::{
    CatheterApp, TrueTip, catheter_observer_model, catheter_run_duration,
};
use crate::studies::{CatheterTrackConfig, CatheterTrackReport, StudyError};

/// The catheter run's settings on `rig`: the defaults with the rig's camera rate, field and
/// length limits and seed.
///
/// # Example
/// ```
/// let rig = steer::studies::RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/data/rigs/catheter.toml").as_ref())?;
/// let c = steer::studies::catheter_rig_config(&rig);
/// assert_eq!((c.camera_rate, c.field_limit), (30.0, 0.043));
/// # Ok::<(), steer::studies::StudyError>(())
/// ```
pub fn catheter_rig_config(rig: &RigFile) -> CatheterTrackConfig {
    CatheterTrackConfig {
        camera_rate: rig.tracker.rate_hz,
        field_limit: rig.field.max_field_t,
        length_limits: rig.length_limits_m(),
        seed: rig.simulation.seed,
        ..CatheterTrackConfig::default()
    }
}

/// The catheter loop's outcome on a rig.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CatheterRigReport {
    /// The run, its errors against the true tip the rig publishes as [`TRUE_TIP_DEVICE`] (NaN
    /// without one).
    pub track: CatheterTrackReport,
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
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// `catheter track --rig`: the cube of `config` (see [`catheter_rig_config`]) by observed control
/// and the disturbance observer over OpenIGTLink, on the wall clock (times the rig's
/// `speed_up`). The tip comes from the rig's cameras when it has a `[cameras]` section, from its
/// tracker otherwise; the commands `[L (m), B (T)]` go to the field device, and `safe_stop`
/// zeroes the field and holds the length.
///
/// # Errors
/// [`StudyError::Config`] when the rig is a needle rig, cannot be reached, or the run fails
/// (the devices are stopped first).
///
/// # Example
/// See the rig tests and `catheter track --rig`.
pub fn run_catheter_track_rig(
    config: &CatheterTrackConfig,
    rig: &RigFile,
) -> Result<CatheterRigReport, StudyError> {
    let fail = |e: &dyn std::fmt::Display| StudyError::Config(format!("rig: {e}"));
    rig.require(RigPlant::Catheter)?;
    let address = rig.address()?;
    let (tip, tip_source) = match (&rig.cameras, rig.camera_models()?) {
        (Some(c), Some((left, right))) => {
            let cameras: std::net::SocketAddr = c.address.parse().map_err(|e| fail(&e))?;
            let stream = StereoStream {
                pixel_std: c.pixel_std_px,
                ..StereoStream::new(left, right, &c.left.device, &c.right.device)
            };
            let sensor = stream
                .connect(rig.link_to(cameras, "stereo camera", true))
                .map_err(|e| fail(&e))?;
            (sensor, "cameras")
        }
        _ => (
            IgtlSensor::<3>::connect(
                rig.link_to(address, &rig.tracker.device, true),
                Extract::Position,
            )
            .map_err(|e| fail(&e))?,
            "tracker",
        ),
    };
    let truth = IgtlSensor::<3>::connect(
        rig.link_to(address, TRUE_TIP_DEVICE, false),
        Extract::Position,
    )
    .map_err(|e| fail(&e))?;
    let field = IgtlActuator::<4>::connect(rig.link_to(address, &rig.field.device, false))
        .map_err(|e| fail(&e))?
        .holding_on_stop(1);
    let observer_model = catheter_observer_model(config)?;
    let mut app = CatheterApp::new(config, &observer_model, TrueTip::Sensor)?;
    let mut run = rig.run_settings(config.control_dt, catheter_run_duration(config));
    run.slot_order = SlotOrder::ControlFirst;
    let wall = Instant::now();
    let counts = tip.counts_handle();
    let summary = Runner::<4>::new(run)
        .map_err(|e| fail(&e))?
        .with_sensor(tip)
        .with_monitor(truth)
        .with_actuator(field)
        .run(&mut app, &mut |_: &LogEntry<'_, ()>| Ok(()))
        .map_err(|e| fail(&e))?;
    Ok(CatheterRigReport {
        track: app.report(),
        tip_source: tip_source.into(),
        control_steps: summary.control_steps,
        late_steps: summary.late_steps,
        tip_readings: summary.sensors[0].accepted,
        rejected_readings: summary.sensors[0].rejected(),
        missed_frames: counts.ignored.load(std::sync::atomic::Ordering::Relaxed),
        wall_seconds: wall.elapsed().as_secs_f64(),
    })
}
