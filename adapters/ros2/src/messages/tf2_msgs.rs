//! `tf2_msgs`: the transforms published on `/tf`.

use serde::{Deserialize, Serialize};

use super::geometry_msgs::TransformStamped;

/// `tf2_msgs/msg/TFMessage`: transforms between frames.
///
/// # Example
/// ```
/// let tf = steer_ros2::messages::tf2_msgs::TFMessage::default();
/// assert!(tf.transforms.is_empty());
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

crate::messages::ros_messages!("tf2_msgs": TFMessage);
