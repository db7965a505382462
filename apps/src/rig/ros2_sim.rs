//! `rig-sim` on ROS 2: the simulated rig's tracker, true tip and command topics as a ROS 2
//! driver would have them (docs/guides/ros2.md). Commands are the latest of each topic (the
//! insertion stage and the coils are separate drivers), applied as they come on the wall
//! clock, or at the next lock-step release in lock step.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

use nalgebra::{SVector, Vector3};
use steer_cameras::{PinholeCamera, Ros2Camera};
use steer_framework::Sensor;
use steer_ros2::messages::builtin_interfaces::Time;
use steer_ros2::messages::geometry_msgs::{Point, Pose, PoseStamped, Vector3Stamped};
use steer_ros2::messages::sensor_msgs::{CameraInfo, Image};
use steer_ros2::messages::std_msgs::{Float64, Float64MultiArray, Header};
use steer_ros2::{
    RELEASE_TOPIC, RELEASED_TOPIC, Ros2Node, TopicQos, TopicReader, TopicWriter,
    heading_quaternion, parse_release, release_message,
};
use steer_runner::FaultySensor;

use super::sim::{
    AT_THE_INSTANT_S, CommandLimits, RigDevice, RigFrame, TrackerFeed, render_views, seen_pose,
    stop_when_silent, with_tracker_faults,
};
use super::{RigAddresses, RigFaults, RigFile, RigPlant, RigRos2, RigSimReport};
use crate::StudyError;

/// A sensor topic whose readings steer acknowledges before a lock-step release is answered.
trait Acknowledged {
    fn readers(&self) -> usize;
    fn acknowledged(&self, within: Duration) -> Result<(), StudyError>;
}

impl<M: steer_ros2::RosMessage> Acknowledged for TopicWriter<M> {
    fn readers(&self) -> usize {
        self.subscribers()
    }

    fn acknowledged(&self, within: Duration) -> Result<(), StudyError> {
        self.wait_acknowledged("reading", within).map_err(failed)
    }
}

/// How long the simulator waits for steer to acknowledge a release's readings, wall time.
const RELEASE_ACK_TIMEOUT: Duration = Duration::from_secs(30);

fn failed(e: impl std::fmt::Display) -> StudyError {
    StudyError::failed("rig-sim", e.to_string())
}

/// A pose message of `[p]` or `[p; h]` (m; the heading is the pose's z axis) at `t`.
fn pose(t: f64, frame: &str, v: &[f64]) -> PoseStamped {
    let at = |i: usize| v.get(i).copied().unwrap_or(f64::NAN);
    let h = if v.len() >= 6 {
        [v[3], v[4], v[5]]
    } else {
        [0.0, 0.0, 1.0]
    };
    PoseStamped {
        header: Header {
            stamp: Time::from_seconds(t).unwrap_or_default(),
            frame_id: frame.into(),
        },
        pose: Pose {
            position: Point {
                x: at(0),
                y: at(1),
                z: at(2),
            },
            orientation: heading_quaternion(h),
        },
    }
}

/// The rig's two cameras on ROS 2: each one's frames (mono8) and its calibration with every
/// frame, as a camera driver publishes them, and once more whenever a new reader of the
/// calibration appears (its first frame may be far off in lock step).
struct Ros2Cameras {
    cameras: [PinholeCamera; 2],
    images: [TopicWriter<Image>; 2],
    infos: [TopicWriter<CameraInfo>; 2],
    /// Each calibration topic's readers when last published to.
    info_readers: [usize; 2],
    /// The camera's optical frames.
    frames: [String; 2],
}

