//! `needle track --rig` and `catheter track --rig` on a ROS 2 rig: the tracker, the true tip and the commanded devices
//! as ROS 2 topics (docs/guides/ros2.md), the estimate, target, path and tip frame published
//! for RViz, and lock step over ROS 2 when the rig file asks for it.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_cameras::{PinholeCamera, Ros2Camera, Ros2Stereo, Ros2StereoSettings};
use steer_framework::Sensor;
use steer_needle_steering::paths::Path;
use steer_ros2::{
    CommandCounts, CommandSettings, CommandTopic, DisplayTopics, PoseReading, Ros2Actuator,
    Ros2Display, Ros2LockStep, Ros2Node, Ros2Tracker, TrackerTopic,
};
use steer_runner::{RunError, RunSummary};

use super::catheter::{CatheterRigReport, catheter_report, drive_catheter};
use super::needle::{
    RigTrackReport, drive_needle, needle_report, path_points, show_in_slicer, slicer_view,
};
use super::outcome::{RigLinkReport, outcome_of};
use super::{RigFile, RigRos2};
use crate::catheter::cube_vertices;
use crate::catheter_track::CatheterStep;
use crate::{CatheterTrackReport, CatheterTrackSettings, StudyError, TrackSettings};

/// How long a lock-step release may take, wall time (the busiest machine included).
const LOCK_STEP_TIMEOUT: Duration = Duration::from_secs(30);

fn failed(e: impl std::fmt::Display) -> StudyError {
    StudyError::failed("rig", e.to_string())
}

/// The node of a ROS 2 rig.
pub(super) fn node(ros2: &RigRos2) -> Result<Ros2Node, StudyError> {
    Ros2Node::new(&ros2.settings().map_err(StudyError::Config)?).map_err(failed)
}

/// A tracker of the rig: `topic` as `[p; h]` (`NY` = 6) or `[p]` (3), with the tracker
/// section's time origin; poses in another frame than the world's are refused.
pub(super) fn tracker<const NY: usize>(
    node: &Ros2Node,
    rig: &RigFile,
    ros2: &RigRos2,
    topic: &str,
) -> Result<Ros2Tracker<NY>, StudyError> {
    let reading = if NY == 6 {
        PoseReading::Pose
    } else {
        PoseReading::Position
    };
    let settings = TrackerTopic {
        qos: ros2.sensor_qos(rig.simulation.lock_step),
        time_origin_s: rig.tracker.time_origin_s,
        timeout: Duration::from_millis(rig.field.reply_timeout_ms),
        frame_id: Some(ros2.frames.world.clone()),
        ..TrackerTopic::new(topic, reading)
    };
    Ros2Tracker::open(node, settings).map_err(failed)
}

/// The commanded device of a rig: `[insertion, Bx, By, Bz]` on the insertion (or length) topic
/// and the field topic; `hold_insertion` keeps the insertion on stop (a catheter's length).
pub(super) fn commanded(
    node: &Ros2Node,
    rig: &RigFile,
    ros2: &RigRos2,
    insertion_topic: &str,
    hold_insertion: bool,
) -> Result<Ros2Actuator<4>, StudyError> {
    let settings = CommandSettings {
        qos: ros2.command_qos(),
        time_origin_s: rig.tracker.time_origin_s,
        ack_timeout: if rig.simulation.lock_step {
            LOCK_STEP_TIMEOUT
        } else {
            Duration::from_millis(rig.field.reply_timeout_ms)
        },
        hold_on_stop: if hold_insertion { vec![0] } else { Vec::new() },
        ..CommandSettings::new(
            "field",
            vec![
                CommandTopic::Scalar {
                    topic: insertion_topic.into(),
                    component: 0,
                },
                CommandTopic::Vector3 {
                    topic: ros2.topics.field_command.clone(),
                    first: 1,
                    frame_id: ros2.frames.field.clone(),
                },
            ],
        )
    };
    Ros2Actuator::open(node, settings).map_err(failed)
}

