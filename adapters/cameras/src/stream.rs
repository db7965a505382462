//! Two cameras' frames over OpenIGTLink (IMAGE messages) as one live tip sensor.

use nalgebra::Vector2;

use super::{DetectSettings, GreyImage, PinholeCamera, detect_tip, triangulate};
use steer_igtl::{Convert, IgtlError, IgtlSensor, LinkSettings, Message, Received, Timestamp};

/// A stereo pair whose frames arrive as OpenIGTLink IMAGE messages (8-bit grey, one device
/// per camera, the two views of one instant carrying the same time stamp), as the tip-position
/// sensor (m) of the runner: [`StereoStream::connect`] gives an [`IgtlSensor`] whose receiver
/// pairs the views, finds the tip in each and triangulates it, off the control thread. A pair
/// where either view shows no needle, or whose rays do not meet, is counted as ignored
/// ([`IgtlSensor::counts`]), not read; an unpaired view is dropped when the other camera moves on.
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Rotation3, Vector3};
/// use steer_cameras::{render_needle, DetectSettings, PinholeCamera, RenderSettings, StereoStream};
/// use steer_igtl::{Image, IgtlServer, LinkSettings, Message, Timestamp};
/// use steer_framework::Sensor;
/// let left = PinholeCamera::ideal(1200.0, 320, 240, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.5).into_inner();
/// let right = PinholeCamera::ideal(1200.0, 320, 240, r, Vector3::new(0.0, 0.0, 0.25));
/// let server = IgtlServer::bind("127.0.0.1:0")?;
/// let stream = StereoStream::new(left.clone(), right.clone(), "CameraLeft", "CameraRight");
/// let mut sensor = stream.connect(LinkSettings::new(server.local_addr()?, "stereo camera"))?;
/// let mut node = server.accept()?;
/// let tip = Vector3::new(0.003, 0.001, 0.0);
/// let needle = [tip - Vector3::new(0.02, 0.0, 0.0), tip];
/// for (device, cam) in [("CameraLeft", &left), ("CameraRight", &right)] {
///     let frame = render_needle(cam, &needle, &RenderSettings::default()).0;
///     let image = Image::grey8(320, 240, frame.data.clone());
///     node.send(device, Timestamp::from_seconds(0.5), &Message::Image(image))?;
/// }
/// let reading = sensor.read()?;
/// assert!((reading.value - tip).norm() < 1e-4 && reading.t == 0.5);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct StereoStream {
    /// The left camera.
    pub left: PinholeCamera,
    /// The right camera.
    pub right: PinholeCamera,
    /// Device name of the left camera's IMAGE messages.
    pub left_device: String,
    /// Device name of the right camera's IMAGE messages.
    pub right_device: String,
    /// How the tip is found in each view.
    pub detect: DetectSettings,
    /// The detector's pixel noise, px (for the covariance).
    pub pixel_std: f64,
}

impl StereoStream {
    /// The pair with default detection and a pixel noise of 0.1 px (what the detector reaches
    /// at 5 grey levels of noise, docs/decisions/0015-camera-tracking.md).
    pub fn new(
        left: PinholeCamera,
        right: PinholeCamera,
        left_device: &str,
        right_device: &str,
    ) -> Self {
        Self {
            left,
            right,
            left_device: left_device.into(),
            right_device: right_device.into(),
            detect: DetectSettings::default(),
            pixel_std: 0.1,
        }
    }

    /// Connects to the node that serves the frames (with the back-off of `settings`) and starts
    /// the receiver.
    ///
    /// # Errors
    /// [`IgtlError::Malformed`] for equal device names or a non-positive pixel noise; the
    /// connection's error when no attempt succeeds.
    pub fn connect(self, settings: LinkSettings) -> Result<IgtlSensor<3>, IgtlError> {
        if self.left_device == self.right_device
            || !(self.pixel_std.is_finite() && self.pixel_std > 0.0)
        {
            return Err(IgtlError::Malformed {
                kind: "IMAGE".into(),
                device: format!("{} / {}", self.left_device, self.right_device),
                why: format!(
                    "two different camera devices and a positive pixel noise are needed (got {} px)",
                    self.pixel_std
                ),
            });
        }
        let mut pending: [Option<(Timestamp, GreyImage)>; 2] = [None, None];
        IgtlSensor::connect_with(settings, move |got| self.pair(&mut pending, got))
    }

    fn pair(&self, pending: &mut [Option<(Timestamp, GreyImage)>; 2], got: &Received) -> Convert {
        let side = if got.header.device == self.left_device {
            0
        } else if got.header.device == self.right_device {
            1
        } else {
            return Convert::Skip;
        };
        let Message::Image(image) = &got.message else {
            return Convert::Ignored;
        };
        let Ok(frame) = GreyImage::from_igtl(image) else {
            return Convert::Ignored;
        };
        let stamp = got.header.timestamp;
        pending[side] = Some((stamp, frame));
        let other = &pending[1 - side];
        match other {
            Some((t, _)) if *t == stamp => {}
            // the other view of this instant has not come yet (or never will)
            _ => return Convert::Skip,
        }
        let (Some((_, l)), Some((_, r))) = (pending[0].take(), pending[1].take()) else {
            return Convert::Skip;
        };
        match self.locate(&l, &r) {
            Some(p) => Convert::Reading(p.to_vec()),
            None => Convert::Ignored,
        }
    }

    fn locate(&self, l: &GreyImage, r: &GreyImage) -> Option<[f64; 3]> {
        let size = |f: &GreyImage, c: &PinholeCamera| {
            (f.width, f.height) == (c.width as usize, c.height as usize)
        };
        if !(size(l, &self.left) && size(r, &self.right)) {
            return None;
        }
        let a: Vector2<f64> = detect_tip(l, &self.detect).ok()?.tip;
        let b: Vector2<f64> = detect_tip(r, &self.detect).ok()?.tip;
        let tip = triangulate(&self.left, &a, &self.right, &b, self.pixel_std).ok()?;
        let p = tip.position;
        Some([p.x, p.y, p.z])
    }
}
