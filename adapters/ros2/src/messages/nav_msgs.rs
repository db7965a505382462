//! `nav_msgs`: paths.

use serde::{Deserialize, Serialize};

use super::geometry_msgs::PoseStamped;
use super::std_msgs::Header;

/// `nav_msgs/msg/Path`: poses along a path (the reference path RViz draws).
///
/// # Example
/// ```
/// let path = steer_ros2::messages::nav_msgs::Path::default();
/// assert!(path.poses.is_empty());
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Time and frame of the path.
    pub header: Header,
    /// The poses, in order.
    pub poses: Vec<PoseStamped>,
}

crate::messages::ros_messages!("nav_msgs": Path);
