//! The `[ros2]` section of a rig file: the rig is on a ROS 2 network instead of an OpenIGTLink
//! link (docs/guides/ros2.md). Its topics, QoS and frames default to what the guide's table
//! lists; the `[tracker]` and `[field]` sections still give the rates, limits and timeouts.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use steer_ros2::{Reliability, Ros2Settings, TopicQos};

/// The topics of a ROS 2 rig (absolute, or relative to `namespace`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigRos2Topics {
    /// The tracked tip, `geometry_msgs/msg/PoseStamped` (m; for the needle the pose's z axis
    /// is the heading).
    pub tracker: String,
    /// The simulator's true tip, `geometry_msgs/msg/PoseStamped` (`rig-sim` only).
    pub true_tip: String,
    /// The field command, `geometry_msgs/msg/Vector3Stamped` (T).
    pub field_command: String,
    /// The needle's insertion speed command, `std_msgs/msg/Float64` (m/s).
    pub insertion_command: String,
    /// The catheter's free length command, `std_msgs/msg/Float64` (m).
    pub length_command: String,
    /// The estimated tip, `geometry_msgs/msg/PoseWithCovarianceStamped`.
    pub tip_estimate: String,
    /// The target, `geometry_msgs/msg/PointStamped`.
    pub target: String,
    /// The reference path, `nav_msgs/msg/Path`.
    pub path: String,
    /// The transforms, `tf2_msgs/msg/TFMessage`.
    pub tf: String,
    /// The left camera of `[cameras]`: its frames on `<left_camera>/image_raw`
    /// (`sensor_msgs/msg/Image`, mono8) and its calibration on `<left_camera>/camera_info`
    /// (`sensor_msgs/msg/CameraInfo`), as ROS camera drivers name them.
    pub left_camera: String,
    /// The right camera, as the left.
    pub right_camera: String,
}

impl Default for RigRos2Topics {
    fn default() -> Self {
        Self {
            tracker: "/tracker/tip".into(),
            true_tip: "/rig_sim/true_tip".into(),
            field_command: "/emns/field_command".into(),
            insertion_command: "/insertion/speed_command".into(),
            length_command: "/catheter/length_command".into(),
            tip_estimate: "/steer/tip_estimate".into(),
            target: "/steer/target".into(),
            path: "/steer/reference_path".into(),
            tf: "/tf".into(),
            left_camera: "/camera/left".into(),
            right_camera: "/camera/right".into(),
        }
    }
}

/// The QoS of a ROS 2 rig's topics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigRos2Qos {
    /// The tracker's stream (default best effort, ROS's `sensor_data`; in lock step it is
    /// reliable, so that an acknowledged reading has arrived).
    pub sensors: Reliability,
    /// Samples kept of the tracker's stream.
    pub sensor_depth: u16,
    /// Commands: reliable (a best-effort command or stop is never acknowledged, and refused).
    pub commands: Reliability,
    /// Samples kept of each command topic.
    pub command_depth: u16,
}

impl Default for RigRos2Qos {
    fn default() -> Self {
        Self {
            sensors: Reliability::BestEffort,
            sensor_depth: TopicQos::sensor_data().depth,
            commands: Reliability::Reliable,
            command_depth: TopicQos::commands().depth,
        }
    }
}

/// The frame ids a ROS 2 rig's messages carry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigRos2Frames {
    /// The world (the tracker's frame): the estimate, target and path are in it.
    pub world: String,
    /// The tip's frame on `/tf`.
    pub tip: String,
    /// The field command's frame.
    pub field: String,
}

impl Default for RigRos2Frames {
    fn default() -> Self {
        Self {
            world: "world".into(),
            tip: "steer_tip".into(),
            field: "emns".into(),
        }
    }
}

