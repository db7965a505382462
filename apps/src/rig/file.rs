//! The TOML rig file: where the devices are, their names, rates, limits, the eMNS calibration
//! and the cameras' calibration (docs/decisions/0014-openigtlink.md).

use std::path::{Path as FsPath, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use steer_cameras::PinholeCamera;
use steer_emns::Calibration;

use super::TRUE_TIP_DEVICE;
use crate::{InputError, StudyError};

/// The link section of a rig file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigLink {
    /// The rig's OpenIGTLink server (default `127.0.0.1:18944`).
    #[serde(default = "default_address")]
    pub address: String,
}

fn default_address() -> String {
    steer_igtl::DEFAULT_ADDRESS.into()
}

/// The tracker (camera node) section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigTracker {
    /// Device name of its TRANSFORM messages (position in mm; for the needle the tool axis is
    /// the heading). OpenIGTLink only (default `Tip`).
    #[serde(default = "default_tracker_device")]
    pub device: String,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// The tracker's clock at the run's start, s: its stamps are read as `stamp − time_origin_s`
    /// (0 when the tracker's clock starts with the run, as `rig-sim`'s does).
    #[serde(default)]
    pub time_origin_s: f64,
}

/// The field and insertion device section: it takes SENSOR `[insertion, Bx, By, Bz (T)]` and
/// answers STATUS. The insertion is the needle's speed `v` (m/s) or the catheter's free length
/// `L` (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigField {
    /// Device name of the commands. OpenIGTLink only (default `Field`).
    #[serde(default = "default_field_device")]
    pub device: String,
    /// Largest field per axis, T.
    pub max_field_t: f64,
    /// Largest insertion speed, m/s (a needle rig).
    #[serde(default)]
    pub max_speed_m_per_s: Option<f64>,
    /// Shortest and longest free length, m (a catheter rig; default 20–100 mm).
    #[serde(default, deserialize_with = "some_exactly")]
    pub length_limits_m: Option<[f64; 2]>,
    /// How long a command may wait for its STATUS, ms (one deadline for the whole reply;
    /// 1–60000).
    #[serde(default = "default_reply_ms")]
    pub reply_timeout_ms: u64,
    /// How long the device may hear nothing from its commanding client before it zeroes the
    /// field on its own, ms (`rig-sim`'s watchdog on the wall clock; 10–60000).
    #[serde(default = "default_watchdog_ms")]
    pub watchdog_ms: u64,
}

fn default_tracker_device() -> String {
    "Tip".into()
}

fn default_field_device() -> String {
    "Field".into()
}

fn default_reply_ms() -> u64 {
    200
}

fn default_watchdog_ms() -> u64 {
    1000
}

/// The fastest tracker a rig file may declare, Hz: a faster one would flood the link and the
/// estimator (a control period's readings are all filtered).
pub const MAX_TRACKER_RATE_HZ: f64 = 1000.0;
/// The strongest field a rig file may declare, T (the strongest eMNS reach about 0.1 T).
pub const MAX_FIELD_T: f64 = 1.0;
/// The fastest insertion a needle rig may declare, m/s.
pub const MAX_SPEED_M_PER_S: f64 = 0.1;
/// The longest free length a catheter rig may declare, m.
pub const MAX_LENGTH_M: f64 = 2.0;
/// The largest speed-up of a simulated rig: past it a millisecond of link latency is more than
/// a tenth of a second of the plant's time.
pub const MAX_SPEED_UP: f64 = 100.0;
/// The widest and tallest camera image a rig file may declare, px (its frames are rendered
/// and sent whole).
pub const MAX_CAMERA_PX: u32 = 4096;