/// What RViz is shown.
pub(super) fn display(node: &Ros2Node, ros2: &RigRos2) -> Result<Ros2Display, StudyError> {
    let t = &ros2.topics;
    Ros2Display::open(
        node,
        DisplayTopics {
            tip: t.tip_estimate.clone(),
            target: t.target.clone(),
            path: t.path.clone(),
            tf: t.tf.clone(),
            world_frame: ros2.frames.world.clone(),
            tip_frame: ros2.frames.tip.clone(),
        },
    )
    .map_err(failed)
}

/// The lock-step clock when the rig runs in lock step.
pub(super) fn lock_step(
    node: &Ros2Node,
    rig: &RigFile,
) -> Result<Option<Ros2LockStep>, StudyError> {
    if !rig.simulation.lock_step {
        return Ok(None);
    }
    Ros2LockStep::open(node, LOCK_STEP_TIMEOUT)
        .map(Some)
        .map_err(failed)
}

/// The runner's outcome on a ROS 2 rig: the summary of a completed run whose stop every
/// driver acknowledged, or [`StudyError::RigRun`] saying why not.
pub(super) fn outcome(
    result: Result<RunSummary, RunError>,
    counts: &CommandCounts,
) -> Result<(RunSummary, RigLinkReport), StudyError> {
    let link = RigLinkReport {
        matched_replies: counts.acknowledged.load(Ordering::Relaxed),
        ..RigLinkReport::default()
    };
    outcome_of(
        result,
        link,
        counts.stop_acknowledged.load(Ordering::Relaxed),
    )
}

/// [`super::run_track_rig`] on a ROS 2 rig.
pub(super) fn run_needle(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    rig: &RigFile,
    ros2: &RigRos2,
    slicer: Option<std::net::SocketAddr>,
) -> Result<RigTrackReport, StudyError> {
    let node = node(ros2)?;
    let camera = tracker::<6>(&node, rig, ros2, &ros2.topics.tracker)?;
    let truth = tracker::<6>(&node, rig, ros2, &ros2.topics.true_tip)?;
    let field = commanded(&node, rig, ros2, &ros2.topics.insertion_command, false)?;
    let counts = field.counts_handle();
    let tracker_counts = camera.counts_handle();
    let view = display(&node, ros2)?;
    let points = path_points(path);
    let mut display_failures = usize::from(view.path(0.0, &points).is_err());
    let mut slicer_view = slicer_view(slicer, &points)?;
    let clock = lock_step(&node, rig)?;
    let origin = rig.tracker.time_origin_s;
    let wall = Instant::now();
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
            let step = shown.step;
            // the displays are not part of the loop: a failed frame is counted, not fatal
            if view
                .tip(
                    t + origin,
                    step.estimate,
                    step.estimate_heading,
                    shown.covariance,
                )
                .is_err()
                || view.target(t + origin, step.target).is_err()
            {
                display_failures += 1;
            }
            if !show_in_slicer(slicer_view.as_mut(), t, step) {
                display_failures += 1;
            }
        },
    )?;
    let (summary, link) = outcome(result, &counts)?;
    // samples refused on the topic, and poses in another frame
    let refused = tracker_counts.refused.load(Ordering::Relaxed)
        + tracker_counts.ignored.load(Ordering::Relaxed);
    Ok(needle_report(
        &summary,
        &steps,
        wall,
        display_failures,
        refused,
        link,
    ))
}

