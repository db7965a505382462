//! What a topic's reader and writer share: the participant, the topic's ROS and DDS names, and
//! what discovery knows of the peers on it.

use std::time::{Duration, Instant};

use rustdds::DomainParticipant;

use crate::error::Ros2Error;

/// One end of a topic on a participant.
pub(crate) struct Endpoint {
    pub(crate) participant: DomainParticipant,
    /// The ROS topic (`/tracker/tip`).
    pub(crate) topic: String,
    /// Its DDS topic (`rt/tracker/tip`).
    pub(crate) dds_topic: String,
    pub(crate) domain_id: u16,
}

impl Endpoint {
    /// Refuses a topic that a discovered peer uses with another type than `expected` (RustDDS
    /// matches endpoints by topic name alone; Cyclone DDS and Fast DDS would silently not
    /// match).
    pub(crate) fn check_peer_types(&self, expected: &str) -> Result<(), Ros2Error> {
        let readers = self.participant.discovered_readers();
        let writers = self.participant.discovered_writers();
        let peers = readers
            .iter()
            .map(|r| {
                let d = &r.subscription_topic_data;
                (d.topic_name().clone(), d.type_name().clone())
            })
            .chain(writers.iter().map(|w| {
                let d = w.publication_topic_data.to_topic_data();
                (d.name, d.type_name)
            }));
        for (name, found) in peers {
            if name == self.dds_topic && found != expected {
                return Err(Ros2Error::WrongType {
                    topic: self.topic.clone(),
                    expected: expected.into(),
                    found,
                });
            }
        }
        Ok(())
    }

    /// Readers discovered on the topic, only the reliable ones when `reliable_only`.
    pub(crate) fn readers(&self, reliable_only: bool) -> usize {
        self.participant
            .discovered_readers()
            .iter()
            .filter(|r| *r.subscription_topic_data.topic_name() == self.dds_topic)
            .filter(|r| {
                !reliable_only
                    || matches!(
                        r.subscription_topic_data.qos().reliability(),
                        Some(rustdds::policy::Reliability::Reliable { .. })
                    )
            })
            .count()
    }

    /// Writers discovered on the topic.
    pub(crate) fn writers(&self) -> usize {
        self.participant
            .discovered_writers()
            .iter()
            .filter(|w| *w.publication_topic_data.topic_name() == self.dds_topic)
            .count()
    }

    /// Waits up to `within` for `count()` to be positive, checking the peers' types on each
    /// look; the count when it is.
    pub(crate) fn wait_for_peer(
        &self,
        expected: &str,
        within: Duration,
        count: impl Fn() -> usize,
    ) -> Result<Option<usize>, Ros2Error> {
        let deadline = Instant::now() + within;
        loop {
            self.check_peer_types(expected)?;
            let n = count();
            if n > 0 {
                return Ok(Some(n));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}