/// The client's safety section: what readings it believes and how many late steps it takes
/// (docs/rig-protocol.md, "Readings that make sense").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSafety {
    /// The workspace's lower corner in the tracker's frame, m: a tip reading outside the box is
    /// refused (default: the eMNS calibration's box on a needle rig with `[emns]`, else none).
    #[serde(default, deserialize_with = "some_exactly")]
    pub workspace_min_m: Option<[f64; 3]>,
    /// The workspace's upper corner, m.
    #[serde(default, deserialize_with = "some_exactly")]
    pub workspace_max_m: Option<[f64; 3]>,
    /// The innovation gate: a tip reading whose squared distance to the prediction,
    /// `νᵀ (S + a² I)⁻¹ ν` (`S` the prediction's spread and the sensor's noise, `a` the
    /// tracker's accuracy), is over it is refused as implausible (default: the χ² quantile
    /// 1 − 10⁻⁶ of a position, 30.66: a false alarm once in 10⁶ readings).
    #[serde(default)]
    pub innovation_gate: Option<f64>,
    /// The tracker's accuracy, m (default 0.5 mm): what the gate allows beyond the filter's own
    /// noise model.
    #[serde(default = "default_tracker_accuracy")]
    pub tracker_accuracy_m: f64,
    /// Late control steps a run tolerates before it stops safely (default 10).
    #[serde(default = "default_max_late_steps")]
    pub max_late_steps: usize,
    /// Tracker readings passed to the estimator per control period at most; the rest of the
    /// period are dropped, so a flood cannot starve the loop (default: twice the tracker's
    /// frames per period, plus 2).
    #[serde(default)]
    pub max_readings_per_period: Option<usize>,
}

fn default_max_late_steps() -> usize {
    10
}

fn default_tracker_accuracy() -> f64 {
    5e-4
}

impl Default for RigSafety {
    fn default() -> Self {
        Self {
            workspace_min_m: None,
            workspace_max_m: None,
            innovation_gate: None,
            tracker_accuracy_m: default_tracker_accuracy(),
            max_late_steps: default_max_late_steps(),
            max_readings_per_period: None,
        }
    }
}

/// The χ² quantile 1 − 10⁻⁶ for 3 degrees of freedom (a position): the root of
/// `erfc(√(x/2)) + √(2x/π) e^(−x/2) = 10⁻⁶`.
pub const NIS_GATE_3: f64 = 30.665;

/// What the rig carries.
///
/// # Example
/// ```
/// assert_eq!(steer_apps::rig::RigPlant::default(), steer_apps::rig::RigPlant::Needle);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigPlant {
    /// The magnetic tip needle (commands `[v, B]`).
    #[default]
    Needle,
    /// The magnetic catheter (commands `[L, B]`).
    Catheter,
}

/// The simulator section (read by `rig-sim`; `speed_up` also paces the client).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSimulation {
    /// What the rig carries.
    #[serde(default)]
    pub plant: RigPlant,
    /// Simulated seconds per wall second (1 on hardware).
    #[serde(default = "default_speed_up")]
    pub speed_up: f64,
    /// Seed of the simulated tracker and camera noise.
    #[serde(default)]
    pub seed: u64,
    /// Run the simulator and the client on one simulated clock that the client advances over
    /// the link (docs/rig-protocol.md, "Lock step"): the run's figures are the same on any
    /// machine and load, and `speed_up` does not apply. Off for a real rig.
    #[serde(default)]
    pub lock_step: bool,
}

fn default_speed_up() -> f64 {
    1.0
}

/// The eMNS section: the field device realises each field command through the coils of this
/// calibration (MPEM YAML, a path relative to the rig file), allocated at the tracked tip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigEmns {
    /// The calibration file.
    pub calibration: PathBuf,
    /// Largest current per coil, A.
    #[serde(default = "default_current")]
    pub max_current_a: f64,
}

fn default_current() -> f64 {
    60.0
}

/// One camera of the stereo pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigCamera {
    /// Its intrinsic calibration: OpenCV `FileStorage` or ROS `camera_info` YAML (relative to
    /// the rig file).
    pub intrinsics: PathBuf,
    /// Device name of its IMAGE messages (OpenIGTLink; on ROS 2 the camera is
    /// `[ros2.topics] left_camera` or `right_camera`).
    #[serde(default)]
    pub device: String,
    /// World → camera rotation, rows (from the extrinsic calibration).
    #[serde(deserialize_with = "rows_exactly")]
    pub rotation: [[f64; 3]; 3],
    /// World → camera translation, m.
    #[serde(deserialize_with = "exactly")]
    pub translation_m: [f64; 3],
}

/// The stereo cameras section: two cameras whose 8-bit frames are the tip sensor instead of
/// the tracker: OpenIGTLink IMAGE messages served on their own address, or on a ROS 2 rig
/// `sensor_msgs/msg/Image` (mono8) with `sensor_msgs/msg/CameraInfo` on the topics of
/// `[ros2.topics]` (whose calibration must agree with the files here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigCameras {
    /// The camera node's OpenIGTLink server (not on a ROS 2 rig).
    #[serde(default)]
    pub address: String,
    /// The detector's pixel noise, px (for the triangulated covariance).
    #[serde(default = "default_pixel_std")]
    pub pixel_std_px: f64,
    /// The left camera.
    pub left: RigCamera,
    /// The right camera.
    pub right: RigCamera,
}

