//! What RViz shows of a run: the estimated tip with its covariance, the target, the reference
//! path and the tip's frame on `/tf`, in metres, in the rig's world frame.

use crate::error::Ros2Error;
use crate::messages::builtin_interfaces::Time;
use crate::messages::geometry_msgs::{
    Point, PointStamped, Pose, PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped,
    Transform, TransformStamped, Vector3,
};
use crate::messages::nav_msgs::Path;
use crate::messages::std_msgs::Header;
use crate::messages::tf2_msgs::TFMessage;
use crate::node::Ros2Node;
use crate::qos::TopicQos;
use crate::topic::TopicWriter;
use crate::tracker::heading_quaternion;

/// The topics and frames of a [`Ros2Display`].
///
/// # Example
/// ```
/// let d = steer_ros2::DisplayTopics::default();
/// assert_eq!((d.tip.as_str(), d.world_frame.as_str()), ("/steer/tip_estimate", "world"));
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DisplayTopics {
    /// The estimated tip (`geometry_msgs/msg/PoseWithCovarianceStamped`).
    pub tip: String,
    /// The target (`geometry_msgs/msg/PointStamped`).
    pub target: String,
    /// The reference path (`nav_msgs/msg/Path`).
    pub path: String,
    /// The transforms topic (`tf2_msgs/msg/TFMessage`).
    pub tf: String,
    /// The frame everything is expressed in.
    pub world_frame: String,
    /// The tip's frame on `/tf`.
    pub tip_frame: String,
}

impl Default for DisplayTopics {
    fn default() -> Self {
        Self {
            tip: "/steer/tip_estimate".into(),
            target: "/steer/target".into(),
            path: "/steer/reference_path".into(),
            tf: "/tf".into(),
            world_frame: "world".into(),
            tip_frame: "steer_tip".into(),
        }
    }
}

/// Publishes what RViz shows: never waits for a subscriber or an acknowledgement, so a
/// missing viewer cannot slow the loop.
///
/// # Example
/// ```no_run
/// use steer_ros2::{DisplayTopics, Ros2Display, Ros2Node, Ros2Settings};
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let display = Ros2Display::open(&node, DisplayTopics::default())?;
/// display.tip(1.0, [0.01, 0.0, 0.05], [0.0, 0.0, 1.0], [[1e-8, 0.0, 0.0], [0.0, 1e-8, 0.0], [0.0, 0.0, 1e-8]])?;
/// # Ok::<(), steer_ros2::Ros2Error>(())
/// ```
pub struct Ros2Display {
    topics: DisplayTopics,
    tip: TopicWriter<PoseWithCovarianceStamped>,
    target: TopicWriter<PointStamped>,
    path: TopicWriter<Path>,
    tf: TopicWriter<TFMessage>,
}

impl std::fmt::Debug for Ros2Display {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Display")
            .field("topics", &self.topics)
            .finish_non_exhaustive()
    }
}

impl Ros2Display {
    /// Opens the four topics (reliable, the last 10, as RViz subscribes by default).
    ///
    /// # Errors
    /// The topics' errors.
    pub fn open(node: &Ros2Node, topics: DisplayTopics) -> Result<Self, Ros2Error> {
        let qos = TopicQos::display();
        Ok(Self {
            tip: node.writer(&topics.tip, qos)?,
            target: node.writer(&topics.target, qos)?,
            path: node.writer(&topics.path, qos)?,
            tf: node.writer(&topics.tf, qos)?,
            topics,
        })
    }

    fn header(&self, t: f64) -> Header {
        Header {
            stamp: Time::from_seconds(t).unwrap_or_default(),
            frame_id: self.topics.world_frame.clone(),
        }
    }

    /// The estimated tip at ROS time `t` (s): position `p` (m), heading `h` (the pose's z
    /// axis) and the position's covariance (m²; the orientation's is unknown, -1 on the
    /// diagonal as ROS marks it), and its frame on `/tf`.
    ///
    /// # Errors
    /// A publishing error.
    pub fn tip(
        &self,
        t: f64,
        p: [f64; 3],
        h: [f64; 3],
        position_covariance: [[f64; 3]; 3],
    ) -> Result<(), Ros2Error> {
        let orientation = heading_quaternion(h);
        let position = Point {
            x: p[0],
            y: p[1],
            z: p[2],
        };
        let mut covariance = [0.0; 36];
        for (i, row) in position_covariance.iter().enumerate() {
            for (j, c) in row.iter().enumerate() {
                covariance[6 * i + j] = *c;
            }
        }
        for i in 3..6 {
            covariance[6 * i + i] = -1.0;
        }
        self.tip.publish(PoseWithCovarianceStamped {
            header: self.header(t),
            pose: PoseWithCovariance {
                pose: Pose {
                    position,
                    orientation,
                },
                covariance,
            },
        })?;
        self.tf.publish(TFMessage {
            transforms: vec![TransformStamped {
                header: self.header(t),
                child_frame_id: self.topics.tip_frame.clone(),
                transform: Transform {
                    translation: Vector3 {
                        x: p[0],
                        y: p[1],
                        z: p[2],
                    },
                    rotation: orientation,
                },
            }],
        })
    }

    /// The target at ROS time `t` (s), m.
    ///
    /// # Errors
    /// A publishing error.
    pub fn target(&self, t: f64, p: [f64; 3]) -> Result<(), Ros2Error> {
        self.target.publish(PointStamped {
            header: self.header(t),
            point: Point {
                x: p[0],
                y: p[1],
                z: p[2],
            },
        })
    }

    /// The reference path at ROS time `t` (s): its points (m), each with the heading to the
    /// next.
    ///
    /// # Errors
    /// A publishing error.
    pub fn path(&self, t: f64, points: &[[f64; 3]]) -> Result<(), Ros2Error> {
        let poses = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let previous = i.checked_sub(1).and_then(|j| points.get(j));
                let h = match (previous, points.get(i + 1)) {
                    (_, Some(q)) => [q[0] - p[0], q[1] - p[1], q[2] - p[2]],
                    (Some(q), None) => [p[0] - q[0], p[1] - q[1], p[2] - q[2]],
                    (None, None) => [0.0, 0.0, 1.0],
                };
                PoseStamped {
                    header: self.header(t),
                    pose: Pose {
                        position: Point {
                            x: p[0],
                            y: p[1],
                            z: p[2],
                        },
                        orientation: heading_quaternion(h),
                    },
                }
            })
            .collect();
        self.path.publish(Path {
            header: self.header(t),
            poses,
        })
    }
}
