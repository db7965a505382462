//! A magnetic field sensor on ROS 2 as the runner's [`Sensor`]: `sensor_msgs/msg/MagneticField`
//! samples, in teslas (REP 103), their stamps mapped to the run's clock.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::SVector;
use steer_framework::{IoError, Sensor, Stamped};

use crate::error::Ros2Error;
use crate::messages::sensor_msgs::MagneticField;
use crate::node::Ros2Node;
use crate::qos::TopicQos;
use crate::topic::ReaderCounts;
use crate::topic_sensor::TopicSensor;

/// Where a [`Ros2FieldSensor`] reads.
///
/// # Example
/// ```
/// let s = steer_ros2::FieldSensorTopic::new("/emns/field");
/// assert_eq!((s.qos, s.frame_id), (steer_ros2::TopicQos::sensor_data(), None));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FieldSensorTopic {
    /// The topic (resolved in the node's namespace).
    pub topic: String,
    /// The topic's QoS (best effort by default: a sensor's stream).
    pub qos: TopicQos,
    /// The sensor's clock at the run's start, s: stamps map to `stamp − time_origin_s`.
    pub time_origin_s: f64,
    /// How long [`Sensor::read`] waits for a sample.
    pub timeout: Duration,
    /// The frame the field must be given in (`None`: any); a sample in another frame is
    /// refused and counted.
    pub frame_id: Option<String>,
}

impl FieldSensorTopic {
    /// Best effort, time origin 0, a 100 ms read timeout, any frame.
    pub fn new(topic: &str) -> Self {
        Self {
            topic: topic.into(),
            qos: TopicQos::sensor_data(),
            time_origin_s: 0.0,
            timeout: Duration::from_millis(100),
            frame_id: None,
        }
    }
}

/// A field sensor (a Hall probe or magnetometer at the workspace) publishing
/// `sensor_msgs/msg/MagneticField`, as a [`Sensor`] of the field `[Bx, By, Bz]` in teslas;
/// each reading is stamped with the sample's header stamp on the run's clock. The covariance
/// the sample carries is not part of the reading. Readings are passed on as they came: the
/// runner checks them (finite, advancing, not stale, not too far ahead).
///
/// # Example
/// ```no_run
/// use steer_framework::Sensor;
/// use steer_ros2::{FieldSensorTopic, Ros2FieldSensor, Ros2Node, Ros2Settings};
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let mut probe = Ros2FieldSensor::open(&node, FieldSensorTopic::new("/emns/field"))?;
/// let b = probe.read()?; // T
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct Ros2FieldSensor {
    topic: TopicSensor<MagneticField, 3>,
}

impl Ros2FieldSensor {
    /// Subscribes to the sensor's topic and waits (up to the node's discovery timeout) for
    /// its publisher.
    ///
    /// # Errors
    /// The topic's errors ([`Ros2Error::NoPublisher`], [`Ros2Error::WrongType`], …).
    pub fn open(node: &Ros2Node, settings: FieldSensorTopic) -> Result<Self, Ros2Error> {
        let reader = node.reader::<MagneticField>(&settings.topic, settings.qos)?;
        reader.wait_for_publisher(node.settings().discovery_timeout)?;
        let values = |m: &MagneticField| {
            let b = &m.magnetic_field;
            SVector::<f64, 3>::new(b.x, b.y, b.z)
        };
        Ok(Self {
            topic: TopicSensor::new(
                reader,
                |m| &m.header,
                Box::new(values),
                settings.time_origin_s,
                settings.timeout,
                settings.frame_id,
            ),
        })
    }

    /// A handle on the topic's counts (taken, refused, and in [`ReaderCounts::ignored`] the
    /// samples refused for their frame id).
    pub fn counts_handle(&self) -> Arc<ReaderCounts> {
        Arc::clone(&self.topic.counts)
    }
}

impl Sensor<3> for Ros2FieldSensor {
    fn read(&mut self) -> Result<Stamped<SVector<f64, 3>>, IoError> {
        self.topic.read()
    }

    fn name(&self) -> &str {
        &self.topic.name
    }

    /// The stamp of the first sample that has arrived, if any.
    fn next_stamp(&self) -> Option<f64> {
        self.topic.next_stamp()
    }

    fn poll(&mut self, _now: f64) -> Result<Option<Stamped<SVector<f64, 3>>>, IoError> {
        self.topic.poll()
    }
}