fn default_pixel_std() -> f64 {
    0.1
}

/// A rig file: where the devices are, their names, rates and limits, and optionally the eMNS
/// and the cameras.
///
/// ```toml
/// [link]
/// address = "127.0.0.1:18944"
/// [tracker]
/// device = "Tip"
/// rate_hz = 30.0
/// [field]
/// device = "Field"
/// max_field_t = 0.043
/// max_speed_m_per_s = 0.0056
/// [emns]                       # optional
/// calibration = "../emns/clinical_cube8.yaml"
/// [simulation]
/// plant = "needle"             # or "catheter"
/// speed_up = 1.0
/// ```
///
/// # Example
/// ```
/// let rig = steer_apps::rig::RigFile::parse(
///     "[tracker]\ndevice = \"Tip\"\nrate_hz = 30.0\n[field]\ndevice = \"Field\"\nmax_field_t = 0.043\nmax_speed_m_per_s = 0.0056\n",
///     "rig.toml",
/// )?;
/// assert_eq!(rig.link.address, "127.0.0.1:18944");
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    /// The OpenIGTLink link (unused, and refused if written, with `[ros2]`).
    #[serde(default = "default_link")]
    pub link: RigLink,
    /// The rig on a ROS 2 network instead of OpenIGTLink.
    #[serde(default)]
    pub ros2: Option<super::RigRos2>,
    /// The tracker.
    pub tracker: RigTracker,
    /// The field and insertion device.
    pub field: RigField,
    /// The eMNS behind the field device, if any.
    #[serde(default)]
    pub emns: Option<RigEmns>,
    /// The stereo cameras, if any.
    #[serde(default)]
    pub cameras: Option<RigCameras>,
    /// The client's safety rules.
    #[serde(default)]
    pub safety: RigSafety,
    /// The simulator.
    #[serde(default = "default_simulation")]
    pub simulation: RigSimulation,
    /// The folder relative paths are read from (the rig file's).
    #[serde(skip)]
    pub folder: PathBuf,
}

fn default_link() -> RigLink {
    RigLink {
        address: default_address(),
    }
}

fn default_simulation() -> RigSimulation {
    RigSimulation {
        plant: RigPlant::Needle,
        speed_up: 1.0,
        seed: 0,
        lock_step: false,
    }
}

/// The deadline of every exchange with a lock-step simulator, wall time: long enough for the
/// busiest machine, short enough that a simulator that has gone is noticed.
const LOCK_STEP_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

/// `N` numbers, no more and no fewer (serde's arrays would drop the extra ones silently).
fn exactly<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let values = Vec::<f64>::deserialize(d)?;
    let n = values.len();
    values
        .try_into()
        .map_err(|_| serde::de::Error::custom(format!("expected {N} numbers, got {n}")))
}

/// [`exactly`], present.
fn some_exactly<'de, D: serde::Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<[f64; N]>, D::Error> {
    exactly(d).map(Some)
}

/// Three rows of three numbers, no more and no fewer.
fn rows_exactly<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[[f64; 3]; 3], D::Error> {
    let rows = Vec::<Vec<f64>>::deserialize(d)?;
    let n = rows.len();
    let rows: Vec<[f64; 3]> = rows
        .into_iter()
        .map(|r| {
            let m = r.len();
            r.try_into()
                .map_err(|_| serde::de::Error::custom(format!("a row of {m} numbers, expected 3")))
        })
        .collect::<Result<_, _>>()?;
    rows.try_into()
        .map_err(|_| serde::de::Error::custom(format!("expected 3 rows, got {n}")))
}

/// The catheter's free length limits when the rig file names none, m.
pub const DEFAULT_LENGTH_LIMITS_M: [f64; 2] = [0.02, 0.1];

impl RigFile {
    /// Where the rig is, for messages: the OpenIGTLink address, or the ROS 2 domain and
    /// namespace.
    ///
    /// # Example
    /// ```
    /// let rig = steer_apps::rig::RigFile::parse(
    ///     "[ros2]\ndomain_id = 3\n[tracker]\nrate_hz = 30.0\n[field]\nmax_field_t = 0.043\nmax_speed_m_per_s = 0.0056\n",
    ///     "rig.toml",
    /// )?;
    /// assert_eq!(rig.link_description(), "ROS 2 domain 3, namespace /");
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn link_description(&self) -> String {
        match &self.ros2 {
            Some(r) => format!("ROS 2 domain {}, namespace {}", r.domain_id, r.namespace),
            None => self.link.address.clone(),
        }
    }

