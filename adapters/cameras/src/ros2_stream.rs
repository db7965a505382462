//! Two cameras on ROS 2 (`sensor_msgs/msg/Image` with `sensor_msgs/msg/CameraInfo` per camera)
//! as the tip-position sensor (m) of the runner.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nalgebra::{Matrix3, SVector, Vector2, Vector3};
use steer_framework::{IoError, Sensor, Stamped};
use steer_ros2::messages::builtin_interfaces::Time;
use steer_ros2::messages::sensor_msgs::{CameraInfo, Image};
use steer_ros2::{Lookahead, ReaderCounts, Ros2Node, TopicQos, TopicReader};

use super::{CameraError, DetectSettings, GreyImage, PinholeCamera, detect_tip, triangulate};

/// One camera's topics and its place in the rig.
///
/// # Example
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// let left = steer_cameras::Ros2Camera::new("/camera/left", Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// assert_eq!((left.image.as_str(), left.camera_info.as_str()), ("/camera/left/image_raw", "/camera/left/camera_info"));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Camera {
    /// Its frames, `sensor_msgs/msg/Image` (mono8).
    pub image: String,
    /// Its calibration, `sensor_msgs/msg/CameraInfo`.
    pub camera_info: String,
    /// World → camera rotation (from the rig's extrinsic calibration).
    pub rotation: Matrix3<f64>,
    /// World → camera translation, m.
    pub translation: Vector3<f64>,
    /// The intrinsics the rig expects (from its calibration file): the `CameraInfo` on the
    /// topic must agree ([`PinholeCamera::same_intrinsics`]). `None`: the topic's are used.
    pub expected: Option<PinholeCamera>,
}

impl Ros2Camera {
    /// The camera under `prefix` as ROS camera drivers name it (`prefix/image_raw`,
    /// `prefix/camera_info`), its intrinsics taken from the topic.
    pub fn new(prefix: &str, rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        let (image, camera_info) = Self::topics(prefix);
        Self {
            image,
            camera_info,
            rotation,
            translation,
            expected: None,
        }
    }

    /// The frames' and the calibration's topics of the camera under `prefix`, as ROS camera
    /// drivers name them (for a node that publishes them).
    ///
    /// # Example
    /// ```
    /// let (image, info) = steer_cameras::Ros2Camera::topics("/camera/left/");
    /// assert_eq!((image.as_str(), info.as_str()), ("/camera/left/image_raw", "/camera/left/camera_info"));
    /// ```
    pub fn topics(prefix: &str) -> (String, String) {
        let prefix = prefix.trim_end_matches('/');
        (
            format!("{prefix}/image_raw"),
            format!("{prefix}/camera_info"),
        )
    }
}

/// Settings of a [`Ros2Stereo`].
///
/// # Example
/// ```
/// let s = steer_cameras::Ros2StereoSettings::default();
/// assert_eq!((s.pixel_std, s.timeout.as_millis()), (0.1, 100));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2StereoSettings {
    /// The frames' and calibrations' QoS (best effort by default: a camera's stream).
    pub qos: TopicQos,
    /// The cameras' clock at the run's start, s: stamps map to `stamp − time_origin_s`.
    pub time_origin_s: f64,
    /// How long [`Sensor::read`] waits for a pair.
    pub timeout: Duration,
    /// How the tip is found in each view.
    pub detect: DetectSettings,
    /// The detector's pixel noise, px (for the triangulation).
    pub pixel_std: f64,
}

impl Default for Ros2StereoSettings {
    /// Best effort, time origin 0, a 100 ms read timeout, default detection, 0.1 px (what the
    /// detector reaches at 5 grey levels of noise, docs/decisions/0015-camera-tracking.md).
    fn default() -> Self {
        Self {
            qos: TopicQos::sensor_data(),
            time_origin_s: 0.0,
            timeout: Duration::from_millis(100),
            detect: DetectSettings::default(),
            pixel_std: 0.1,
        }
    }
}

/// Frames of one camera waiting for the other's of the same instant: about a second at 30 Hz,
/// so that a camera whose frames come late (a resent fragment, a busy machine) is waited for.
/// Taking one frame per camera at a time instead, and leaving the rest in DDS's cache, made
/// the control loop late at 4× on the wall clock.
const UNPAIRED_KEPT: usize = 32;

