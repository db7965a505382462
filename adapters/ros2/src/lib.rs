//! # steer-ros2
//!
//! ROS 2 for steer, without a ROS installation. This crate holds the standard message types a
//! rig exchanges over ROS 2, each with its ROS and DDS names, and their CDR encoding, the bytes
//! that ROS 2's DDS middlewares carry:
//!
//! - [`messages`]: `builtin_interfaces`, `std_msgs`, `geometry_msgs`, `sensor_msgs`,
//!   `nav_msgs` and `tf2_msgs`, field for field in the order of their ROS definitions (CDR is
//!   positional);
//! - [`RosMessage`] and [`dds_topic_name`]: the names DDS sees (`geometry_msgs/msg/PoseStamped`
//!   is the DDS type `geometry_msgs::msg::dds_::PoseStamped_`, the topic `/tracker/tip` is
//!   `rt/tracker/tip`);
//! - [`encode`] and [`decode`]: a sample with its 4-byte encapsulation header, and back, with
//!   malformed and oversized samples refused as typed errors.
//!
//! Units follow REP 103: metres, teslas, seconds. The encoding is checked bit for bit against
//! Eclipse Cyclone DDS's own serializer (`tests/cyclonedds.rs`).
//!
//! # Example
//! ```
//! use steer_ros2::messages::geometry_msgs::{Point, Pose, PoseStamped};
//! use steer_ros2::{RosMessage, decode, encode};
//! let mut pose = PoseStamped::default();
//! pose.header.frame_id = "tracker".into();
//! pose.pose.position = Point { x: 0.01, y: 0.0, z: 0.002 };
//! let bytes = encode(&pose)?;
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]); // little-endian CDR
//! assert_eq!(decode::<PoseStamped>(&bytes)?, pose);
//! assert_eq!(PoseStamped::dds_type_name(), "geometry_msgs::msg::dds_::PoseStamped_");
//! # Ok::<(), steer_ros2::CdrError>(())
//! ```

mod adapter;
mod cdr;
mod commands;
mod display;
mod endpoint;
mod error;
mod field_sensor;
mod lock_step;
pub mod messages;
mod names;
mod node;
mod qos;
mod topic;
mod topic_sensor;
mod tracker;

pub use cdr::{CdrError, MAX_SAMPLE_BYTES, decode, encode};
pub use commands::{CommandCounts, CommandSettings, CommandTopic, Ros2Actuator};
pub use display::{DisplayTopics, Ros2Display};
pub use error::Ros2Error;
pub use field_sensor::{FieldSensorTopic, Ros2FieldSensor};
pub use lock_step::{
    HANDSHAKE_S, RELEASE_TOPIC, RELEASED_TOPIC, Ros2LockStep, parse_release, release_message,
};
pub use names::{NameError, RosMessage, dds_topic_name};
pub use node::{MAX_DOMAIN_ID, Ros2Node, Ros2Settings, resolve_topic};
pub use qos::{Reliability, TopicQos};
pub use topic::{ReaderCounts, Received, TopicReader, TopicWriter};
pub use topic_sensor::{Lookahead, read_within};
pub use tracker::{PoseReading, Ros2Tracker, TrackerTopic, heading_quaternion, pose_z_axis};