impl Ros2Cameras {
    fn open(
        node: &Ros2Node,
        rig: &RigFile,
        ros2: &RigRos2,
        qos: TopicQos,
    ) -> Result<Option<Self>, StudyError> {
        let Some((left, right)) = rig.camera_models()? else {
            return Ok(None);
        };
        let prefixes = [&ros2.topics.left_camera, &ros2.topics.right_camera];
        let topics = prefixes.map(|p| Ros2Camera::topics(p));
        let writer = |name: &str| node.writer::<Image>(name, qos).map_err(failed);
        let info = |name: &str| node.writer::<CameraInfo>(name, qos).map_err(failed);
        Ok(Some(Self {
            images: [writer(&topics[0].0)?, writer(&topics[1].0)?],
            infos: [info(&topics[0].1)?, info(&topics[1].1)?],
            cameras: [left, right],
            info_readers: [0, 0],
            frames: ["left_camera_optical".into(), "right_camera_optical".into()],
        }))
    }

    fn header(&self, side: usize, t: f64) -> Header {
        Header {
            stamp: Time::from_seconds(t).unwrap_or_default(),
            frame_id: self.frames[side].clone(),
        }
    }

    /// The calibrations to readers that have come since the last time.
    fn greet(&mut self, t: f64) -> Result<(), StudyError> {
        for side in 0..2 {
            let readers = self.infos[side].subscribers();
            if readers > self.info_readers[side] {
                let info = self.cameras[side].camera_info(self.header(side, t));
                self.infos[side].publish(info).map_err(failed)?;
            }
            self.info_readers[side] = readers;
        }
        Ok(())
    }

    /// Both views of `shaft` at `t` with their calibrations; `false` (nothing rendered) when
    /// no one reads the frames.
    fn publish(
        &mut self,
        t: f64,
        shaft: &[Vector3<f64>; 2],
        frame: usize,
        seed: u64,
    ) -> Result<bool, StudyError> {
        if self.images.iter().all(|w| w.subscribers() == 0) {
            return Ok(false);
        }
        let views = render_views([&self.cameras[0], &self.cameras[1]], shaft, frame, seed);
        for (side, view) in views.iter().enumerate() {
            let info = self.cameras[side].camera_info(self.header(side, t));
            self.infos[side].publish(info).map_err(failed)?;
            self.images[side]
                .publish(view.to_ros(self.header(side, t)))
                .map_err(failed)?;
        }
        Ok(true)
    }

    /// The writers steer reads in lock step.
    fn writers(&self) -> [&dyn Acknowledged; 4] {
        [
            &self.images[0],
            &self.images[1],
            &self.infos[0],
            &self.infos[1],
        ]
    }
}

struct Ros2Served<'r> {
    rig: &'r RigFile,
    ros2: &'r RigRos2,
    faults: RigFaults,
    limits: CommandLimits,
    tracker: FaultySensor<TrackerFeed, 6>,
    pending: Rc<RefCell<VecDeque<steer_framework::Stamped<SVector<f64, 6>>>>>,
    tip: TopicWriter<PoseStamped>,
    true_tip: TopicWriter<PoseStamped>,
    cameras: Option<Ros2Cameras>,
    insertion: TopicReader<Float64>,
    field: TopicReader<Vector3Stamped>,
    /// The command held, `[insertion, Bx, By, Bz]`.
    held: SVector<f64, 4>,
    /// Whether a command came since the last application.
    fresh: bool,
    report: RigSimReport,
    published_to: f64,
    last_command: Option<Instant>,
    halted: bool,
}

