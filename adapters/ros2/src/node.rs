//! A ROS 2 node without a ROS installation: one DDS participant on the rig's domain, its
//! namespace, and the readers and writers of its topics.

use std::net::IpAddr;
use std::time::Duration;

use rustdds::{
    DomainParticipant, DomainParticipantBuilder, Publisher, QosPolicyBuilder, Subscriber, TopicKind,
};

use crate::RosMessage;
use crate::adapter::RosCdr;
use crate::endpoint::Endpoint;
use crate::error::Ros2Error;
use crate::names::dds_topic_name;
use crate::qos::TopicQos;
use crate::topic::{TopicReader, TopicWriter};

/// The highest domain id: DDS's port numbers (7400 + 250 · id + …) stay below 65536.
pub const MAX_DOMAIN_ID: u16 = 232;

/// How a [`Ros2Node`] joins the ROS 2 network.
///
/// # Example
/// ```
/// let s = steer_ros2::Ros2Settings::new(7, "/steer");
/// assert_eq!((s.domain_id, s.namespace.as_str()), (7, "/steer"));
/// assert!(s.interface.is_none());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Settings {
    /// The ROS domain id (`ROS_DOMAIN_ID`), 0 to [`MAX_DOMAIN_ID`].
    pub domain_id: u16,
    /// The namespace relative topic names resolve in (`/` or `/a/b`).
    pub namespace: String,
    /// The one network interface (by its address) to discover peers and send on; `None`: every
    /// interface that can multicast, loopback included.
    pub interface: Option<IpAddr>,
    /// How long a device waits at start for the other end of its topic.
    pub discovery_timeout: Duration,
}

impl Ros2Settings {
    /// Every interface, discovery within 5 s.
    pub fn new(domain_id: u16, namespace: &str) -> Self {
        Self {
            domain_id,
            namespace: namespace.into(),
            interface: None,
            discovery_timeout: Duration::from_secs(5),
        }
    }
}

/// One node on a ROS 2 network: a DDS participant with a publisher and a subscriber.
/// Readers and writers it makes check the message type of every peer on their topic.
///
/// # Example
/// ```no_run
/// // (opens DDS sockets: run it inside a private network, docs/design/private-network.md)
/// use steer_ros2::messages::std_msgs::Float64;
/// use steer_ros2::{Ros2Node, Ros2Settings, TopicQos};
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/steer"))?;
/// let speed = node.writer::<Float64>("/insertion/speed_command", TopicQos::commands())?;
/// speed.publish(Float64 { data: 0.001 })?;
/// # Ok::<(), steer_ros2::Ros2Error>(())
/// ```
pub struct Ros2Node {
    participant: DomainParticipant,
    publisher: Publisher,
    subscriber: Subscriber,
    settings: Ros2Settings,
}

impl std::fmt::Debug for Ros2Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Node")
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

impl Ros2Node {
    /// Joins the domain.
    ///
    /// # Errors
    /// [`Ros2Error::Settings`] for a domain id over [`MAX_DOMAIN_ID`] or a bad namespace;
    /// [`Ros2Error::Create`] when DDS cannot open its sockets.
    pub fn new(settings: &Ros2Settings) -> Result<Self, Ros2Error> {
        if settings.domain_id > MAX_DOMAIN_ID {
            return Err(Ros2Error::Settings {
                why: format!("domain id {} is over {MAX_DOMAIN_ID}", settings.domain_id),
            });
        }
        check_namespace(&settings.namespace)?;
        let create = |what: &str, why: String| Ros2Error::Create {
            domain_id: settings.domain_id,
            what: what.into(),
            why,
        };
        let mut builder = DomainParticipantBuilder::new(settings.domain_id);
        if let Some(ip) = settings.interface {
            builder = builder.with_only_networks([ip]);
        }
        let participant = builder
            .build()
            .map_err(|e| create("participant", e.to_string()))?;
        let qos = QosPolicyBuilder::new().build();
        let publisher = participant
            .create_publisher(&qos)
            .map_err(|e| create("publisher", e.to_string()))?;
        let subscriber = participant
            .create_subscriber(&qos)
            .map_err(|e| create("subscriber", e.to_string()))?;
        Ok(Self {
            participant,
            publisher,
            subscriber,
            settings: settings.clone(),
        })
    }

    /// The settings the node was made with.
    pub fn settings(&self) -> &Ros2Settings {
        &self.settings
    }

    /// A topic name resolved in the node's namespace: absolute names stay, `tip` in `/steer`
    /// is `/steer/tip`.
    ///
    /// # Errors
    /// [`Ros2Error::Name`] for a name ROS 2 refuses (private `~` names included).
    pub fn resolve(&self, name: &str) -> Result<String, Ros2Error> {
        resolve(&self.settings.namespace, name)
    }