/// A rig on ROS 2: the `[ros2]` section.
///
/// ```toml
/// [ros2]
/// domain_id = 0            # ROS_DOMAIN_ID
/// namespace = "/"
/// interface = "127.0.0.1"  # optional: the one interface to use
/// [ros2.topics]
/// tracker = "/tracker/tip"
/// field_command = "/emns/field_command"
/// insertion_command = "/insertion/speed_command"
/// ```
///
/// # Example
/// ```
/// let r: steer_apps::rig::RigRos2 = toml::from_str("domain_id = 7")?;
/// assert_eq!((r.domain_id, r.topics.tracker.as_str()), (7, "/tracker/tip"));
/// # Ok::<(), toml::de::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigRos2 {
    /// The ROS domain id, 0–232.
    #[serde(default)]
    pub domain_id: u16,
    /// The namespace relative topic names resolve in.
    #[serde(default = "root_namespace")]
    pub namespace: String,
    /// The one interface (by its IP address) to discover peers and send on (default: every
    /// interface that can multicast).
    #[serde(default)]
    pub interface: Option<String>,
    /// How long a device waits at start for the other end of its topic, ms (1–600000).
    #[serde(default = "default_discovery_ms")]
    pub discovery_timeout_ms: u64,
    /// The topics.
    #[serde(default)]
    pub topics: RigRos2Topics,
    /// Their QoS.
    #[serde(default)]
    pub qos: RigRos2Qos,
    /// The frame ids.
    #[serde(default)]
    pub frames: RigRos2Frames,
}

fn root_namespace() -> String {
    "/".into()
}

fn default_discovery_ms() -> u64 {
    5000
}

impl RigRos2 {
    /// The node settings.
    ///
    /// # Errors
    /// A message when `interface` is not an IP address.
    pub fn settings(&self) -> Result<Ros2Settings, String> {
        let interface = match &self.interface {
            Some(ip) => Some(
                ip.parse()
                    .map_err(|_| format!("ros2.interface \"{ip}\" is not an IP address"))?,
            ),
            None => None,
        };
        Ok(Ros2Settings {
            interface,
            discovery_timeout: Duration::from_millis(self.discovery_timeout_ms),
            ..Ros2Settings::new(self.domain_id, &self.namespace)
        })
    }

    /// The tracker's QoS (reliable in lock step).
    pub fn sensor_qos(&self, lock_step: bool) -> TopicQos {
        TopicQos {
            reliability: if lock_step {
                Reliability::Reliable
            } else {
                self.qos.sensors
            },
            depth: if lock_step {
                self.qos.sensor_depth.max(LOCK_STEP_DEPTH)
            } else {
                self.qos.sensor_depth
            },
            deadline: None,
        }
    }

    /// The commands' QoS.
    pub fn command_qos(&self) -> TopicQos {
        TopicQos {
            reliability: self.qos.commands,
            depth: self.qos.command_depth,
            deadline: None,
        }
    }

    /// Checks the section: the domain, the names, the interface, the QoS.
    pub(crate) fn check(&self) -> Result<(), String> {
        let settings = self.settings()?;
        if settings.domain_id > steer_ros2::MAX_DOMAIN_ID {
            return Err(format!(
                "ros2.domain_id = {} must be at most {}",
                self.domain_id,
                steer_ros2::MAX_DOMAIN_ID
            ));
        }
        if !(1..=600_000).contains(&self.discovery_timeout_ms) {
            return Err(format!(
                "ros2.discovery_timeout_ms = {} must be 1–600000 ms",
                self.discovery_timeout_ms
            ));
        }
        if self.qos.commands != Reliability::Reliable {
            return Err("ros2.qos.commands must be \"reliable\": a best-effort command or stop is never acknowledged".into());
        }
        if self.qos.sensor_depth == 0 || self.qos.command_depth == 0 {
            return Err("ros2.qos depths must be at least 1".into());
        }
        let t = &self.topics;
        for (key, name) in [
            ("tracker", &t.tracker),
            ("true_tip", &t.true_tip),
            ("field_command", &t.field_command),
            ("insertion_command", &t.insertion_command),
            ("length_command", &t.length_command),
            ("tip_estimate", &t.tip_estimate),
            ("target", &t.target),
            ("path", &t.path),
            ("tf", &t.tf),
            ("left_camera", &t.left_camera),
            ("right_camera", &t.right_camera),
        ] {
            steer_ros2::resolve_topic(&self.namespace, name)
                .map_err(|e| format!("ros2.topics.{key}: {e}"))?;
        }
        if t.left_camera.trim_end_matches('/') == t.right_camera.trim_end_matches('/') {
            return Err(format!(
                "ros2.topics.left_camera and right_camera are both \"{}\": two cameras need two topics",
                t.left_camera
            ));
        }
        Ok(())
    }
}

/// Samples a lock-step tracker keeps: every reading of a release stays until it is taken.
const LOCK_STEP_DEPTH: u16 = 256;
