//! Camera needle-tip tracking in pure Rust: a pinhole model with lens distortion read from the
//! calibration files users have, the needle's tip found in a grey frame (Otsu threshold,
//! connected components, the elongated component, its extreme point refined to a fraction of
//! a pixel), two views triangulated to a 3D tip with its covariance, and a renderer of
//! synthetic frames that drives the tests (docs/decisions/0015-camera-tracking.md).
//!
//! Feature `igtl` (default): frames from OpenIGTLink IMAGE messages ([`GreyImage::from_igtl`])
//! and the stereo stream of two camera links ([`StereoStream`]). Feature `ros2`: frames and
//! calibrations from ROS 2 (`sensor_msgs/msg/Image`, `sensor_msgs/msg/CameraInfo`:
//! [`GreyImage::from_ros`], [`PinholeCamera::from_camera_info`]) and the stereo sensor of two
//! ROS 2 cameras ([`Ros2Stereo`]). Without either the crate needs no network code.

mod detect;
mod frame;
mod model;
mod render;
#[cfg(feature = "ros2")]
mod ros2;
#[cfg(feature = "ros2")]
mod ros2_stream;
mod sensor;
#[cfg(feature = "igtl")]
mod stream;
mod triangulate;

pub use detect::{DetectSettings, TipDetection, detect_tip};
pub use frame::GreyImage;
pub use model::PinholeCamera;
pub use render::{RenderSettings, render_needle};
#[cfg(feature = "ros2")]
pub use ros2_stream::{Ros2Camera, Ros2Stereo, Ros2StereoSettings};
pub use sensor::StereoTipSensor;
#[cfg(feature = "igtl")]
pub use stream::StereoStream;
pub use triangulate::{TriangulatedTip, triangulate};

/// A camera-tracking failure.
///
/// # Example
/// ```
/// let e = steer_cameras::CameraError::NoNeedle { why: "empty frame".into() };
/// assert!(e.to_string().contains("no needle"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// A calibration file that cannot be used.
    #[error("{file}: {why}")]
    Calibration {
        /// The file.
        file: String,
        /// What is wrong.
        why: String,
    },
    /// The frame holds no needle-like component.
    #[error("no needle in the frame: {why}")]
    NoNeedle {
        /// Why.
        why: String,
    },
    /// A frame that cannot be read or has the wrong size.
    #[error("frame {name}: {why}")]
    Frame {
        /// Its name or file.
        name: String,
        /// What is wrong.
        why: String,
    },
    /// Rays that do not meet (parallel views).
    #[error("cannot triangulate: {0}")]
    Geometry(String),
    /// A camera topic on ROS 2 that cannot be used (no publisher, another type, …).
    #[cfg(feature = "ros2")]
    #[error(transparent)]
    Ros2(#[from] steer_ros2::Ros2Error),
}
