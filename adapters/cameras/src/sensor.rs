//! Two cameras as one runner [`Sensor`]: each pair of frames becomes a triangulated 3D tip.

use std::path::Path;

use nalgebra::{Matrix3, SVector};
use steer_framework::{IoError, Sensor, Stamped};

use super::{CameraError, DetectSettings, GreyImage, PinholeCamera, detect_tip, triangulate};

/// A stereo camera pair over recorded frame pairs (in memory or two PNG folders) as a
/// [`Sensor`] of the tip position (m), frame `k` stamped `k / rate`. A pair where either view
/// shows no needle is a missed reading ([`IoError::Timeout`], which the runner counts); the end
/// of the frames is [`IoError::EndOfData`].
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Rotation3, Vector3};
/// use steer_cameras::{render_needle, DetectSettings, PinholeCamera, RenderSettings, StereoTipSensor};
/// use steer_framework::Sensor;
/// let left = PinholeCamera::ideal(1200.0, 320, 240, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.5).into_inner();
/// let right = PinholeCamera::ideal(1200.0, 320, 240, r, Vector3::new(0.0, 0.0, 0.25));
/// let tip = Vector3::new(0.003, 0.001, 0.0);
/// let needle = [tip - Vector3::new(0.02, 0.0, 0.0), tip];
/// let frame = |c: &PinholeCamera| render_needle(c, &needle, &RenderSettings::default()).0;
/// let mut s = StereoTipSensor::new(left.clone(), right.clone(), vec![(frame(&left), frame(&right))], 30.0, DetectSettings::default(), 0.1)?;
/// let r = s.read()?;
/// assert!((r.value - tip).norm() < 1e-4 && r.t == 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct StereoTipSensor {
    left: PinholeCamera,
    right: PinholeCamera,
    frames: Vec<(GreyImage, GreyImage)>,
    rate_hz: f64,
    settings: DetectSettings,
    pixel_std: f64,
    next: usize,
    covariance: Option<Matrix3<f64>>,
}

impl StereoTipSensor {
    /// A sensor over `frames` (left, right) at `rate_hz`, with detection `settings` and the
    /// detector's pixel noise `pixel_std` (px) for the covariance.
    ///
    /// # Errors
    /// [`CameraError::Frame`] for a non-positive rate or pixel noise, or frames whose size is
    /// not their camera's.
    pub fn new(
        left: PinholeCamera,
        right: PinholeCamera,
        frames: Vec<(GreyImage, GreyImage)>,
        rate_hz: f64,
        settings: DetectSettings,
        pixel_std: f64,
    ) -> Result<Self, CameraError> {
        let bad = |why: String| CameraError::Frame {
            name: "stereo".into(),
            why,
        };
        if !(rate_hz.is_finite() && rate_hz > 0.0 && pixel_std.is_finite() && pixel_std > 0.0) {
            return Err(bad(format!(
                "rate {rate_hz} Hz and pixel noise {pixel_std} px must be positive"
            )));
        }
        for (k, (l, r)) in frames.iter().enumerate() {
            for (side, f, c) in [("left", l, &left), ("right", r, &right)] {
                if (f.width, f.height) != (c.width as usize, c.height as usize) {
                    return Err(bad(format!(
                        "{side} frame {k} is {} × {}, its camera {} × {}",
                        f.width, f.height, c.width, c.height
                    )));
                }
            }
        }
        Ok(Self {
            left,
            right,
            frames,
            rate_hz,
            settings,
            pixel_std,
            next: 0,
            covariance: None,
        })
    }

    /// Frame pairs from two folders of PNG files (paired in file-name order).
    ///
    /// # Errors
    /// [`CameraError::Frame`] for unreadable folders or frames, or folders of unequal length.
    ///
    /// # Example
    /// ```no_run
    /// # use nalgebra::{Matrix3, Vector3};
    /// # use steer_cameras::{DetectSettings, PinholeCamera, StereoTipSensor};
    /// # let cam = PinholeCamera::ideal(1200.0, 640, 480, Matrix3::identity(), Vector3::zeros());
    /// let s = StereoTipSensor::from_folders(cam.clone(), cam, "left".as_ref(), "right".as_ref(), 30.0, DetectSettings::default(), 0.1)?;
    /// # Ok::<(), steer_cameras::CameraError>(())
    /// ```
    pub fn from_folders(
        left: PinholeCamera,
        right: PinholeCamera,
        left_dir: &Path,
        right_dir: &Path,
        rate_hz: f64,
        settings: DetectSettings,
        pixel_std: f64,
    ) -> Result<Self, CameraError> {
        let (l, r) = (GreyImage::folder(left_dir)?, GreyImage::folder(right_dir)?);
        if l.len() != r.len() {
            return Err(CameraError::Frame {
                name: format!("{} / {}", left_dir.display(), right_dir.display()),
                why: format!("{} left and {} right frames", l.len(), r.len()),
            });
        }
        Self::new(
            left,
            right,
            l.into_iter().zip(r).collect(),
            rate_hz,
            settings,
            pixel_std,
        )
    }

    /// The covariance of the last reading, m².
    ///
    /// # Example
    /// `None` until a reading, then the triangulation's covariance (sub-millimetre here):
    /// ```
    /// use nalgebra::{Matrix3, Rotation3, Vector3};
    /// use steer_cameras::{render_needle, DetectSettings, PinholeCamera, RenderSettings, StereoTipSensor};
    /// use steer_framework::Sensor;
    /// let left = PinholeCamera::ideal(1200.0, 320, 240, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
    /// let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.5).into_inner();
    /// let right = PinholeCamera::ideal(1200.0, 320, 240, turn, Vector3::new(0.0, 0.0, 0.25));
    /// let needle = [Vector3::new(-0.017, 0.001, 0.0), Vector3::new(0.003, 0.001, 0.0)];
    /// let frame = |c: &PinholeCamera| render_needle(c, &needle, &RenderSettings::default()).0;
    /// let mut s = StereoTipSensor::new(left.clone(), right.clone(), vec![(frame(&left), frame(&right))], 30.0, DetectSettings::default(), 0.1)?;
    /// assert!(s.covariance().is_none());
    /// s.read()?;
    /// assert!(s.covariance().is_some_and(|c| c.trace().sqrt() < 1e-3));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn covariance(&self) -> Option<Matrix3<f64>> {
        self.covariance
    }
}

impl Sensor<3> for StereoTipSensor {
    fn read(&mut self) -> Result<Stamped<SVector<f64, 3>>, IoError> {
        let k = self.next;
        let (l, r) = self.frames.get(k).ok_or_else(|| IoError::EndOfData {
            device: "stereo camera".into(),
        })?;
        self.next += 1;
        let t = k as f64 / self.rate_hz;
        let missed = || IoError::Timeout {
            device: "stereo camera".into(),
            waited_s: 0.0,
        };
        let (a, b) = match (detect_tip(l, &self.settings), detect_tip(r, &self.settings)) {
            (Ok(a), Ok(b)) => (a.tip, b.tip),
            _ => return Err(missed()),
        };
        let tip =
            triangulate(&self.left, &a, &self.right, &b, self.pixel_std).map_err(|_| missed())?;
        self.covariance = Some(tip.covariance);
        Ok(Stamped {
            t,
            value: tip.position,
        })
    }

    fn name(&self) -> &str {
        "stereo camera"
    }

    fn next_stamp(&self) -> Option<f64> {
        (self.next < self.frames.len()).then(|| self.next as f64 / self.rate_hz)
    }
}
