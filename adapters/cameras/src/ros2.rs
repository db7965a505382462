//! Frames and calibrations as ROS 2 carries them: `sensor_msgs/msg/Image` (mono8) and
//! `sensor_msgs/msg/CameraInfo`, the fields of the `camera_info` YAML files
//! [`PinholeCamera::from_yaml`] reads.

use nalgebra::{Matrix3, Vector3};
use steer_ros2::messages::sensor_msgs::{CameraInfo, Image};
use steer_ros2::messages::std_msgs::Header;

use super::model::Intrinsics;
use super::{CameraError, GreyImage, PinholeCamera};

/// The encodings of one 8-bit grey plane (REP 104's `mono8`, and OpenCV's name for it).
const GREY8: [&str; 2] = ["mono8", "8UC1"];

impl GreyImage {
    /// A `sensor_msgs/msg/Image` of one 8-bit plane (`mono8`); rows padded past the width
    /// (`step > width`) are cut to it.
    ///
    /// # Errors
    /// [`CameraError::Frame`] for another encoding, a step shorter than a row, or data that is
    /// not `height · step` bytes.
    ///
    /// # Example
    /// ```
    /// use steer_ros2::messages::sensor_msgs::Image;
    /// let img = Image { width: 2, height: 1, step: 4, encoding: "mono8".into(), data: vec![5, 6, 0, 0], ..Default::default() };
    /// assert_eq!(steer_cameras::GreyImage::from_ros(&img)?.data, vec![5, 6]);
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn from_ros(img: &Image) -> Result<Self, CameraError> {
        let bad = |why: String| CameraError::Frame {
            name: format!("sensor_msgs/Image in {}", img.header.frame_id),
            why,
        };
        if !GREY8.contains(&img.encoding.as_str()) {
            return Err(bad(format!(
                "encoding \"{}\": steer's tip detection reads mono8 (one 8-bit grey plane)",
                img.encoding
            )));
        }
        let (width, height, step) = (img.width as usize, img.height as usize, img.step as usize);
        if step < width || step.checked_mul(height) != Some(img.data.len()) {
            return Err(bad(format!(
                "{} bytes for {width} × {height} px at {step} bytes a row",
                img.data.len()
            )));
        }
        let data = if step == width {
            img.data.clone()
        } else {
            img.data
                .chunks_exact(step)
                .flat_map(|row| &row[..width])
                .copied()
                .collect()
        };
        Self::new(width, height, data)
    }

    /// The frame as a `mono8` `sensor_msgs/msg/Image` with this header.
    ///
    /// # Example
    /// ```
    /// let f = steer_cameras::GreyImage::new(2, 1, vec![5, 6])?;
    /// let img = f.to_ros(Default::default());
    /// assert_eq!((img.encoding.as_str(), img.step), ("mono8", 2));
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn to_ros(&self, header: Header) -> Image {
        Image {
            header,
            // a frame is at most what `GreyImage::new` holds; ROS's fields are u32
            height: u32::try_from(self.height).unwrap_or(u32::MAX),
            width: u32::try_from(self.width).unwrap_or(u32::MAX),
            encoding: GREY8[0].into(),
            is_bigendian: 0,
            step: u32::try_from(self.width).unwrap_or(u32::MAX),
            data: self.data.clone(),
        }
    }
}

