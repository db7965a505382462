//! `sensor_msgs`: camera images with their calibration, and magnetic field readings.

use serde::{Deserialize, Serialize};

use super::geometry_msgs::Vector3;
use super::std_msgs::Header;

/// `sensor_msgs/msg/Image`: a camera frame (steer reads `mono8`).
///
/// # Example
/// ```
/// use steer_ros2::messages::sensor_msgs::Image;
/// let frame = Image { height: 2, width: 3, encoding: "mono8".into(), step: 3, data: vec![0; 6], ..Default::default() };
/// assert_eq!(frame.data.len() as u32, frame.height * frame.step);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    /// Time and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding, e.g. `mono8`.
    pub encoding: String,
    /// 1 when multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `height · step` bytes, row by row.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/RegionOfInterest`: a window of the image.
///
/// # Example
/// ```
/// let roi = steer_ros2::messages::sensor_msgs::RegionOfInterest::default();
/// assert!(!roi.do_rectify);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left edge, pixels.
    pub x_offset: u32,
    /// Top edge, pixels.
    pub y_offset: u32,
    /// Height, pixels (0: the full image).
    pub height: u32,
    /// Width, pixels (0: the full image).
    pub width: u32,
    /// Whether the window applies to the rectified image.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`: a camera's calibration (the fields of the ROS `camera_info`
/// YAML files).
///
/// # Example
/// ```
/// let info = steer_ros2::messages::sensor_msgs::CameraInfo { distortion_model: "plumb_bob".into(), ..Default::default() };
/// assert_eq!(info.k.len(), 9);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Time and the camera's optical frame.
    pub header: Header,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial` or `equidistant`.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major 3 × 3.
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3 × 3.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3 × 4.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// `sensor_msgs/msg/MagneticField`: a field reading, T, with its row-major 3 × 3 covariance
/// (T²; all zeros: unknown).
///
/// # Example
/// ```
/// let b = steer_ros2::messages::sensor_msgs::MagneticField::default();
/// assert_eq!(b.magnetic_field_covariance.len(), 9);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MagneticField {
    /// Time and the sensor's frame.
    pub header: Header,
    /// The field, T.
    pub magnetic_field: Vector3,
    /// Its covariance, T², row-major.
    pub magnetic_field_covariance: [f64; 9],
}

crate::messages::ros_messages!("sensor_msgs": Image, RegionOfInterest, CameraInfo, MagneticField);
