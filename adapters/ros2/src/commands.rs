//! A device commanded over ROS 2 as the runner's [`Actuator`]: the command's components go
//! out on one topic per device, as ROS drivers expect, each sample acknowledged by the driver
//! (reliable QoS) before the next step; `safe_stop` publishes the safe command and succeeds
//! only when every topic's driver acknowledged it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use nalgebra::SVector;
use steer_framework::{Actuator, IoError};

use crate::error::Ros2Error;
use crate::messages::builtin_interfaces::Time;
use crate::messages::geometry_msgs::{Vector3, Vector3Stamped};
use crate::messages::std_msgs::{
    Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout,
};
use crate::node::Ros2Node;
use crate::qos::{Reliability, TopicQos};
use crate::topic::TopicWriter;

/// One topic of a commanded device and the command components it carries.
///
/// # Example
/// ```
/// use steer_ros2::CommandTopic;
/// let field = CommandTopic::Vector3 { topic: "/emns/field_command".into(), first: 1, frame_id: "emns".into() };
/// assert_eq!(field.components(), 1..4);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CommandTopic {
    /// One component as `std_msgs/msg/Float64` (an insertion speed in m/s, a catheter
    /// length in m).
    Scalar {
        /// The topic.
        topic: String,
        /// The component.
        component: usize,
    },
    /// Three components as `geometry_msgs/msg/Vector3Stamped` (a field in T).
    Vector3 {
        /// The topic.
        topic: String,
        /// The first of the three components.
        first: usize,
        /// The header's frame id.
        frame_id: String,
    },
    /// `len` components as `std_msgs/msg/Float64MultiArray` (coil currents in A, in the
    /// calibration file's order: the convention of ros2_control's forward command
    /// controller), one dimension labelled `label`.
    Array {
        /// The topic.
        topic: String,
        /// The first component.
        first: usize,
        /// How many.
        len: usize,
        /// The dimension's label.
        label: String,
    },
}

impl CommandTopic {
    /// The components it carries.
    pub fn components(&self) -> std::ops::Range<usize> {
        match self {
            Self::Scalar { component, .. } => *component..*component + 1,
            Self::Vector3 { first, .. } => *first..*first + 3,
            Self::Array { first, len, .. } => *first..*first + *len,
        }
    }

    /// The topic.
    pub fn topic(&self) -> &str {
        match self {
            Self::Scalar { topic, .. }
            | Self::Vector3 { topic, .. }
            | Self::Array { topic, .. } => topic,
        }
    }
}

/// How a [`Ros2Actuator`] commands its device.
///
/// # Example
/// ```
/// use steer_ros2::{CommandSettings, CommandTopic};
/// let needle = CommandSettings::new("needle", vec![
///     CommandTopic::Scalar { topic: "/insertion/speed_command".into(), component: 0 },
///     CommandTopic::Vector3 { topic: "/emns/field_command".into(), first: 1, frame_id: "emns".into() },
/// ]);
/// assert_eq!(needle.ack_timeout.as_millis(), 100);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CommandSettings {
    /// The device's name in logs and errors.
    pub device: String,
    /// Its topics; together they carry every component once.
    pub topics: Vec<CommandTopic>,
    /// The topics' QoS: reliable (a command and a STOP must be acknowledged).
    pub qos: TopicQos,
    /// The run's start on the ROS clock, s: a command at run time `t` is stamped
    /// `t + time_origin_s`.
    pub time_origin_s: f64,
    /// How long each command may take to be acknowledged.
    pub ack_timeout: Duration,
    /// How long `safe_stop` may take in all to have its command acknowledged.
    pub stop_within: Duration,
    /// Components `safe_stop` holds at their last value instead of zeroing (a catheter keeps
    /// its length).
    pub hold_on_stop: Vec<usize>,
    /// How long a dropped actuator keeps its writers after its last sample. An acknowledged
    /// sample is in the driver's DDS reader, but a RustDDS reader (0.15) never hands out the
    /// samples of a reliable writer that left before they were taken: a driver built on it
    /// would lose the stop of a steer that exits at once (docs/decisions/0023-ros2.md).
    pub linger: Duration,
}

