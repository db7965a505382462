//! The pinhole camera with radial-tangential (OpenCV "plumb bob") distortion, its pose in the
//! rig, and the calibration files users already have (OpenCV `FileStorage` YAML, ROS
//! `camera_info` YAML).

use std::path::Path;

use nalgebra::{Matrix3, Vector2, Vector3};
use yaml_rust2::{Yaml, YamlLoader};

use super::CameraError;

/// Intrinsics as calibration files and messages carry them: the row-major camera matrix, the
/// distortion model and its coefficients, the image size (px).
pub(crate) struct Intrinsics<'a> {
    /// Row-major 3 × 3.
    pub k: &'a [f64],
    /// `plumb_bob` when `None`.
    pub model: Option<&'a str>,
    /// `k1 k2 p1 p2 [k3 …]`.
    pub d: &'a [f64],
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

/// A calibrated camera: intrinsics `fx, fy, cx, cy` (px), distortion `k1 k2 p1 p2 k3`, image
/// size, and the pose `x_cam = R x_world + t` (m).
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// let cam = steer_cameras::PinholeCamera::ideal(800.0, 640, 480, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.3));
/// let px = cam.project(&Vector3::new(0.0, 0.0, 0.0)).unwrap();
/// assert_eq!((px.x, px.y), (319.5, 239.5));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PinholeCamera {
    /// Focal lengths, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// `k1 k2 p1 p2 k3`.
    pub distortion: [f64; 5],
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// World → camera rotation.
    pub rotation: Matrix3<f64>,
    /// World → camera translation, m.
    pub translation: Vector3<f64>,
}

