//! Quality of service of a topic, as a rig file states it: reliability, history depth and an
//! optional deadline, with the presets ROS 2 drivers expect (docs/guides/ros2.md, "QoS").

use std::time::Duration;

use rustdds::{QosPolicies, QosPolicyBuilder, policy};

/// Whether samples are resent until acknowledged.
///
/// # Example
/// ```
/// use steer_ros2::{Reliability, TopicQos};
/// assert_eq!(TopicQos::sensor_data().reliability, Reliability::BestEffort);
/// assert_eq!(TopicQos::commands().reliability, Reliability::Reliable);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Sent once; a late or lost sample is not resent (ROS's `sensor_data` profile).
    BestEffort,
    /// Resent until every reliable subscriber has acknowledged it (ROS's default profile).
    Reliable,
}

/// A topic's quality of service.
///
/// A best-effort subscriber matches any publisher; a reliable subscriber matches only a
/// reliable publisher (DDS's "requested ≤ offered" rule).
///
/// # Example
/// ```
/// use std::time::Duration;
/// use steer_ros2::TopicQos;
/// let qos = TopicQos::commands().with_deadline(Duration::from_millis(100));
/// assert_eq!(qos.depth, 10);
/// assert_eq!(qos.deadline, Some(Duration::from_millis(100)));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    /// Best effort or reliable.
    pub reliability: Reliability,
    /// Samples kept per topic (history "keep last").
    pub depth: u16,
    /// The longest gap a publisher promises between samples (`None`: no promise); a driver
    /// that requests a deadline learns when commands stop.
    pub deadline: Option<Duration>,
}

impl TopicQos {
    /// Tracker and camera streams: best effort, the last 5 samples (ROS's `sensor_data`).
    pub const fn sensor_data() -> Self {
        Self {
            reliability: Reliability::BestEffort,
            depth: 5,
            deadline: None,
        }
    }

    /// Commands to devices: reliable, the last 10 (ROS's default profile).
    pub const fn commands() -> Self {
        Self {
            reliability: Reliability::Reliable,
            depth: 10,
            deadline: None,
        }
    }

    /// What RViz shows (estimates, paths, frames): reliable, the last 10.
    pub const fn display() -> Self {
        Self::commands()
    }

    /// The same with a deadline.
    pub const fn with_deadline(self, deadline: Duration) -> Self {
        Self {
            deadline: Some(deadline),
            ..self
        }
    }

    /// The DDS policies: volatile durability, automatic liveliness, the rest as stated.
    pub(crate) fn policies(&self) -> QosPolicies {
        let reliability = match self.reliability {
            Reliability::BestEffort => policy::Reliability::BestEffort,
            // how long a write may block when the history is full: never (the writer
            // reports it instead), so a control step cannot stall on a slow subscriber
            Reliability::Reliable => policy::Reliability::Reliable {
                max_blocking_time: rustdds::Duration::ZERO,
            },
        };
        let builder = QosPolicyBuilder::new()
            .reliability(reliability)
            .durability(policy::Durability::Volatile)
            .history(policy::History::KeepLast {
                depth: i32::from(self.depth.max(1)),
            });
        match self.deadline {
            Some(d) => builder.deadline(policy::Deadline(rustdds::Duration::from_std(d))),
            None => builder,
        }
        .build()
    }
}