/// One camera of a running [`Ros2Stereo`].
struct View {
    image: TopicReader<Image>,
    info: TopicReader<CameraInfo>,
    camera: PinholeCamera,
    waiting: VecDeque<(Time, Image)>,
}

impl View {
    /// The first calibration on the camera's topic, within `within`.
    fn calibration(
        info: &mut TopicReader<CameraInfo>,
        mount: &Ros2Camera,
        within: Duration,
    ) -> Result<PinholeCamera, CameraError> {
        let deadline = Instant::now() + within;
        loop {
            if let Some(got) = info.take()? {
                let camera = PinholeCamera::from_camera_info(
                    &got.message,
                    info.topic(),
                    mount.rotation,
                    mount.translation,
                )?;
                if let Some(expected) = &mount.expected
                    && !camera.same_intrinsics(expected)
                {
                    return Err(CameraError::Calibration {
                        file: info.topic().into(),
                        why: format!(
                            "the camera publishes fx {} fy {} cx {} cy {} k {:?} at {} × {} px, \
                             the rig file's calibration is fx {} fy {} cx {} cy {} k {:?} at {} × {} px",
                            camera.fx,
                            camera.fy,
                            camera.cx,
                            camera.cy,
                            camera.distortion,
                            camera.width,
                            camera.height,
                            expected.fx,
                            expected.fy,
                            expected.cx,
                            expected.cy,
                            expected.distortion,
                            expected.width,
                            expected.height
                        ),
                    });
                }
                return Ok(camera);
            }
            if Instant::now() >= deadline {
                return Err(CameraError::Calibration {
                    file: info.topic().into(),
                    why: format!(
                        "no sensor_msgs/CameraInfo came within {} s (a camera driver publishes one with every frame)",
                        within.as_secs_f64()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Takes what has arrived: frames into `waiting` (the oldest dropped past
    /// [`UNPAIRED_KEPT`], counted in `unpaired`), calibrations checked against the one the run
    /// started with.
    fn take(&mut self, unpaired: &mut usize) -> Result<(), IoError> {
        let device = |topic: &str, why: String| IoError::Device {
            device: topic.into(),
            message: why,
        };
        while let Some(got) = self
            .info
            .take()
            .map_err(|e| device(self.info.topic(), e.to_string()))?
        {
            let now = PinholeCamera::from_camera_info(
                &got.message,
                self.info.topic(),
                self.camera.rotation,
                self.camera.translation,
            )
            .map_err(|e| device(self.info.topic(), e.to_string()))?;
            if !now.same_intrinsics(&self.camera) {
                return Err(device(
                    self.info.topic(),
                    "the camera's calibration changed during the run: the tip would be \
                     triangulated with the wrong intrinsics"
                        .into(),
                ));
            }
        }
        while let Some(got) = self
            .image
            .take()
            .map_err(|e| device(self.image.topic(), e.to_string()))?
        {
            self.waiting
                .push_back((got.message.header.stamp, got.message));
            if self.waiting.len() > UNPAIRED_KEPT {
                self.waiting.pop_front();
                *unpaired += 1;
            }
        }
        Ok(())
    }

    /// The frame as the detector reads it, or why it cannot be.
    fn frame(&self, img: &Image) -> Result<GreyImage, IoError> {
        let device = |why: String| IoError::Device {
            device: self.image.topic().into(),
            message: why,
        };
        let frame = GreyImage::from_ros(img).map_err(|e| device(e.to_string()))?;
        if (frame.width, frame.height) != (self.camera.width as usize, self.camera.height as usize)
        {
            return Err(device(format!(
                "a {} × {} px frame from a camera calibrated at {} × {} px",
                frame.width, frame.height, self.camera.width, self.camera.height
            )));
        }
        Ok(frame)
    }
}

/// Two cameras publishing `sensor_msgs/msg/Image` (mono8) and `sensor_msgs/msg/CameraInfo`,
/// as a [`Sensor`] of the tip's position (m): the two views of one instant (the same header
/// stamp) are paired, the tip found in each and triangulated, when the runner polls (the
/// readings in lock step are then exactly those of the released frames). A pair where either
/// view shows no needle, or whose rays do not meet, is counted as ignored
/// ([`ReaderCounts::ignored`]); a view whose partner never comes is dropped when newer frames
/// of the other camera are paired (counted in [`Ros2Stereo::unpaired`]).
///
/// The intrinsics come from each camera's `CameraInfo` (the first one, waited for at start;
/// a later one that differs stops the run with an error), the poses from the rig. A frame of
/// another encoding or size is an error, not a miss: every later frame would be one too.
///
/// # Example
/// ```no_run
/// use nalgebra::{Matrix3, Vector3};
/// use steer_cameras::{Ros2Camera, Ros2Stereo, Ros2StereoSettings};
/// use steer_framework::Sensor;
/// use steer_ros2::{Ros2Node, Ros2Settings};
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let left = Ros2Camera::new("/camera/left", Matrix3::identity(), Vector3::new(0.0, 0.0, 0.25));
/// let right = Ros2Camera::new("/camera/right", Matrix3::identity(), Vector3::new(-0.05, 0.0, 0.25));
/// let mut tip = Ros2Stereo::open(&node, [left, right], Ros2StereoSettings::default())?;
/// let reading = tip.read()?; // the tip, m, at the frames' stamp
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Ros2Stereo {
    name: String,
    views: RefCell<[View; 2]>,
    cameras: [PinholeCamera; 2],
    settings: Ros2StereoSettings,
    ahead: Lookahead<Stamped<SVector<f64, 3>>>,
    unpaired: RefCell<usize>,
    counts: Arc<ReaderCounts>,
}

impl std::fmt::Debug for Ros2Stereo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Stereo")
            .field("name", &self.name)
            .field("left", &self.cameras[0])
            .field("right", &self.cameras[1])
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl Ros2Stereo {
    /// Subscribes to both cameras' frames and calibrations, waits (up to the node's
    /// discovery timeout) for their publishers and for each camera's first `CameraInfo`.
    ///
    /// # Errors
    /// [`CameraError::Calibration`] for equal image topics, a non-positive pixel noise, a
    /// calibration steer cannot use, or one that disagrees with [`Ros2Camera::expected`];
    /// [`CameraError::Ros2`] for the topics' errors (no publisher, a wrong type, …).
    pub fn open(
        node: &Ros2Node,
        cameras: [Ros2Camera; 2],
        settings: Ros2StereoSettings,
    ) -> Result<Self, CameraError> {
        let [left, right] = &cameras;
        if left.image == right.image
            || !(settings.pixel_std.is_finite() && settings.pixel_std > 0.0)
        {
            return Err(CameraError::Calibration {
                file: format!("{} / {}", left.image, right.image),
                why: format!(
                    "two different image topics and a positive pixel noise are needed (got {} px)",
                    settings.pixel_std
                ),
            });
        }
        let within = node.settings().discovery_timeout;
        // every reader first: a camera node may wait for all of them before it publishes
        let mut readers = Vec::with_capacity(2);
        for mount in &cameras {
            readers.push((
                node.reader::<Image>(&mount.image, settings.qos)?,
                node.reader::<CameraInfo>(&mount.camera_info, settings.qos)?,
            ));
        }
        for (image, info) in &readers {
            image.wait_for_publisher(within)?;
            info.wait_for_publisher(within)?;
        }
        let mut views = Vec::with_capacity(2);
        for ((image, mut info), mount) in readers.into_iter().zip(&cameras) {
            let camera = View::calibration(&mut info, mount, within)?;
            views.push(View {
                image,
                info,
                camera,
                waiting: VecDeque::new(),
            });
        }
        let [l, r]: [View; 2] = views.try_into().map_err(|_| CameraError::Calibration {
            file: left.image.clone(),
            why: "two cameras are needed".into(),
        })?;
        let views = [l, r];
        Ok(Self {
            name: format!("stereo camera ({} / {})", left.image, right.image),
            cameras: [views[0].camera.clone(), views[1].camera.clone()],
            views: RefCell::new(views),
            settings,
            ahead: Lookahead::default(),
            unpaired: RefCell::new(0),
            counts: Arc::new(ReaderCounts::default()),
        })
    }

    /// The two cameras as calibrated from their topics (left, right).
    pub fn cameras(&self) -> (&PinholeCamera, &PinholeCamera) {
        (&self.cameras[0], &self.cameras[1])
    }

    /// A handle on the pairs' counts: [`ReaderCounts::taken`] pairs triangulated,
    /// [`ReaderCounts::ignored`] pairs without a tip; [`ReaderCounts::refused`] the samples
    /// both cameras' topics refused as malformed.
    pub fn counts_handle(&self) -> Arc<ReaderCounts> {
        Arc::clone(&self.counts)
    }

    /// Views dropped because the other camera's frame of their instant never came.
    pub fn unpaired(&self) -> usize {
        *self.unpaired.borrow()
    }

    /// The refused samples of the four topics, into the shared counts.
    fn count_refused(&self, views: &[View; 2]) {
        let refused: usize = views
            .iter()
            .map(|v| {
                v.image.counts().refused.load(Ordering::Relaxed)
                    + v.info.counts().refused.load(Ordering::Relaxed)
            })
            .sum();
        self.counts.refused.store(refused, Ordering::Relaxed);
    }

    /// The tip in a pair of views, or `None` when it is not found in both or the rays miss.
    fn locate(&self, l: &GreyImage, r: &GreyImage) -> Option<[f64; 3]> {
        let a: Vector2<f64> = detect_tip(l, &self.settings.detect).ok()?.tip;
        let b: Vector2<f64> = detect_tip(r, &self.settings.detect).ok()?.tip;
        let (left, right) = self.cameras();
        let tip = triangulate(left, &a, right, &b, self.settings.pixel_std).ok()?;
        let p = tip.position;
        Some([p.x, p.y, p.z])
    }

    /// The next pair that has arrived and shows the tip.
    fn take(&self) -> Result<Option<Stamped<SVector<f64, 3>>>, IoError> {
        let mut views = self.views.borrow_mut();
        let mut unpaired = self.unpaired.borrow_mut();
        for v in views.iter_mut() {
            v.take(&mut unpaired)?;
        }
        self.count_refused(&views);
        loop {
            let [l, r] = &mut *views;
            let (Some((tl, _)), Some((tr, _))) = (l.waiting.front(), r.waiting.front()) else {
                return Ok(None);
            };
            // the older front has no partner any more: the other camera has moved on
            if tl != tr {
                let older = if (tl.sec, tl.nanosec) < (tr.sec, tr.nanosec) {
                    &mut l.waiting
                } else {
                    &mut r.waiting
                };
                older.pop_front();
                *unpaired += 1;
                continue;
            }
            let (Some((stamp, li)), Some((_, ri))) = (l.waiting.pop_front(), r.waiting.pop_front())
            else {
                return Ok(None);
            };
            let (lf, rf) = (l.frame(&li)?, r.frame(&ri)?);
            match self.locate(&lf, &rf) {
                Some(p) => {
                    self.counts.taken.fetch_add(1, Ordering::Relaxed);
                    return Ok(Some(Stamped {
                        t: stamp.seconds() - self.settings.time_origin_s,
                        value: SVector::<f64, 3>::from(p),
                    }));
                }
                None => {
                    self.counts.ignored.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
}

impl Sensor<3> for Ros2Stereo {
    fn read(&mut self) -> Result<Stamped<SVector<f64, 3>>, IoError> {
        let (name, timeout) = (self.name.clone(), self.settings.timeout);
        steer_ros2::read_within(&name, timeout, || self.poll(f64::INFINITY))
    }

    fn name(&self) -> &str {
        &self.name
    }

    /// The stamp of the first pair that has arrived and shows the tip, if any (found by
    /// detecting it: the reading is kept for the next poll).
    fn next_stamp(&self) -> Option<f64> {
        self.ahead.peek(|| self.take(), |r| r.t)
    }

    fn poll(&mut self, _now: f64) -> Result<Option<Stamped<SVector<f64, 3>>>, IoError> {
        self.ahead.poll(|| self.take())
    }
}