    /// A writer on `name` (resolved in the namespace).
    ///
    /// # Errors
    /// A bad name, DDS's refusal, or [`Ros2Error::WrongType`] when a peer already uses the
    /// topic with another type.
    pub fn writer<M: RosMessage>(
        &self,
        name: &str,
        qos: TopicQos,
    ) -> Result<TopicWriter<M>, Ros2Error> {
        let (end, topic) = self.topic::<M>(name, qos)?;
        let writer = self
            .publisher
            .create_datawriter_no_key::<M, RosCdr<M>>(&topic, None)
            .map_err(|e| self.create_error(&format!("writer on {}", end.topic), e.to_string()))?;
        Ok(TopicWriter::new(writer, end, qos))
    }

    /// A reader of `name` (resolved in the namespace).
    ///
    /// # Errors
    /// As [`Ros2Node::writer`].
    pub fn reader<M: RosMessage>(
        &self,
        name: &str,
        qos: TopicQos,
    ) -> Result<TopicReader<M>, Ros2Error> {
        let (end, topic) = self.topic::<M>(name, qos)?;
        let reader = self
            .subscriber
            .create_datareader_no_key::<M, RosCdr<M>>(&topic, None)
            .map_err(|e| self.create_error(&format!("reader of {}", end.topic), e.to_string()))?;
        Ok(TopicReader::new(reader, end))
    }

    fn topic<M: RosMessage>(
        &self,
        name: &str,
        qos: TopicQos,
    ) -> Result<(Endpoint, rustdds::Topic), Ros2Error> {
        let topic_name = self.resolve(name)?;
        let end = Endpoint {
            participant: self.participant.clone(),
            dds_topic: dds_topic_name(&topic_name)?,
            topic: topic_name,
            domain_id: self.settings.domain_id,
        };
        end.check_peer_types(&M::dds_type_name())?;
        let topic = self
            .participant
            .create_topic(
                end.dds_topic.clone(),
                M::dds_type_name(),
                &qos.policies(),
                TopicKind::NoKey,
            )
            .map_err(|e| self.create_error(&format!("topic {}", end.topic), e.to_string()))?;
        Ok((end, topic))
    }

    fn create_error(&self, what: &str, why: String) -> Ros2Error {
        Ros2Error::Create {
            domain_id: self.settings.domain_id,
            what: what.into(),
            why,
        }
    }
}

/// `name` resolved in `namespace` as a [`Ros2Node`] of that namespace resolves it: absolute
/// names stay, relative ones are put under the namespace.
///
/// # Errors
/// [`Ros2Error::Name`] or [`Ros2Error::Settings`] for a name ROS 2 refuses.
///
/// # Example
/// ```
/// assert_eq!(steer_ros2::resolve_topic("/steer", "tip")?, "/steer/tip");
/// # Ok::<(), steer_ros2::Ros2Error>(())
/// ```
pub fn resolve_topic(namespace: &str, name: &str) -> Result<String, Ros2Error> {
    check_namespace(namespace)?;
    resolve(namespace, name)
}

/// `name` in `namespace`.
pub(crate) fn resolve(namespace: &str, name: &str) -> Result<String, Ros2Error> {
    let resolved = if name.starts_with('/') {
        name.to_string()
    } else if name.starts_with('~') {
        return Err(Ros2Error::Settings {
            why: format!(
                "topic `{name}`: private names (`~`) have no node to resolve in; use `/…` or a relative name"
            ),
        });
    } else if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    };
    dds_topic_name(&resolved)?;
    Ok(resolved)
}

fn check_namespace(namespace: &str) -> Result<(), Ros2Error> {
    if namespace == "/" {
        return Ok(());
    }
    dds_topic_name(namespace)
        .map(|_| ())
        .map_err(|e| Ros2Error::Settings {
            why: format!("namespace `{namespace}`: {}", e.why),
        })
}

#[cfg(test)]
mod tests {
    use super::resolve;

    #[test]
    fn names_resolve_in_the_namespace() {
        assert_eq!(resolve("/", "tip").as_deref(), Ok("/tip"));
        assert_eq!(resolve("/steer", "tip").as_deref(), Ok("/steer/tip"));
        assert_eq!(
            resolve("/steer", "/tracker/tip").as_deref(),
            Ok("/tracker/tip")
        );
        assert!(resolve("/steer", "~/tip").is_err());
        assert!(resolve("/steer", "a//b").is_err());
    }
}
