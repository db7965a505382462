//! `std_msgs`: headers and plain values.

use serde::{Deserialize, Serialize};

use super::builtin_interfaces::Time;

/// `std_msgs/msg/Header`: when, and in which frame.
///
/// # Example
/// ```
/// use steer_ros2::messages::std_msgs::Header;
/// let h = Header { frame_id: "tracker".into(), ..Header::default() };
/// assert_eq!(h.stamp.sec, 0);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data.
    pub stamp: Time,
    /// The frame the data are in.
    pub frame_id: String,
}

/// `std_msgs/msg/Float64`: one value (an insertion speed in m/s, a catheter length in m).
///
/// # Example
/// ```
/// let speed = steer_ros2::messages::std_msgs::Float64 { data: 1e-3 };
/// assert_eq!(speed.data, 1e-3);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}

/// `std_msgs/msg/MultiArrayDimension`: one dimension of a multi-array's layout.
///
/// # Example
/// ```
/// use steer_ros2::messages::std_msgs::MultiArrayDimension;
/// let coils = MultiArrayDimension { label: "coils".into(), size: 8, stride: 8 };
/// assert_eq!(coils.size, 8);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// The dimension's name.
    pub label: String,
    /// Its length.
    pub size: u32,
    /// Elements per step of it.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`: how a multi-array's data are laid out.
///
/// # Example
/// ```
/// let layout = steer_ros2::messages::std_msgs::MultiArrayLayout::default();
/// assert!(layout.dim.is_empty());
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// The dimensions, outermost first.
    pub dim: Vec<MultiArrayDimension>,
    /// Elements before the data start.
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`: values with a layout (coil currents in A, in the order of
/// the calibration file, as ros2_control's forward command controller takes them).
///
/// # Example
/// ```
/// let currents = steer_ros2::messages::std_msgs::Float64MultiArray { data: vec![0.5; 8], ..Default::default() };
/// assert_eq!(currents.data.len(), 8);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// The layout.
    pub layout: MultiArrayLayout,
    /// The values.
    pub data: Vec<f64>,
}

crate::messages::ros_messages!("std_msgs": Header, Float64, MultiArrayDimension, MultiArrayLayout, Float64MultiArray);