    /// The tracker and the commanded device, for messages: their OpenIGTLink device names or
    /// their ROS 2 topics.
    pub fn devices_description(&self) -> String {
        match &self.ros2 {
            Some(r) => {
                let insertion = match self.simulation.plant {
                    RigPlant::Needle => &r.topics.insertion_command,
                    RigPlant::Catheter => &r.topics.length_command,
                };
                format!(
                    "tracker {} at {} Hz, field {}, insertion {}",
                    r.topics.tracker, self.tracker.rate_hz, r.topics.field_command, insertion
                )
            }
            None => format!(
                "tracker \"{}\" at {} Hz, field \"{}\"",
                self.tracker.device, self.tracker.rate_hz, self.field.device
            ),
        }
    }

    /// Reads and checks a rig file; its relative paths are read from its folder.
    ///
    /// # Errors
    /// [`StudyError::Config`] naming the file and, for a syntax error, its line.
    ///
    /// # Example
    /// ```
    /// let rig = steer_apps::rig::RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rigs/catheter.toml").as_ref())?;
    /// assert!(rig.emns_calibration()?.is_some());
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn load(path: &FsPath) -> Result<Self, StudyError> {
        let text =
            steer_framework::files::read_capped(path, steer_framework::files::CONFIG_FILE_LIMIT)
                .map_err(|e| InputError::file(&path.display().to_string(), e.to_string()))?;
        let folder = path.parent().map(FsPath::to_path_buf).unwrap_or_default();
        Self::parse_in(&text, &path.display().to_string(), folder)
    }

    /// Parses and checks a rig file's text (`name` in errors); relative paths are read from the
    /// working directory.
    ///
    /// # Errors
    /// [`StudyError::Config`].
    pub fn parse(text: &str, name: &str) -> Result<Self, StudyError> {
        Self::parse_in(text, name, PathBuf::new())
    }

    fn parse_in(text: &str, name: &str, folder: PathBuf) -> Result<Self, StudyError> {
        let mut rig: Self = toml::from_str(text).map_err(|e: toml::de::Error| {
            // one line: the file, where, and what (toml's own text adds the line quoted)
            let at = e.span().map_or_else(String::new, |span| {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                format!("line {line}, column {column}: ")
            });
            StudyError::Config(format!(
                "{name}: {at}{}",
                e.message().trim().replace('\n', " ")
            ))
        })?;
        rig.folder = folder;
        rig.check()
            .map_err(|why| StudyError::Config(format!("{name}: {why}")))?;
        if rig.ros2.is_some() {
            // one link: a file that also names an OpenIGTLink address is ambiguous
            let table: toml::Table = toml::from_str(text)
                .map_err(|e| StudyError::Config(format!("{name}: {}", e.message())))?;
            if table.contains_key("link") {
                return Err(StudyError::Config(format!(
                    "{name}: [ros2] and [link] name two links; a rig has one (remove [link] for ROS 2)"
                )));
            }
        }
        Ok(rig)
    }