impl Ros2Served<'_> {
    /// Whether steer's tip sensor is seen: the tracker's reader, or both cameras' frames and
    /// calibrations.
    fn steer_reads(&self) -> bool {
        self.tip.subscribers() > 0
            || self
                .cameras
                .as_ref()
                .is_some_and(|c| c.writers().iter().all(|w| w.readers() > 0))
    }

    /// Publishes every frame up to `t` (before `t` unless `inclusive`): the true tip and the
    /// tracker's frames that have come through its faults by then.
    fn publish_until(
        &mut self,
        device: &mut dyn RigDevice,
        t: f64,
        inclusive: bool,
    ) -> Result<(), StudyError> {
        let until = if inclusive {
            t + AT_THE_INSTANT_S
        } else {
            t - AT_THE_INSTANT_S
        };
        let world = &self.ros2.frames.world;
        while device.next_stamp().is_some_and(|s| s <= until) {
            let f: RigFrame = device.frame().map_err(failed)?;
            if !self.faults.hide_true_tip {
                self.true_tip
                    .publish(pose(f.t, world, &f.truth))
                    .map_err(failed)?;
            }
            self.pending
                .borrow_mut()
                .push_back(steer_framework::Stamped {
                    t: f.t,
                    value: seen_pose(&f),
                });
            if let Some(c) = self.cameras.as_mut()
                && c.publish(
                    f.t,
                    &f.shaft,
                    self.report.camera_frames,
                    self.rig.simulation.seed,
                )?
            {
                self.report.camera_frames += 1;
            }
        }
        while let Ok(Some(r)) = self.tracker.poll(until) {
            let seen = with_tracker_faults(&self.faults, &r);
            self.tip
                .publish(pose(r.t, world, seen.as_slice()))
                .map_err(failed)?;
            self.report.frames += 1;
        }
        self.published_to = self.published_to.max(until);
        Ok(())
    }

    /// Takes the commands that have come; whether any did.
    fn take_commands(&mut self) -> Result<bool, StudyError> {
        let mut any = false;
        while let Some(got) = self.insertion.take().map_err(failed)? {
            self.held[0] = got.message.data;
            any = true;
        }
        while let Some(got) = self.field.take().map_err(failed)? {
            let v = got.message.vector;
            self.held[1] = v.x;
            self.held[2] = v.y;
            self.held[3] = v.z;
            any = true;
        }
        if any {
            self.fresh = true;
            self.last_command = Some(Instant::now());
        }
        Ok(any)
    }

    /// Applies the held command at `t` if a new one came: refused outside the limits or after
    /// an injected fault (the device keeps what it had).
    fn apply(&mut self, device: &mut dyn RigDevice, t: f64) -> Result<(), StudyError> {
        if !self.fresh {
            return Ok(());
        }
        self.fresh = false;
        let u = self.held;
        let safe = u[1] == 0.0
            && u[2] == 0.0
            && u[3] == 0.0
            && (self.rig.simulation.plant == RigPlant::Catheter || u[0] == 0.0);
        if self
            .faults
            .refuse_after
            .is_some_and(|n| self.report.commands >= n)
            || !self.limits.admit(u.as_slice())
        {
            self.report.refused += 1;
            return Ok(());
        }
        if self.halted && !safe {
            self.halted = false;
        }
        device.apply(t, &u).map_err(failed)?;
        self.report.commands += 1;
        // a driver on ROS 2 has no STOP message: the safe command is the stop
        self.report.stopped = safe && !self.faults.refuse_stop;
        Ok(())
    }
}