impl CommandSettings {
    /// Reliable commands, time origin 0, acknowledged within 100 ms, STOP within 5 s, every
    /// component zeroed on stop, the writers kept 500 ms after the last sample.
    pub fn new(device: &str, topics: Vec<CommandTopic>) -> Self {
        Self {
            device: device.into(),
            topics,
            qos: TopicQos::commands(),
            time_origin_s: 0.0,
            ack_timeout: Duration::from_millis(100),
            stop_within: Duration::from_secs(5),
            hold_on_stop: Vec::new(),
            linger: Duration::from_millis(500),
        }
    }
}

/// What a [`Ros2Actuator`] sent and had acknowledged, and how its last `safe_stop` ended.
///
/// # Example
/// ```
/// let c = steer_ros2::CommandCounts::default();
/// assert_eq!(c.acknowledged.load(std::sync::atomic::Ordering::Relaxed), 0);
/// assert!(!c.stop_acknowledged.load(std::sync::atomic::Ordering::Relaxed));
/// ```
#[derive(Debug, Default)]
pub struct CommandCounts {
    /// Commands published (each on every topic of the device).
    pub sent: AtomicUsize,
    /// Commands every topic's subscribers acknowledged in time.
    pub acknowledged: AtomicUsize,
    /// Whether the last `safe_stop` was acknowledged on every topic.
    pub stop_acknowledged: AtomicBool,
}

enum Writer {
    Scalar(TopicWriter<Float64>, usize),
    Vector3(TopicWriter<Vector3Stamped>, usize, String),
    Array(TopicWriter<Float64MultiArray>, usize, usize, String),
}

impl Writer {
    fn publish(&self, stamp: Time, u: &[f64]) -> Result<(), Ros2Error> {
        match self {
            Self::Scalar(w, i) => w.publish(Float64 { data: u[*i] }),
            Self::Vector3(w, first, frame) => w.publish(Vector3Stamped {
                header: Header {
                    stamp,
                    frame_id: frame.clone(),
                },
                vector: Vector3 {
                    x: u[*first],
                    y: u[*first + 1],
                    z: u[*first + 2],
                },
            }),
            Self::Array(w, first, len, label) => w.publish(Float64MultiArray {
                layout: MultiArrayLayout {
                    dim: vec![MultiArrayDimension {
                        label: label.clone(),
                        size: *len as u32,
                        stride: *len as u32,
                    }],
                    data_offset: 0,
                },
                data: u[*first..*first + *len].to_vec(),
            }),
        }
    }

    fn wait_acknowledged(&self, what: &'static str, within: Duration) -> Result<(), Ros2Error> {
        match self {
            Self::Scalar(w, _) => w.wait_acknowledged(what, within),
            Self::Vector3(w, ..) => w.wait_acknowledged(what, within),
            Self::Array(w, ..) => w.wait_acknowledged(what, within),
        }
    }
}