impl PinholeCamera {
    /// An undistorted camera with square pixels, the principal point at the image centre.
    pub fn ideal(
        focal_px: f64,
        width: u32,
        height: u32,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Self {
        Self {
            fx: focal_px,
            fy: focal_px,
            cx: (f64::from(width) - 1.0) / 2.0,
            cy: (f64::from(height) - 1.0) / 2.0,
            distortion: [0.0; 5],
            width,
            height,
            rotation,
            translation,
        }
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// The pixel of a world point, or `None` behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let c = self.rotation * p + self.translation;
        if c.z.is_nan() || c.z <= 0.0 {
            return None;
        }
        let (x, y) = self.distort(c.x / c.z, c.y / c.z);
        Some(Vector2::new(self.fx * x + self.cx, self.fy * y + self.cy))
    }

    /// The viewing ray of a pixel in the world: the camera centre and a unit direction. The
    /// distortion is inverted by fixed-point iteration (20 steps, converged to 1e-12 for the
    /// distortions of real lenses).
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector2, Vector3};
    /// let cam = steer_cameras::PinholeCamera::ideal(800.0, 640, 480, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.3));
    /// let (o, d) = cam.ray(&Vector2::new(319.5, 239.5));
    /// assert!((o - Vector3::new(0.0, 0.0, -0.3)).norm() < 1e-15 && (d - Vector3::z()).norm() < 1e-15);
    /// ```
    pub fn ray(&self, px: &Vector2<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let (xd, yd) = ((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            x += xd - dx;
            y += yd - dy;
        }
        let rt = self.rotation.transpose();
        let origin = -(rt * self.translation);
        (origin, (rt * Vector3::new(x, y, 1.0)).normalize())
    }

    /// Reads intrinsics from an OpenCV `FileStorage` YAML (`camera_matrix`,
    /// `distortion_coefficients`, optional `image_width`/`image_height`) or a ROS
    /// `camera_info` YAML (`image_width`, `image_height`, `camera_matrix`,
    /// `distortion_model: plumb_bob`, `distortion_coefficients`); the pose is given separately
    /// (it comes from an extrinsic calibration).
    ///
    /// # Errors
    /// [`CameraError::Calibration`] naming the file and the key.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// let ros = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [800, 0, 320, 0, 810, 240, 0, 0, 1]\n\
    ///            distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.1, 0.01, 0, 0, 0]\n";
    /// let cam = steer_cameras::PinholeCamera::from_yaml(ros, "left.yaml", Matrix3::identity(), Vector3::zeros())?;
    /// assert_eq!((cam.fy, cam.cy, cam.distortion[0]), (810.0, 240.0, -0.1));
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn from_yaml(
        text: &str,
        name: &str,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self, CameraError> {
        let bad = |why: String| CameraError::Calibration {
            file: name.into(),
            why,
        };
        // OpenCV writes a `%YAML:1.0` directive that YAML 1.2 parsers refuse
        let body: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("%YAML"))
            .collect::<Vec<_>>()
            .join("\n");
        steer_framework::files::refuse_yaml_aliases(&body).map_err(|(line, column)| {
            bad(format!(
                "a YAML alias at line {line} column {column}: aliases are refused"
            ))
        })?;
        let docs = YamlLoader::load_from_str(&body).map_err(|e| bad(format!("not YAML: {e}")))?;
        let doc = docs.first().ok_or_else(|| bad("empty file".into()))?;
        let matrix = |key: &str| -> Result<Vec<f64>, CameraError> {
            let data = &doc[key]["data"];
            let list = data
                .as_vec()
                .ok_or_else(|| bad(format!("{key}.data: expected a list of numbers")))?;
            list.iter()
                .enumerate()
                .map(|(i, v)| {
                    v.as_f64()
                        .or_else(|| v.as_i64().map(|n| n as f64))
                        .ok_or_else(|| bad(format!("{key}.data[{i}]: expected a number")))
                })
                .collect()
        };
        let k = matrix("camera_matrix")?;
        let d = matrix("distortion_coefficients")?;
        let size = |key: &str| doc[key].as_i64().and_then(|v| u32::try_from(v).ok());
        let (width, height) = match (size("image_width"), size("image_height")) {
            (Some(w), Some(h)) => (w, h),
            _ => return Err(bad("image_width and image_height are needed".into())),
        };
        let intrinsics = Intrinsics {
            k: &k,
            model: doc["distortion_model"].as_str(),
            d: &d,
            width,
            height,
        };
        let cam = Self::from_intrinsics(&intrinsics, rotation, translation).map_err(bad)?;
        if !matches!(doc["camera_matrix"], Yaml::Hash(_)) {
            return Err(bad("camera_matrix: expected rows, cols and data".into()));
        }
        Ok(cam)
    }

    /// A camera of these intrinsics at this pose: the checks every calibration source shares
    /// (a 3 × 3 camera matrix with positive focal lengths, `plumb_bob` distortion of 4 or 5
    /// coefficients, or `rational_polynomial` whose higher terms are 0). The reason when they
    /// fail.
    pub(crate) fn from_intrinsics(
        i: &Intrinsics<'_>,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self, String> {
        let k = i.k;
        if k.len() != 9 {
            return Err(format!(
                "camera_matrix.data: {} numbers, expected 9",
                k.len()
            ));
        }
        if let Some(model) = i.model
            && model != "plumb_bob"
            && model != "rational_polynomial"
        {
            return Err(format!(
                "distortion_model \"{model}\": only plumb_bob (k1 k2 p1 p2 k3) is supported"
            ));
        }
        let d = i.d;
        if d.len() < 4 || d.iter().skip(5).any(|v| *v != 0.0) {
            return Err(format!(
                "distortion_coefficients: {} numbers; k1 k2 p1 p2 [k3] are supported, higher terms must be 0",
                d.len()
            ));
        }
        let cam = Self {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            distortion: [d[0], d[1], d[2], d[3], d.get(4).copied().unwrap_or(0.0)],
            width: i.width,
            height: i.height,
            rotation,
            translation,
        };
        if !(cam.fx > 0.0 && cam.fy > 0.0 && cam.fx.is_finite() && cam.fy.is_finite()) {
            return Err(format!(
                "focal lengths {} and {} must be positive",
                cam.fx, cam.fy
            ));
        }
        Ok(cam)
    }

    /// [`PinholeCamera::from_yaml`] on a file.
    ///
    /// # Errors
    /// [`CameraError::Calibration`].
    ///
    /// # Example
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// use steer_cameras::PinholeCamera;
    /// let file = std::env::temp_dir().join(format!("steer-doc-left-{}.yaml", std::process::id()));
    /// std::fs::write(&file, "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  \
    ///     data: [800, 0, 320, 0, 810, 240, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  \
    ///     rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n")?;
    /// let cam = PinholeCamera::load(&file, Matrix3::identity(), Vector3::zeros())?;
    /// assert_eq!((cam.fx, cam.cx), (800.0, 320.0));
    /// let missing = PinholeCamera::load("no/such/left.yaml".as_ref(), Matrix3::identity(), Vector3::zeros());
    /// assert!(missing.unwrap_err().to_string().contains("no/such/left.yaml"));
    /// # std::fs::remove_file(&file)?;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn load(
        path: &Path,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self, CameraError> {
        let text =
            steer_framework::files::read_capped(path, steer_framework::files::CONFIG_FILE_LIMIT)
                .map_err(|e| CameraError::Calibration {
                    file: path.display().to_string(),
                    why: e.to_string(),
                })?;
        Self::from_yaml(&text, &path.display().to_string(), rotation, translation)
    }
}