/// The rig's two cameras on ROS 2, calibrated from their `CameraInfo` topics, which must
/// agree with the rig file's calibration files.
pub(super) fn cameras(
    node: &Ros2Node,
    rig: &RigFile,
    ros2: &RigRos2,
) -> Result<Option<Ros2Stereo>, StudyError> {
    let (Some(c), Some((left, right))) = (&rig.cameras, rig.camera_models()?) else {
        return Ok(None);
    };
    let mount = |prefix: &str, cam: PinholeCamera| Ros2Camera {
        expected: Some(cam.clone()),
        ..Ros2Camera::new(prefix, cam.rotation, cam.translation)
    };
    let settings = Ros2StereoSettings {
        qos: ros2.sensor_qos(rig.simulation.lock_step),
        time_origin_s: rig.tracker.time_origin_s,
        timeout: Duration::from_millis(rig.field.reply_timeout_ms),
        pixel_std: c.pixel_std_px,
        ..Ros2StereoSettings::default()
    };
    Ros2Stereo::open(
        node,
        [
            mount(&ros2.topics.left_camera, left),
            mount(&ros2.topics.right_camera, right),
        ],
        settings,
    )
    .map(Some)
    .map_err(failed)
}

/// [`super::run_catheter_track_rig`] on a ROS 2 rig: the tip from the rig's cameras when it has
/// a `[cameras]` section, from the tracker's topic otherwise.
pub(super) fn run_catheter(
    config: &CatheterTrackSettings,
    rig: &RigFile,
    ros2: &RigRos2,
) -> Result<CatheterRigReport, StudyError> {
    let node = node(ros2)?;
    let truth = tracker::<3>(&node, rig, ros2, &ros2.topics.true_tip)?;
    // the catheter keeps its length on stop; only the field goes to zero
    let field = commanded(&node, rig, ros2, &ros2.topics.length_command, true)?;
    let counts = field.counts_handle();
    let view = display(&node, ros2)?;
    let mut display_failures = usize::from(view.path(0.0, &cube_vertices(config)).is_err());
    let origin = rig.tracker.time_origin_s;
    // the tip as measured (the observer estimates the disturbance, not the tip), with the
    // reading's noise as its covariance
    let noise = config.camera_sigma * config.camera_sigma;
    let covariance = [[noise, 0.0, 0.0], [0.0, noise, 0.0], [0.0, 0.0, noise]];
    let show = |t: f64, step: &CatheterStep| {
        let tip_failed = step.tip.is_some_and(|p| {
            view.tip(t + origin, p, [0.0, 0.0, 1.0], covariance)
                .is_err()
        });
        tip_failed || view.target(t + origin, step.target).is_err()
    };
    let mut on_step = |t: f64, step: &CatheterStep| display_failures += usize::from(show(t, step));
    let wall = Instant::now();
    // the tip sensor's readers before the clock: a simulator answers the lock-step handshake
    // once it sees them
    let devices = (truth, field);
    let (result, track, tip_counts, tip_source) = match cameras(&node, rig, ros2)? {
        Some(stereo) => {
            let tip_counts = stereo.counts_handle();
            let (result, track) = clocked(&node, config, rig, stereo, devices, &mut on_step)?;
            (result, track, tip_counts, "cameras")
        }
        None => {
            let tip = tracker::<3>(&node, rig, ros2, &ros2.topics.tracker)?;
            let tip_counts = tip.counts_handle();
            let (result, track) = clocked(&node, config, rig, tip, devices, &mut on_step)?;
            (result, track, tip_counts, "tracker")
        }
    };
    let (summary, link) = outcome(result, &counts)?;
    // samples refused on the topics, and poses in another frame or pairs without the tip
    let missed =
        tip_counts.refused.load(Ordering::Relaxed) + tip_counts.ignored.load(Ordering::Relaxed);
    let mut report = catheter_report(&summary, track, tip_source, missed, wall, link);
    report.display_failures = display_failures;
    Ok(report)
}

/// The catheter's loop from `tip` on, with the lock-step clock opened once the tip's readers
/// exist.
fn clocked<S: Sensor<3>>(
    node: &Ros2Node,
    config: &CatheterTrackSettings,
    rig: &RigFile,
    tip: S,
    (truth, field): (Ros2Tracker<3>, Ros2Actuator<4>),
    on_step: &mut impl FnMut(f64, &CatheterStep),
) -> Result<(Result<RunSummary, RunError>, CatheterTrackReport), StudyError> {
    let clock = lock_step(node, rig)?;
    drive_catheter(config, rig, (tip, truth, field), clock, on_step)
}