/// A device commanded over ROS 2 as an [`Actuator`] of `NU` inputs: each command is published
/// on every topic of [`CommandSettings::topics`] and must be acknowledged by the topic's
/// reliable subscribers within `ack_timeout`, or the command fails (the runner then stops).
/// A command that is not finite is refused before anything is sent.
///
/// `safe_stop` publishes zeros (holding [`CommandSettings::hold_on_stop`] at their last
/// value) on every topic and succeeds only when each was acknowledged within `stop_within`;
/// a topic with no subscriber, or one that does not acknowledge, makes it an error.
///
/// # Example
/// ```no_run
/// use nalgebra::SVector;
/// use steer_framework::Actuator;
/// use steer_ros2::{CommandSettings, CommandTopic, Ros2Actuator, Ros2Node, Ros2Settings};
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let mut needle = Ros2Actuator::<4>::open(&node, CommandSettings::new("needle", vec![
///     CommandTopic::Scalar { topic: "/insertion/speed_command".into(), component: 0 },
///     CommandTopic::Vector3 { topic: "/emns/field_command".into(), first: 1, frame_id: "emns".into() },
/// ]))?;
/// needle.command_at(0.0, &SVector::from([1e-3, 0.0, 0.02, 0.0]))?;
/// needle.safe_stop()?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Ros2Actuator<const NU: usize> {
    name: String,
    writers: Vec<Writer>,
    settings: CommandSettings,
    last: Option<SVector<f64, NU>>,
    last_t: f64,
    /// When the last sample went out (the linger runs from it).
    last_sent: std::cell::Cell<Option<Instant>>,
    counts: Arc<CommandCounts>,
}

impl<const NU: usize> Drop for Ros2Actuator<NU> {
    /// Keeps the writers until [`CommandSettings::linger`] has passed since the last sample,
    /// so that a driver whose DDS forgets a departed writer's untaken samples still takes it.
    fn drop(&mut self) {
        if let Some(at) = self.last_sent.get() {
            let left = self.settings.linger.saturating_sub(at.elapsed());
            if !left.is_zero() {
                std::thread::sleep(left);
            }
        }
    }
}

impl<const NU: usize> std::fmt::Debug for Ros2Actuator<NU> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Actuator")
            .field("settings", &self.settings)
            .field("last", &self.last)
            .finish_non_exhaustive()
    }
}

impl<const NU: usize> Ros2Actuator<NU> {
    /// Opens the device's topics and waits (up to the node's discovery timeout) for a
    /// subscriber on each.
    ///
    /// # Errors
    /// [`Ros2Error::Settings`] when the topics do not carry each of the `NU` components
    /// exactly once, or their QoS is not reliable; the topics' errors
    /// ([`Ros2Error::NoSubscriber`], [`Ros2Error::WrongType`], …).
    pub fn open(node: &Ros2Node, settings: CommandSettings) -> Result<Self, Ros2Error> {
        let fail = |why: String| Ros2Error::Settings {
            why: format!("device {}: {why}", settings.device),
        };
        if settings.qos.reliability != Reliability::Reliable {
            return Err(fail(
                "commands must be reliable: a best-effort command or STOP is never acknowledged"
                    .into(),
            ));
        }
        let mut carried = [0_usize; NU];
        for t in &settings.topics {
            for i in t.components() {
                match carried.get_mut(i) {
                    Some(n) => *n += 1,
                    None => {
                        return Err(fail(format!(
                            "{} carries component {i} of a {NU}-input command",
                            t.topic()
                        )));
                    }
                }
            }
        }
        if let Some(i) = carried.iter().position(|&n| n != 1) {
            return Err(fail(format!(
                "command component {i} is carried by {} topics, not one",
                carried[i]
            )));
        }
        if let Some(&i) = settings.hold_on_stop.iter().find(|&&i| i >= NU) {
            return Err(fail(format!(
                "holds component {i} of a {NU}-input command on stop"
            )));
        }
        let qos = settings.qos;
        let mut writers = Vec::with_capacity(settings.topics.len());
        for t in &settings.topics {
            let writer = match t {
                CommandTopic::Scalar { topic, component } => {
                    Writer::Scalar(node.writer(topic, qos)?, *component)
                }
                CommandTopic::Vector3 {
                    topic,
                    first,
                    frame_id,
                } => Writer::Vector3(node.writer(topic, qos)?, *first, frame_id.clone()),
                CommandTopic::Array {
                    topic,
                    first,
                    len,
                    label,
                } => Writer::Array(node.writer(topic, qos)?, *first, *len, label.clone()),
            };
            let within = node.settings().discovery_timeout;
            match &writer {
                Writer::Scalar(w, _) => w.wait_for_subscriber(within)?,
                Writer::Vector3(w, ..) => w.wait_for_subscriber(within)?,
                Writer::Array(w, ..) => w.wait_for_subscriber(within)?,
            };
            writers.push(writer);
        }
        Ok(Self {
            name: settings.device.clone(),
            writers,
            settings,
            last: None,
            last_t: 0.0,
            last_sent: std::cell::Cell::new(None),
            counts: Arc::new(CommandCounts::default()),
        })
    }

