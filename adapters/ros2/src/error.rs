//! What can go wrong on a ROS 2 link, with the topic it happened on.

use crate::names::NameError;

/// A ROS 2 link's error: every variant names its topic (or domain), so a rig's log says which
/// device failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Ros2Error {
    /// The settings cannot make a node (domain id out of range, a bad namespace).
    #[error("ROS 2 settings: {why}")]
    Settings {
        /// What is wrong.
        why: String,
    },
    /// A topic name that ROS 2 does not accept.
    #[error(transparent)]
    Name(#[from] NameError),
    /// DDS refused to make the participant, a topic, a reader or a writer.
    #[error("ROS 2 on domain {domain_id}, {what}: {why}")]
    Create {
        /// The domain.
        domain_id: u16,
        /// What was being made (`participant`, `writer on /emns/field_command`, …).
        what: String,
        /// DDS's reason.
        why: String,
    },
    /// Another node uses the topic with another message type.
    #[error("topic {topic} carries `{found}` on the network, not `{expected}`")]
    WrongType {
        /// The ROS topic.
        topic: String,
        /// This end's DDS type name.
        expected: String,
        /// The other end's DDS type name.
        found: String,
    },
    /// A sample could not be written.
    #[error("publishing on {topic}: {why}")]
    Write {
        /// The ROS topic.
        topic: String,
        /// Why.
        why: String,
    },
    /// The reader failed (not a malformed sample: those are counted and skipped).
    #[error("reading {topic}: {why}")]
    Read {
        /// The ROS topic.
        topic: String,
        /// Why.
        why: String,
    },
    /// No node subscribed to a topic steer publishes on within the wait.
    #[error(
        "no subscriber on {topic} within {waited_s} s (is the device's driver running, on domain {domain_id}?)"
    )]
    NoSubscriber {
        /// The ROS topic.
        topic: String,
        /// The domain.
        domain_id: u16,
        /// How long it waited, s.
        waited_s: f64,
    },
    /// No node published on a topic steer reads within the wait.
    #[error(
        "no publisher on {topic} within {waited_s} s (is the device's driver running, on domain {domain_id}?)"
    )]
    NoPublisher {
        /// The ROS topic.
        topic: String,
        /// The domain.
        domain_id: u16,
        /// How long it waited, s.
        waited_s: f64,
    },
    /// A reliable sample was not acknowledged by every subscriber in time.
    #[error(
        "{what} on {topic} not acknowledged by its {subscribers} reliable subscriber(s) within {within_s} s"
    )]
    NotAcknowledged {
        /// The ROS topic.
        topic: String,
        /// What was sent (`command`, `stop`).
        what: &'static str,
        /// Reliable subscribers matched when it was sent.
        subscribers: usize,
        /// The wait, s.
        within_s: f64,
    },
}