    fn check(&self) -> Result<(), String> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if self.link.address.parse::<std::net::SocketAddr>().is_err() {
            return Err(format!(
                "link.address \"{}\" is not IP:port",
                self.link.address
            ));
        }
        if !(positive(self.tracker.rate_hz) && self.tracker.rate_hz <= MAX_TRACKER_RATE_HZ) {
            return Err(format!(
                "tracker.rate_hz = {} must be > 0 and at most {MAX_TRACKER_RATE_HZ} Hz",
                self.tracker.rate_hz
            ));
        }
        if !(1..=60_000).contains(&self.field.reply_timeout_ms) {
            return Err(format!(
                "field.reply_timeout_ms = {} must be 1–60000 ms",
                self.field.reply_timeout_ms
            ));
        }
        if !(10..=60_000).contains(&self.field.watchdog_ms) {
            return Err(format!(
                "field.watchdog_ms = {} must be 10–60000 ms",
                self.field.watchdog_ms
            ));
        }
        if !self.tracker.time_origin_s.is_finite() {
            return Err("tracker.time_origin_s must be finite".into());
        }
        if !(positive(self.field.max_field_t) && self.field.max_field_t <= MAX_FIELD_T) {
            return Err(format!(
                "field.max_field_t = {} T must be > 0 and at most {MAX_FIELD_T} T",
                self.field.max_field_t
            ));
        }
        match (
            self.simulation.plant,
            self.field.max_speed_m_per_s,
            self.field.length_limits_m,
        ) {
            (RigPlant::Needle, Some(v), None) if positive(v) && v <= MAX_SPEED_M_PER_S => {}
            (RigPlant::Needle, _, _) => {
                return Err(format!(
                    "a needle rig needs field.max_speed_m_per_s in (0, {MAX_SPEED_M_PER_S}] m/s and no field.length_limits_m"
                ));
            }
            (RigPlant::Catheter, None, limits) => {
                let [lo, hi] = limits.unwrap_or(DEFAULT_LENGTH_LIMITS_M);
                if !(positive(lo) && hi.is_finite() && hi > lo && hi <= MAX_LENGTH_M) {
                    return Err(format!(
                        "field.length_limits_m = [{lo}, {hi}] must satisfy 0 < min < max ≤ {MAX_LENGTH_M} m"
                    ));
                }
            }
            (RigPlant::Catheter, Some(_), _) => {
                return Err(
                    "a catheter rig takes field.length_limits_m, not field.max_speed_m_per_s"
                        .into(),
                );
            }
        }
        if !(positive(self.simulation.speed_up) && self.simulation.speed_up <= MAX_SPEED_UP) {
            return Err(format!(
                "simulation.speed_up = {} must be > 0 and at most {MAX_SPEED_UP}",
                self.simulation.speed_up
            ));
        }
        if let Some(e) = &self.emns
            && !positive(e.max_current_a)
        {
            return Err(format!(
                "emns.max_current_a = {} A must be > 0",
                e.max_current_a
            ));
        }
        let s = &self.safety;
        match (s.workspace_min_m, s.workspace_max_m) {
            (None, None) => {}
            (Some(lo), Some(hi)) => {
                if (0..3).any(|i| !(lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i])) {
                    return Err(format!(
                        "safety.workspace_min_m {lo:?} and workspace_max_m {hi:?} must be finite with min < max"
                    ));
                }
            }
            _ => return Err("safety.workspace_min_m and workspace_max_m go together".into()),
        }
        if let Some(g) = s.innovation_gate
            && !positive(g)
        {
            return Err(format!("safety.innovation_gate = {g} must be > 0"));
        }
        if !(s.tracker_accuracy_m.is_finite() && s.tracker_accuracy_m >= 0.0) {
            return Err(format!(
                "safety.tracker_accuracy_m = {} m must be finite and ≥ 0",
                s.tracker_accuracy_m
            ));
        }
        if s.max_readings_per_period == Some(0) {
            return Err("safety.max_readings_per_period = 0 would take no reading".into());
        }
        if let Some(r) = &self.ros2 {
            r.check()?;
        }
        let mut devices = vec![
            ("tracker", &self.tracker.device),
            ("field", &self.field.device),
        ];
        if let Some(c) = &self.cameras {
            if self.ros2.is_some() {
                if !c.address.is_empty() || !c.left.device.is_empty() || !c.right.device.is_empty()
                {
                    return Err("cameras.address and cameras.*.device name an OpenIGTLink camera node: on a ROS 2 rig the cameras are [ros2.topics] left_camera and right_camera".into());
                }
            } else if c.address.parse::<std::net::SocketAddr>().is_err() {
                return Err(format!("cameras.address \"{}\" is not IP:port", c.address));
            }
            if !positive(c.pixel_std_px) {
                return Err(format!(
                    "cameras.pixel_std_px = {} must be > 0",
                    c.pixel_std_px
                ));
            }
            for (side, cam) in [("left", &c.left), ("right", &c.right)] {
                let r = Matrix3::from_fn(|i, j| cam.rotation[i][j]);
                let orthonormal = (r.transpose() * r - Matrix3::identity()).norm() < 1e-6
                    && (r.determinant() - 1.0).abs() < 1e-6;
                if !orthonormal || cam.translation_m.iter().any(|v| !v.is_finite()) {
                    return Err(format!(
                        "cameras.{side}: the rotation must be orthonormal with determinant 1 and the translation finite"
                    ));
                }
            }
            if self.ros2.is_none() {
                devices.push(("cameras.left", &c.left.device));
                devices.push(("cameras.right", &c.right.device));
            }
        }
        for (k, (what, device)) in devices.iter().enumerate() {
            let reserved = [TRUE_TIP_DEVICE, steer_igtl::CLOCK_DEVICE];
            if device.is_empty()
                || device.len() > 20
                || device.contains('\0')
                || reserved.contains(&device.as_str())
            {
                return Err(format!(
                    "{what}.device \"{}\" must be 1–20 bytes without NUL and not \"{TRUE_TIP_DEVICE}\" or \"{}\"",
                    device.escape_debug(),
                    steer_igtl::CLOCK_DEVICE
                ));
            }
            if let Some((other, _)) = devices[..k].iter().find(|(_, d)| d == device) {
                return Err(format!(
                    "{what}.device \"{device}\" is also {other}'s: every device needs its own name"
                ));
            }
        }
        Ok(())
    }

    /// Refuses a rig of another plant than `plant`, naming the command that drives it.
    pub(crate) fn require(&self, plant: RigPlant) -> Result<(), StudyError> {
        if self.simulation.plant == plant {
            return Ok(());
        }
        let other = match self.simulation.plant {
            RigPlant::Needle => "a needle rig (`needle track --rig`)",
            RigPlant::Catheter => "a catheter rig (`catheter track --rig`)",
        };
        Err(StudyError::Config(format!(
            "rig: the rig file describes {other}"
        )))
    }

    /// A sensor's link to `device` at `address` ([`RigFile::link_to`]) that notes a lock-step
    /// rig's marks in `sync` (when the rig runs in lock step).
    pub(crate) fn sensor_link(
        &self,
        address: std::net::SocketAddr,
        device: &str,
        tracker_clock: bool,
        sync: &steer_igtl::LockStepSync,
    ) -> steer_igtl::LinkSettings {
        let mut s = self.link_to(address, device, tracker_clock);
        if self.simulation.lock_step {
            s.lock_step = Some(sync.clone());
        }
        s
    }

    /// How a client reaches `device` at `address`: the rig's reply timeout, and the tracker's
    /// time origin for a device on the tracker's clock.
    pub(crate) fn link_to(
        &self,
        address: std::net::SocketAddr,
        device: &str,
        tracker_clock: bool,
    ) -> steer_igtl::LinkSettings {
        let mut s = steer_igtl::LinkSettings::new(address, device);
        s.timeout = std::time::Duration::from_millis(self.field.reply_timeout_ms);
        if self.simulation.lock_step {
            // in lock step the time is simulated: a deadline only catches a peer that is gone,
            // and must hold on the busiest machine
            s.timeout = LOCK_STEP_TIMEOUT;
            s.stop_within = LOCK_STEP_TIMEOUT;
        }
        if tracker_clock {
            s.time_origin_s = self.tracker.time_origin_s;
        }
        s
    }

    /// The runner's settings for a loop on this rig: the wall clock at the rig's speed-up, late
    /// steps held, a second of wall time without a reading ends the run, and a reading more
    /// than 0.2 s of wall time behind the clock is not the device's present.
    pub(crate) fn run_settings(
        &self,
        control_period: f64,
        duration: f64,
    ) -> steer_runner::RunSettings {
        let frames_per_period = (self.tracker.rate_hz * control_period).ceil() as usize;
        let cap = self
            .safety
            .max_readings_per_period
            .unwrap_or(2 * frames_per_period + 2);
        if self.simulation.lock_step {
            // simulated time shared with the rig: the runner's default rules, in its seconds
            let mut run = steer_runner::RunSettings::simulated(control_period, duration);
            run.safety.max_readings_per_period = Some(cap);
            return run;
        }
        let speed_up = self.simulation.speed_up;
        let mut run = steer_runner::RunSettings::wall_clock(control_period, duration);
        run.pacing = steer_runner::Pacing::WallClock {
            late_policy: steer_runner::LatePolicy::Hold,
            late_tolerance_s: control_period / 2.0,
            poll_interval_s: 5e-4,
            speed_up,
        };
        run.safety.sensor_timeout_s = speed_up.max(1.0);
        run.safety.max_lag_s = (0.2 * speed_up).max(1.0);
        run.safety.max_late_steps = Some(self.safety.max_late_steps);
        run.safety.max_readings_per_period = Some(cap);
        run
    }

    pub(crate) fn address(&self) -> Result<std::net::SocketAddr, StudyError> {
        self.link
            .address
            .parse()
            .map_err(|e| StudyError::failed("link.address", e))
    }

    /// The workspace a tip reading must lie in (`[p]` or `[p; h]`, `dimension` values), if the
    /// rig has one: the `[safety]` box, or on a needle rig the eMNS calibration's.
    ///
    /// # Errors
    /// [`StudyError::Config`] for an unreadable calibration.
    pub(crate) fn workspace(
        &self,
        dimension: usize,
    ) -> Result<Option<steer_runner::Bounds>, StudyError> {
        let corners = match (self.safety.workspace_min_m, self.safety.workspace_max_m) {
            (Some(lo), Some(hi)) => Some((lo, hi)),
            _ if self.simulation.plant == RigPlant::Needle => self
                .emns_calibration()?
                .and_then(|c| c.workspace)
                .map(|w| ([w[0][0], w[1][0], w[2][0]], [w[0][1], w[1][1], w[2][1]])),
            _ => None,
        };
        let Some((lo, hi)) = corners else {
            return Ok(None);
        };
        let mut lo = lo.to_vec();
        let mut hi = hi.to_vec();
        lo.resize(dimension, f64::NEG_INFINITY);
        hi.resize(dimension, f64::INFINITY);
        steer_runner::Bounds::new(&lo, &hi)
            .map(Some)
            .map_err(|e| StudyError::failed("safety", e))
    }

    /// The plausibility gate on tip readings: the `[safety]` threshold (default the χ²
    /// quantile 1 − 10⁻⁶ of a position) and the tracker's accuracy.
    pub(crate) fn tip_gate(&self) -> crate::gate::TipGate {
        crate::gate::TipGate {
            threshold: self.safety.innovation_gate.unwrap_or(NIS_GATE_3),
            accuracy_m: self.safety.tracker_accuracy_m,
        }
    }

    /// The catheter's free length limits, m.
    ///
    /// # Example
    /// ```
    /// let rig = steer_apps::rig::RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rigs/catheter.toml").as_ref())?;
    /// assert_eq!(rig.length_limits_m(), [0.02, 0.1]);
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn length_limits_m(&self) -> [f64; 2] {
        self.field
            .length_limits_m
            .unwrap_or(DEFAULT_LENGTH_LIMITS_M)
    }

    /// The eMNS calibration the rig file names, read from its folder.
    ///
    /// # Errors
    /// [`StudyError::Config`] naming the calibration file.
    pub fn emns_calibration(&self) -> Result<Option<Calibration>, StudyError> {
        self.emns
            .as_ref()
            .map(|e| {
                let path = self.folder.join(&e.calibration);
                Calibration::load(&path).map_err(|err| StudyError::failed("emns.calibration", err))
            })
            .transpose()
    }

    /// The two cameras the rig file names (intrinsics read from its folder, the poses from the
    /// file).
    ///
    /// # Errors
    /// [`StudyError::Config`] naming the calibration file.
    ///
    /// # Example
    /// ```
    /// let rig = steer_apps::rig::RigFile::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rigs/catheter_cameras.toml").as_ref())?;
    /// let (left, right) = rig.camera_models()?.unwrap();
    /// assert_eq!((left.width, right.height), (320, 240));
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn camera_models(&self) -> Result<Option<(PinholeCamera, PinholeCamera)>, StudyError> {
        let Some(c) = &self.cameras else {
            return Ok(None);
        };
        let model = |cam: &RigCamera| {
            PinholeCamera::load(
                &self.folder.join(&cam.intrinsics),
                Matrix3::from_fn(|i, j| cam.rotation[i][j]),
                Vector3::from(cam.translation_m),
            )
            .map_err(|e| StudyError::failed("cameras", e))
        };
        let (left, right) = (model(&c.left)?, model(&c.right)?);
        for (side, cam) in [("left", &left), ("right", &right)] {
            if cam.width > MAX_CAMERA_PX || cam.height > MAX_CAMERA_PX {
                return Err(StudyError::Config(format!(
                    "cameras.{side}: {} × {} px is over the {MAX_CAMERA_PX} × {MAX_CAMERA_PX} px a rig's camera may have",
                    cam.width, cam.height
                )));
            }
        }
        Ok(Some((left, right)))
    }
}