    /// A handle on the device's counts, to read after the runner has taken the device.
    pub fn counts_handle(&self) -> Arc<CommandCounts> {
        Arc::clone(&self.counts)
    }

    /// The last command sent.
    pub fn last_command(&self) -> Option<&SVector<f64, NU>> {
        self.last.as_ref()
    }

    fn stamp(&self, t: f64) -> Result<Time, IoError> {
        Time::from_seconds(t + self.settings.time_origin_s).ok_or_else(|| IoError::Refused {
            device: self.name.clone(),
            why: format!(
                "the time {t} s (+ origin {} s) has no ROS stamp",
                self.settings.time_origin_s
            ),
        })
    }

    fn io_error(&self, e: Ros2Error) -> IoError {
        match e {
            Ros2Error::NotAcknowledged { within_s, .. } => IoError::Timeout {
                device: format!("{} ({e})", self.name),
                waited_s: within_s,
            },
            other => IoError::Link {
                device: self.name.clone(),
                message: other.to_string(),
            },
        }
    }

    /// Publishes `u` on every topic, then waits for each to be acknowledged until `deadline`.
    fn send(
        &self,
        stamp: Time,
        u: &SVector<f64, NU>,
        what: &'static str,
        deadline: Instant,
    ) -> Result<(), IoError> {
        let mut first_error = None;
        self.last_sent.set(Some(Instant::now()));
        for w in &self.writers {
            if let Err(e) = w.publish(stamp, u.as_slice()) {
                first_error.get_or_insert(self.io_error(e));
            }
        }
        for w in &self.writers {
            let left = deadline.saturating_duration_since(Instant::now());
            if let Err(e) = w.wait_acknowledged(what, left) {
                first_error.get_or_insert(self.io_error(e));
            }
        }
        first_error.map_or(Ok(()), Err)
    }
}

impl<const NU: usize> Actuator<NU> for Ros2Actuator<NU> {
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        let t = self.last_t;
        self.command_at(t, u)
    }

    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(IoError::Refused {
                device: self.name.clone(),
                why: format!("component {i} of the command at t = {t} s is {}", u[i]),
            });
        }
        let stamp = self.stamp(t)?;
        self.last_t = t;
        let deadline = Instant::now() + self.settings.ack_timeout;
        self.counts.sent.fetch_add(1, Ordering::Relaxed);
        self.send(stamp, u, "command", deadline)?;
        self.counts.acknowledged.fetch_add(1, Ordering::Relaxed);
        self.last = Some(*u);
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        let mut stop = SVector::<f64, NU>::zeros();
        if let Some(last) = &self.last {
            for &i in &self.settings.hold_on_stop {
                stop[i] = last[i];
            }
        }
        let stamp = self.stamp(self.last_t).unwrap_or_default();
        let deadline = Instant::now() + self.settings.stop_within;
        self.counts
            .stop_acknowledged
            .store(false, Ordering::Relaxed);
        self.counts.sent.fetch_add(1, Ordering::Relaxed);
        self.send(stamp, &stop, "stop", deadline)?;
        self.counts.acknowledged.fetch_add(1, Ordering::Relaxed);
        self.counts.stop_acknowledged.store(true, Ordering::Relaxed);
        self.last = Some(stop);
        Ok(())
    }

    fn name(&self) -> &str {
        &self.name
    }
}