impl PinholeCamera {
    /// The camera a `sensor_msgs/msg/CameraInfo` describes (`k`, `d`, the image size), at the
    /// pose `x_cam = R x_world + t` from the rig's extrinsic calibration. Binning and a region
    /// of interest are refused: steer detects on the full frame.
    ///
    /// # Errors
    /// [`CameraError::Calibration`] naming `topic`: what [`PinholeCamera::from_yaml`] refuses,
    /// a camera matrix with skew or a last row other than `0 0 1`, binning, or a region of
    /// interest.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// use steer_ros2::messages::sensor_msgs::CameraInfo;
    /// let info = CameraInfo {
    ///     width: 640, height: 480, distortion_model: "plumb_bob".into(),
    ///     d: vec![-0.1, 0.01, 0.0, 0.0, 0.0],
    ///     k: [800.0, 0.0, 320.0, 0.0, 810.0, 240.0, 0.0, 0.0, 1.0],
    ///     ..Default::default()
    /// };
    /// let cam = steer_cameras::PinholeCamera::from_camera_info(&info, "/camera/left/camera_info", Matrix3::identity(), Vector3::zeros())?;
    /// assert_eq!((cam.fy, cam.cy, cam.distortion[0]), (810.0, 240.0, -0.1));
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn from_camera_info(
        info: &CameraInfo,
        topic: &str,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self, CameraError> {
        let bad = |why: String| CameraError::Calibration {
            file: topic.into(),
            why,
        };
        let k = &info.k;
        if k[1] != 0.0 || k[3] != 0.0 || k[6..] != [0.0, 0.0, 1.0] {
            return Err(bad(format!(
                "k = {k:?}: a camera matrix [fx 0 cx; 0 fy cy; 0 0 1] is needed"
            )));
        }
        if info.binning_x > 1 || info.binning_y > 1 {
            return Err(bad(format!(
                "binning {} × {}: steer detects on full-resolution frames",
                info.binning_x, info.binning_y
            )));
        }
        let roi = &info.roi;
        let full = roi.x_offset == 0
            && roi.y_offset == 0
            && (roi.width == 0 || roi.width == info.width)
            && (roi.height == 0 || roi.height == info.height);
        if !full {
            return Err(bad(format!(
                "a region of interest ({} × {} at {}, {}): steer detects on the full frame",
                roi.width, roi.height, roi.x_offset, roi.y_offset
            )));
        }
        let model = info.distortion_model.as_str();
        let intrinsics = Intrinsics {
            k,
            model: Some(model),
            d: &info.d,
            width: info.width,
            height: info.height,
        };
        Self::from_intrinsics(&intrinsics, rotation, translation).map_err(bad)
    }

    /// The camera's `sensor_msgs/msg/CameraInfo` with this header: `plumb_bob`, `r` the
    /// identity and `p = [K | 0]` (an unrectified monocular camera, as a camera driver
    /// publishes it).
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// let cam = steer_cameras::PinholeCamera::ideal(800.0, 640, 480, Matrix3::identity(), Vector3::zeros());
    /// let info = cam.camera_info(Default::default());
    /// assert_eq!((info.k[0], info.p[2], info.d.len()), (800.0, 319.5, 5));
    /// ```
    pub fn camera_info(&self, header: Header) -> CameraInfo {
        CameraInfo {
            header,
            height: self.height,
            width: self.width,
            distortion_model: "plumb_bob".into(),
            d: self.distortion.to_vec(),
            k: [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            binning_x: 0,
            binning_y: 0,
            roi: Default::default(),
        }
    }

    /// Whether two cameras have the same intrinsics (focal lengths, principal point and
    /// distortion within 1e-6 of each other relative to their size, the same image size);
    /// poses are not compared.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// let a = steer_cameras::PinholeCamera::ideal(800.0, 640, 480, Matrix3::identity(), Vector3::zeros());
    /// let b = steer_cameras::PinholeCamera { fx: 800.0001, ..a.clone() };
    /// assert!(a.same_intrinsics(&b) && !a.same_intrinsics(&steer_cameras::PinholeCamera { cx: 300.0, ..a.clone() }));
    /// ```
    pub fn same_intrinsics(&self, other: &Self) -> bool {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0);
        (self.width, self.height) == (other.width, other.height)
            && close(self.fx, other.fx)
            && close(self.fy, other.fy)
            && close(self.cx, other.cx)
            && close(self.cy, other.cy)
            && self
                .distortion
                .iter()
                .zip(&other.distortion)
                .all(|(a, b)| close(*a, *b))
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Vector3};
    use steer_ros2::messages::sensor_msgs::{CameraInfo, Image};

    use crate::{GreyImage, PinholeCamera};

    const RIGHT_CAMERA_INFO: &str = include_str!("../../../data/rigs/right_camera.yaml");

    #[test]
    fn a_camera_info_message_gives_the_camera_of_its_yaml_file() {
        // the same calibration through the YAML reader and through the message
        let (r, t) = (
            Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            Vector3::new(0.01, 0.0, 0.25),
        );
        let from_file = PinholeCamera::from_yaml(RIGHT_CAMERA_INFO, "right.yaml", r, t).unwrap();
        let info = from_file.camera_info(Default::default());
        let from_message =
            PinholeCamera::from_camera_info(&info, "/right/camera_info", r, t).unwrap();
        assert_eq!(from_message, from_file);
        // the YAML file's own numbers, read independently of the camera reader
        let doc = &yaml_rust2::YamlLoader::load_from_str(RIGHT_CAMERA_INFO).unwrap()[0];
        let k: Vec<f64> = doc["camera_matrix"]["data"]
            .as_vec()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().or_else(|| v.as_i64().map(|n| n as f64)).unwrap())
            .collect();
        assert_eq!(info.k.to_vec(), k);
        assert_eq!(i64::from(info.width), doc["image_width"].as_i64().unwrap());
    }

    #[test]
    fn what_steer_cannot_use_is_refused_with_the_topic() {
        let good = PinholeCamera::ideal(800.0, 64, 48, Matrix3::identity(), Vector3::zeros())
            .camera_info(Default::default());
        let refuse = |info: CameraInfo, what: &str| {
            let e = PinholeCamera::from_camera_info(
                &info,
                "/cam/info",
                Matrix3::identity(),
                Vector3::zeros(),
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains("/cam/info") && e.contains(what), "{e}");
        };
        let mut skewed = good.clone();
        skewed.k[1] = 0.5;
        refuse(skewed, "camera matrix");
        refuse(
            CameraInfo {
                binning_x: 2,
                ..good.clone()
            },
            "binning",
        );
        let mut roi = good.clone();
        roi.roi.width = 10;
        refuse(roi, "region of interest");
        refuse(
            CameraInfo {
                distortion_model: "equidistant".into(),
                ..good.clone()
            },
            "equidistant",
        );
        refuse(
            CameraInfo {
                d: vec![],
                ..good.clone()
            },
            "distortion_coefficients",
        );
        // an uncalibrated camera publishes zeros
        refuse(
            CameraInfo {
                k: [0.0; 9],
                ..good
            },
            "camera matrix",
        );
    }

    #[test]
    fn frames_cross_as_mono8_and_padded_rows_are_cut() {
        let f = GreyImage::new(3, 2, vec![1, 2, 3, 4, 5, 6]).unwrap();
        assert_eq!(
            GreyImage::from_ros(&f.to_ros(Default::default())).unwrap(),
            f
        );
        let padded = Image {
            width: 3,
            height: 2,
            step: 5,
            encoding: "mono8".into(),
            data: vec![1, 2, 3, 0, 0, 4, 5, 6, 0, 0],
            ..Default::default()
        };
        assert_eq!(GreyImage::from_ros(&padded).unwrap(), f);
        let refused = |img: Image, what: &str| {
            let e = GreyImage::from_ros(&img).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        };
        refused(
            Image {
                encoding: "rgb8".into(),
                ..padded.clone()
            },
            "rgb8",
        );
        refused(
            Image {
                step: 2,
                ..padded.clone()
            },
            "bytes a row",
        );
        refused(
            Image {
                data: vec![0; 9],
                ..padded
            },
            "9 bytes",
        );
    }
}