/// Serves `device` on the ROS 2 network of `ros2` until `duration_s` of simulated time, until
/// `stop` is set, or (once commanded) until the commanding node has gone for a second.
pub(super) fn serve(
    rig: &RigFile,
    ros2: &RigRos2,
    device: &mut dyn RigDevice,
    initial: SVector<f64, 4>,
    duration_s: f64,
    faults: RigFaults,
    stop: &AtomicBool,
    ready: Option<Sender<RigAddresses>>,
) -> Result<RigSimReport, StudyError> {
    let lock_step = rig.simulation.lock_step;
    let node = Ros2Node::new(&ros2.settings().map_err(failed)?).map_err(failed)?;
    let sensor_qos = ros2.sensor_qos(lock_step);
    let command_qos = ros2.command_qos();
    let insertion_topic = match rig.simulation.plant {
        RigPlant::Needle => &ros2.topics.insertion_command,
        RigPlant::Catheter => &ros2.topics.length_command,
    };
    let pending = Rc::new(RefCell::new(VecDeque::new()));
    let tracker = FaultySensor::new(
        TrackerFeed {
            pending: Rc::clone(&pending),
        },
        faults.tracker,
        rig.simulation.seed,
    )
    .map_err(failed)?;
    let mut served = Ros2Served {
        rig,
        ros2,
        faults,
        limits: CommandLimits::of(rig),
        tracker,
        pending,
        tip: node
            .writer(&ros2.topics.tracker, sensor_qos)
            .map_err(failed)?,
        true_tip: node
            .writer(&ros2.topics.true_tip, sensor_qos)
            .map_err(failed)?,
        cameras: Ros2Cameras::open(&node, rig, ros2, sensor_qos)?,
        insertion: node.reader(insertion_topic, command_qos).map_err(failed)?,
        field: node
            .reader(&ros2.topics.field_command, command_qos)
            .map_err(failed)?,
        held: initial,
        fresh: false,
        report: RigSimReport::default(),
        published_to: f64::NEG_INFINITY,
        last_command: None,
        halted: false,
    };
    let lock = if lock_step {
        let qos = TopicQos::commands();
        Some((
            node.reader::<Float64MultiArray>(RELEASE_TOPIC, qos)
                .map_err(failed)?,
            node.writer::<Float64MultiArray>(RELEASED_TOPIC, qos)
                .map_err(failed)?,
        ))
    } else {
        None
    };
    let mut lock = lock;
    if let Some(tx) = ready {
        // on ROS 2 the rig has no socket address of its own: DDS discovers it
        let _ = tx.send(RigAddresses {
            link: std::net::SocketAddr::from(([0, 0, 0, 0], 0)),
            cameras: None,
        });
    }
    let watchdog = Duration::from_millis(rig.field.watchdog_ms);
    let mut start: Option<Instant> = None;
    let mut commanded = false;
    let mut gone_since: Option<Instant> = None;
    loop {
        let t = if lock_step {
            served.published_to.max(0.0)
        } else {
            start.map_or(0.0, |s| s.elapsed().as_secs_f64() * rig.simulation.speed_up)
        };
        if !lock_step {
            served.report.t_end = t;
        }
        if t > duration_s || stop.load(Ordering::Relaxed) {
            break;
        }
        // the commanding node has gone: once its command topics have no publisher left
        if commanded && served.insertion.publishers() == 0 && served.field.publishers() == 0 {
            let since = *gone_since.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_secs(1) {
                break;
            }
        } else {
            gone_since = None;
        }
        if let Some(c) = served.cameras.as_mut() {
            c.greet(served.published_to.max(0.0))?;
        }
        if served.take_commands()? {
            commanded = true;
            start.get_or_insert_with(Instant::now);
        }
        match lock.as_mut() {
            None => {
                served.publish_until(device, t, true)?;
                served.apply(device, t)?;
            }
            // a request is answered only once steer's readers are seen (else its readings and
            // the answer would go nowhere); steer asks again until answered
            Some((requests, answers)) if served.steer_reads() && answers.subscribers() > 0 => {
                while let Some(got) = requests.take().map_err(failed)? {
                    let Some((until, inclusive)) = parse_release(&got.message) else {
                        continue;
                    };
                    // the commands of the last slot are acknowledged before its release
                    served.take_commands()?;
                    served.apply(device, t)?;
                    served.publish_until(device, until, inclusive)?;
                    let mut sensors: Vec<&dyn Acknowledged> = vec![&served.tip, &served.true_tip];
                    if let Some(c) = &served.cameras {
                        sensors.extend(c.writers());
                    }
                    for w in sensors {
                        if w.readers() > 0 {
                            w.acknowledged(RELEASE_ACK_TIMEOUT)?;
                        }
                    }
                    answers
                        .publish(release_message(until, inclusive))
                        .map_err(failed)?;
                    served.report.t_end = served.report.t_end.max(until);
                }
            }
            Some(_) => {}
        }
        if !lock_step {
            stop_when_silent(
                device,
                served.last_command,
                watchdog,
                &mut served.halted,
                &mut served.report,
            );
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    // the last commands (a lock-step run's stop comes after its last release)
    let t = if lock_step {
        served.published_to.max(0.0)
    } else {
        served.report.t_end
    };
    served.take_commands()?;
    served.apply(device, t)?;
    Ok(served.report)
}
