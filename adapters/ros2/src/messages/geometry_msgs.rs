//! `geometry_msgs`: points, vectors, poses and transforms (metres; quaternions `x, y, z, w`).

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use super::std_msgs::Header;

/// `geometry_msgs/msg/Point`, m.
///
/// # Example
/// ```
/// let p = steer_ros2::messages::geometry_msgs::Point { x: 0.01, y: 0.0, z: 0.0 };
/// assert_eq!(p.x, 0.01);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3` (a field in T, a translation in m).
///
/// # Example
/// ```
/// let b = steer_ros2::messages::geometry_msgs::Vector3 { x: 0.0, y: 0.0, z: 5e-3 };
/// assert_eq!(b.z, 5e-3);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`, `x, y, z, w` (the default is the identity, `w = 1`, as
/// in ROS).
///
/// # Example
/// ```
/// let q = steer_ros2::messages::geometry_msgs::Quaternion::default();
/// assert_eq!((q.x, q.w), (0.0, 1.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`: a position and an orientation.
///
/// # Example
/// ```
/// let pose = steer_ros2::messages::geometry_msgs::Pose::default();
/// assert_eq!(pose.orientation.w, 1.0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped` (a tracker's tip pose; for the needle the pose's z axis is
/// the heading).
///
/// # Example
/// ```
/// let tip = steer_ros2::messages::geometry_msgs::PoseStamped::default();
/// assert!(tip.header.frame_id.is_empty());
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `geometry_msgs/msg/Vector3Stamped` (the field command, T).
///
/// # Example
/// ```
/// let command = steer_ros2::messages::geometry_msgs::Vector3Stamped::default();
/// assert_eq!(command.vector.x, 0.0);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3Stamped {
    /// Time and frame.
    pub header: Header,
    /// The vector.
    pub vector: Vector3,
}

/// `geometry_msgs/msg/PointStamped` (the target).
///
/// # Example
/// ```
/// let target = steer_ros2::messages::geometry_msgs::PointStamped::default();
/// assert_eq!(target.point.z, 0.0);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointStamped {
    /// Time and frame.
    pub header: Header,
    /// The point, m.
    pub point: Point,
}

/// `geometry_msgs/msg/PoseWithCovariance`: a pose with the row-major 6 × 6 covariance of
/// `(x, y, z, rotation about x, y, z)`.
///
/// # Example
/// ```
/// let p = steer_ros2::messages::geometry_msgs::PoseWithCovariance::default();
/// assert_eq!(p.covariance.len(), 36);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6 × 6 covariance (m², m·rad, rad²).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped` (the tip estimate).
///
/// # Example
/// ```
/// let estimate = steer_ros2::messages::geometry_msgs::PoseWithCovarianceStamped::default();
/// assert_eq!(estimate.pose.covariance[0], 0.0);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose and its covariance.
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/Transform`: a translation (m) and a rotation.
///
/// # Example
/// ```
/// let t = steer_ros2::messages::geometry_msgs::Transform::default();
/// assert_eq!(t.rotation.w, 1.0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: the transform from `header.frame_id` to
/// `child_frame_id`.
///
/// # Example
/// ```
/// let tf = steer_ros2::messages::geometry_msgs::TransformStamped { child_frame_id: "tip".into(), ..Default::default() };
/// assert_eq!(tf.child_frame_id, "tip");
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Time and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The transform.
    pub transform: Transform,
}

crate::messages::ros_messages!(
    "geometry_msgs": Point, Vector3, Quaternion, Pose, PoseStamped, Vector3Stamped, PointStamped,
    PoseWithCovariance, PoseWithCovarianceStamped, Transform, TransformStamped,
);
