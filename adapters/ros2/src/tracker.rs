//! A tracker on ROS 2 as the runner's [`Sensor`]: `geometry_msgs/msg/PoseStamped` samples,
//! their stamps mapped to the run's clock, positions in metres (REP 103).

use std::sync::Arc;
use std::time::Duration;

use nalgebra::SVector;
use steer_framework::{IoError, Sensor, Stamped};

use crate::error::Ros2Error;
use crate::messages::geometry_msgs::{PoseStamped, Quaternion};
use crate::node::Ros2Node;
use crate::qos::TopicQos;
use crate::topic::ReaderCounts;
use crate::topic_sensor::TopicSensor;

/// What a [`Ros2Tracker`] reads from each pose.
///
/// # Example
/// ```
/// assert_eq!(steer_ros2::PoseReading::Pose.dimension(), 6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseReading {
    /// The position, m: 3 values.
    Position,
    /// The position, m, and the pose's z axis (the needle's heading, as on an OpenIGTLink
    /// tracker): 6 values `[p; h]`.
    Pose,
}

impl PoseReading {
    /// Values per reading.
    pub fn dimension(self) -> usize {
        match self {
            Self::Position => 3,
            Self::Pose => 6,
        }
    }
}

/// The z axis of the rotation of a quaternion (normalized first); NaN for a quaternion of
/// no length, which the runner then refuses as a reading.
///
/// # Example
/// ```
/// use steer_ros2::messages::geometry_msgs::Quaternion;
/// let h = steer_ros2::pose_z_axis(&Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 });
/// assert_eq!(h, [0.0, 0.0, 1.0]);
/// ```
pub fn pose_z_axis(q: &Quaternion) -> [f64; 3] {
    let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if n.is_nan() || n <= f64::EPSILON {
        return [f64::NAN; 3];
    }
    let (x, y, z, w) = (q.x / n, q.y / n, q.z / n, q.w / n);
    [
        2.0 * (x * z + w * y),
        2.0 * (y * z - w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// The quaternion that turns the z axis onto the direction of `h` (the shortest turn; a half
/// turn about x when `h` points down z; NaN when `h` has no length or is not finite).
///
/// # Example
/// ```
/// let q = steer_ros2::heading_quaternion([1.0, 0.0, 0.0]);
/// let h = steer_ros2::pose_z_axis(&q);
/// assert!((h[0] - 1.0).abs() < 1e-15 && h[1].abs() < 1e-15 && h[2].abs() < 1e-15);
/// ```
pub fn heading_quaternion(h: [f64; 3]) -> Quaternion {
    let n = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
    if !n.is_finite() || n <= f64::EPSILON {
        // no direction: no orientation (a reader refuses NaN rather than take a guess)
        return Quaternion {
            x: f64::NAN,
            y: f64::NAN,
            z: f64::NAN,
            w: f64::NAN,
        };
    }
    let [hx, hy, hz] = h.map(|v| v / n);
    let (x, y, z, w) = if hz >= 0.0 {
        // the shortest turn from z: (1 + z·h, z × h), well conditioned in the upper half
        (-hy, hx, 0.0, 1.0 + hz)
    } else {
        // in the lower half: a half turn about x (z onto −z), then the shortest turn from −z,
        // (1 − z·h, −z × h); multiplied out, without the cancellation of 1 + z·h near −z
        (1.0 - hz, 0.0, hx, -hy)
    };
    let m = (x * x + y * y + z * z + w * w).sqrt();
    Quaternion {
        x: x / m,
        y: y / m,
        z: z / m,
        w: w / m,
    }
}

/// Where a [`Ros2Tracker`] reads.
///
/// # Example
/// ```
/// let t = steer_ros2::TrackerTopic::new("/tracker/tip", steer_ros2::PoseReading::Pose);
/// assert_eq!(t.qos, steer_ros2::TopicQos::sensor_data());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerTopic {
    /// The topic (resolved in the node's namespace).
    pub topic: String,
    /// What each pose gives.
    pub reading: PoseReading,
    /// The topic's QoS (best effort by default: a tracker's stream).
    pub qos: TopicQos,
    /// The tracker's clock at the run's start, s: stamps map to `stamp − time_origin_s`.
    pub time_origin_s: f64,
    /// How long [`Sensor::read`] waits for a pose.
    pub timeout: Duration,
    /// The frame the poses must be in (`None`: any); a pose in another frame is refused and
    /// counted.
    pub frame_id: Option<String>,
}

impl TrackerTopic {
    /// Best effort, time origin 0, a 100 ms read timeout, any frame.
    pub fn new(topic: &str, reading: PoseReading) -> Self {
        Self {
            topic: topic.into(),
            reading,
            qos: TopicQos::sensor_data(),
            time_origin_s: 0.0,
            timeout: Duration::from_millis(100),
            frame_id: None,
        }
    }
}

/// A tracker publishing `geometry_msgs/msg/PoseStamped` as a [`Sensor`] of `NY` values:
/// [`Sensor::poll`] takes what has arrived without waiting; each reading is stamped with the
/// pose's header stamp on the run's clock. Readings are passed on as they came: the runner
/// checks them (finite, advancing, not stale, not too far ahead) and stops a run whose
/// tracker falls silent.
///
/// # Example
/// ```no_run
/// use steer_framework::Sensor;
/// use steer_ros2::{PoseReading, Ros2Node, Ros2Settings, Ros2Tracker, TrackerTopic};
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let mut tip = Ros2Tracker::<6>::open(&node, TrackerTopic::new("/tracker/tip", PoseReading::Pose))?;
/// let reading = tip.read()?; // [p (m); heading]
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct Ros2Tracker<const NY: usize> {
    topic: TopicSensor<PoseStamped, NY>,
}

impl<const NY: usize> Ros2Tracker<NY> {
    /// Subscribes to the tracker's topic and waits (up to the node's discovery timeout) for
    /// its publisher.
    ///
    /// # Errors
    /// [`Ros2Error::Settings`] when the reading does not give `NY` values; the topic's errors
    /// ([`Ros2Error::NoPublisher`], [`Ros2Error::WrongType`], …).
    pub fn open(node: &Ros2Node, settings: TrackerTopic) -> Result<Self, Ros2Error> {
        if settings.reading.dimension() != NY {
            return Err(Ros2Error::Settings {
                why: format!(
                    "tracker {}: {:?} gives {} values, not {NY}",
                    settings.topic,
                    settings.reading,
                    settings.reading.dimension()
                ),
            });
        }
        let reader = node.reader::<PoseStamped>(&settings.topic, settings.qos)?;
        reader.wait_for_publisher(node.settings().discovery_timeout)?;
        let with_heading = settings.reading == PoseReading::Pose;
        let values = move |pose: &PoseStamped| {
            let p = &pose.pose.position;
            let mut values = [f64::NAN; 6];
            values[..3].copy_from_slice(&[p.x, p.y, p.z]);
            if with_heading {
                values[3..].copy_from_slice(&pose_z_axis(&pose.pose.orientation));
            }
            SVector::from_fn(|i, _| values[i])
        };
        Ok(Self {
            topic: TopicSensor::new(
                reader,
                |pose| &pose.header,
                Box::new(values),
                settings.time_origin_s,
                settings.timeout,
                settings.frame_id,
            ),
        })
    }

    /// Samples taken, and refused as malformed, so far.
    pub fn counts(&self) -> (usize, usize) {
        self.topic.taken_and_refused()
    }

    /// A handle on the topic's counts (taken, refused, and in [`ReaderCounts::ignored`] the
    /// poses refused for their frame id), to read after the runner has taken the tracker.
    pub fn counts_handle(&self) -> Arc<ReaderCounts> {
        Arc::clone(&self.topic.counts)
    }
}

impl<const NY: usize> Sensor<NY> for Ros2Tracker<NY> {
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        self.topic.read()
    }

    fn name(&self) -> &str {
        &self.topic.name
    }

    /// The stamp of the first pose that has arrived, if any.
    fn next_stamp(&self) -> Option<f64> {
        self.topic.next_stamp()
    }

    fn poll(&mut self, _now: f64) -> Result<Option<Stamped<SVector<f64, NY>>>, IoError> {
        self.topic.poll()
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Quaternion as NaQuaternion, UnitQuaternion, Vector3};

    use super::{heading_quaternion, pose_z_axis};
    use crate::messages::geometry_msgs::Quaternion;

    /// The z axis of `q` by nalgebra's rotation (an implementation of its own).
    fn nalgebra_z_axis(q: &Quaternion) -> Vector3<f64> {
        let r = UnitQuaternion::from_quaternion(NaQuaternion::new(q.w, q.x, q.y, q.z));
        r * Vector3::z()
    }

    #[test]
    fn a_heading_and_its_quaternion_agree_with_nalgebras_rotation() {
        // headings over the sphere, down z included, and lengths other than 1
        let mut headings = vec![
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [0.0, -3.0, 0.0],
        ];
        for i in 0..24 {
            for j in 0..13 {
                let step = std::f64::consts::PI / 12.0;
                let (az, el) = (
                    f64::from(i) * step,
                    -std::f64::consts::FRAC_PI_2 + f64::from(j) * step,
                );
                let r = 0.5 + f64::from(i + j) * 0.1;
                headings.push([
                    r * el.cos() * az.cos(),
                    r * el.cos() * az.sin(),
                    r * el.sin(),
                ]);
            }
        }
        for h in headings {
            let q = heading_quaternion(h);
            let n = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
            let unit = Vector3::new(h[0] / n, h[1] / n, h[2] / n);
            let ours = pose_z_axis(&q);
            let theirs = nalgebra_z_axis(&q);
            for k in 0..3 {
                assert!((ours[k] - unit[k]).abs() < 1e-14, "{h:?}: {ours:?}");
                assert!(
                    (theirs[k] - unit[k]).abs() < 1e-14,
                    "{h:?}: nalgebra {theirs:?}"
                );
            }
            // a unit quaternion
            let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
            assert!((norm - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn no_direction_gives_no_orientation() {
        assert!(heading_quaternion([0.0; 3]).w.is_nan());
        assert!(heading_quaternion([f64::NAN, 0.0, 1.0]).x.is_nan());
        let none = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(pose_z_axis(&none)[2].is_nan());
    }
}
