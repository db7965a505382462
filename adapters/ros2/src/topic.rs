//! A topic's writer and reader: typed samples, the peers matched on the topic, and, for
//! reliable writers, the wait until every subscriber has acknowledged what was sent.

use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use rustdds::no_key::{DataReader, DataWriter};
use rustdds::{DataWriterStatus, StatusEvented};

use crate::RosMessage;
use crate::adapter::RosCdr;
use crate::endpoint::Endpoint;
use crate::error::Ros2Error;
use crate::qos::{Reliability, TopicQos};

/// Publishes `M` on one topic.
///
/// # Example
/// ```no_run
/// # use steer_ros2::{Ros2Node, Ros2Settings, TopicQos};
/// use std::time::Duration;
/// use steer_ros2::messages::std_msgs::Float64;
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let speed = node.writer::<Float64>("/insertion/speed_command", TopicQos::commands())?;
/// speed.wait_for_subscriber(Duration::from_secs(5))?;
/// speed.publish(Float64 { data: 0.0 })?;
/// speed.wait_acknowledged("stop", Duration::from_millis(500))?;
/// # Ok::<(), steer_ros2::Ros2Error>(())
/// ```
pub struct TopicWriter<M: RosMessage> {
    writer: DataWriter<M, RosCdr<M>>,
    end: Endpoint,
    qos: TopicQos,
    /// Readers matched to the writer, by its own status events.
    matched: Cell<i32>,
    /// Whether a matched reader went away since the last publish.
    lost: Cell<bool>,
}

impl<M: RosMessage> std::fmt::Debug for TopicWriter<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TopicWriter")
            .field("topic", &self.end.topic)
            .field("type", &M::ros_type_name())
            .field("qos", &self.qos)
            .finish_non_exhaustive()
    }
}

impl<M: RosMessage> TopicWriter<M> {
    pub(crate) fn new(writer: DataWriter<M, RosCdr<M>>, end: Endpoint, qos: TopicQos) -> Self {
        Self {
            writer,
            end,
            qos,
            matched: Cell::new(0),
            lost: Cell::new(false),
        }
    }

    /// Takes the writer's status events: the readers matched to it, and whether one left.
    fn drain_status(&self) {
        while let Some(status) = self.writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count());
                if current.count_change() < 0 {
                    self.lost.set(true);
                }
            }
        }
    }

    /// The ROS topic.
    pub fn topic(&self) -> &str {
        &self.end.topic
    }

    /// The topic's quality of service.
    pub fn qos(&self) -> TopicQos {
        self.qos
    }

    /// Sends one sample.
    ///
    /// # Errors
    /// [`Ros2Error::Write`] for a message CDR cannot hold (its reason says so) or when DDS
    /// refuses it.
    pub fn publish(&self, message: M) -> Result<(), Ros2Error> {
        self.drain_status();
        self.lost.set(false);
        self.writer.write(message, None).map_err(|e| match e {
            rustdds::dds::result::WriteError::Serialization { reason, .. } => Ros2Error::Write {
                topic: self.end.topic.clone(),
                why: format!("encoding: {reason}"),
            },
            other => Ros2Error::Write {
                topic: self.end.topic.clone(),
                why: other.to_string(),
            },
        })
    }

    /// Subscribers discovered on the topic now.
    pub fn subscribers(&self) -> usize {
        self.end.readers(false)
    }

    /// Waits up to `within` for a subscriber; their number.
    ///
    /// # Errors
    /// [`Ros2Error::NoSubscriber`] when none came, [`Ros2Error::WrongType`] when a peer uses
    /// the topic with another type.
    pub fn wait_for_subscriber(&self, within: Duration) -> Result<usize, Ros2Error> {
        self.end
            .wait_for_peer(
                &M::dds_type_name(),
                within,
                // a subscriber is there once the writer itself has matched it, not only discovered
                || {
                    self.drain_status();
                    if self.matched.get() > 0 {
                        self.subscribers()
                    } else {
                        0
                    }
                },
            )?
            .ok_or(Ros2Error::NoSubscriber {
                topic: self.end.topic.clone(),
                domain_id: self.end.domain_id,
                waited_s: within.as_secs_f64(),
            })
    }

    /// Waits up to `within` until every reliable subscriber has acknowledged every sample
    /// sent; `what` names the samples in the error (`command`, `stop`).
    ///
    /// # Errors
    /// [`Ros2Error::NoSubscriber`] when no reliable subscriber is matched (nobody would
    /// acknowledge it),
    /// [`Ros2Error::NotAcknowledged`] when one did not acknowledge in time, and
    /// [`Ros2Error::Settings`] on a best-effort topic, where nothing is acknowledged.
    pub fn wait_acknowledged(&self, what: &'static str, within: Duration) -> Result<(), Ros2Error> {
        if self.qos.reliability != Reliability::Reliable {
            return Err(Ros2Error::Settings {
                why: format!(
                    "{} is best effort: its samples are never acknowledged",
                    self.end.topic
                ),
            });
        }
        self.drain_status();
        let subscribers = self.end.readers(true);
        if subscribers == 0 || self.matched.get() == 0 {
            return Err(Ros2Error::NoSubscriber {
                topic: self.end.topic.clone(),
                domain_id: self.end.domain_id,
                waited_s: 0.0,
            });
        }
        let not_acknowledged = || Ros2Error::NotAcknowledged {
            topic: self.end.topic.clone(),
            what,
            subscribers,
            within_s: within.as_secs_f64(),
        };
        match self.writer.wait_for_acknowledgments(within) {
            // RustDDS also says "acknowledged" once no reliable reader is left: a reader that
            // went away (in the writer's own events, or gone from discovery) did not acknowledge
            Ok(true) => {
                self.drain_status();
                if self.lost.get() || self.matched.get() == 0 || self.end.readers(true) == 0 {
                    Err(not_acknowledged())
                } else {
                    Ok(())
                }
            }
            Ok(false) => Err(not_acknowledged()),
            Err(e) => Err(Ros2Error::Write {
                topic: self.end.topic.clone(),
                why: e.to_string(),
            }),
        }
    }
}

/// What a [`TopicReader`] refused (each also appears as the reason of the next error a caller
/// asks for with [`TopicReader::last_refusal`]).
///
/// # Example
/// ```
/// let c = steer_ros2::ReaderCounts::default();
/// assert_eq!(c.refused.load(std::sync::atomic::Ordering::Relaxed), 0);
/// ```
#[derive(Debug, Default)]
pub struct ReaderCounts {
    /// Samples taken and decoded.
    pub taken: AtomicUsize,
    /// Samples refused: malformed, oversized, another encoding.
    pub refused: AtomicUsize,
    /// Samples decoded but passed over by the device that reads them (a pose in another
    /// frame).
    pub ignored: AtomicUsize,
}

/// One sample taken from a topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    /// The message.
    pub message: M,
    /// The writer's DDS source time stamp, s since the Unix epoch, when it sent one.
    pub source_time_s: Option<f64>,
}

/// Takes `M` from one topic without waiting: [`TopicReader::take`] returns what has arrived.
///
/// # Example
/// ```no_run
/// # use steer_ros2::{Ros2Node, Ros2Settings, TopicQos};
/// use steer_ros2::messages::geometry_msgs::PoseStamped;
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let mut tip = node.reader::<PoseStamped>("/tracker/tip", TopicQos::sensor_data())?;
/// while let Some(got) = tip.take()? {
///     println!("{}", got.message.pose.position.x);
/// }
/// # Ok::<(), steer_ros2::Ros2Error>(())
/// ```
pub struct TopicReader<M: RosMessage> {
    reader: DataReader<M, RosCdr<M>>,
    end: Endpoint,
    counts: Arc<ReaderCounts>,
    last_refusal: Option<String>,
}

impl<M: RosMessage> std::fmt::Debug for TopicReader<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TopicReader")
            .field("topic", &self.end.topic)
            .field("type", &M::ros_type_name())
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

/// Samples a reader refuses in a row before `take` stops and reports (a flood of bad samples
/// never holds the caller).
const REFUSALS_PER_TAKE: usize = 64;

impl<M: RosMessage> TopicReader<M> {
    pub(crate) fn new(reader: DataReader<M, RosCdr<M>>, end: Endpoint) -> Self {
        Self {
            reader,
            end,
            counts: Arc::new(ReaderCounts::default()),
            last_refusal: None,
        }
    }

    /// The ROS topic.
    pub fn topic(&self) -> &str {
        &self.end.topic
    }

    /// What the reader took and refused so far.
    pub fn counts(&self) -> &ReaderCounts {
        &self.counts
    }

    /// A handle on the counts, to read after the reader has been moved (into a runner).
    pub fn counts_handle(&self) -> Arc<ReaderCounts> {
        Arc::clone(&self.counts)
    }

    /// Why the last refused sample was refused.
    pub fn last_refusal(&self) -> Option<&str> {
        self.last_refusal.as_deref()
    }

    /// The next sample that has arrived, `None` when none has; malformed samples are counted
    /// in [`ReaderCounts::refused`] and skipped.
    ///
    /// # Errors
    /// [`Ros2Error::WrongType`] when a refused sample came because a peer publishes another
    /// type on the topic; [`Ros2Error::Read`] when DDS fails.
    pub fn take(&mut self) -> Result<Option<Received<M>>, Ros2Error> {
        for _ in 0..REFUSALS_PER_TAKE {
            match self.reader.take_next_sample() {
                Ok(Some(sample)) => {
                    self.counts.taken.fetch_add(1, Ordering::Relaxed);
                    // RTPS time: seconds in the high 32 bits, the fraction in the low
                    let source_time_s = sample
                        .sample_info()
                        .source_timestamp()
                        .map(|t| t.to_ticks() as f64 / 4_294_967_296.0);
                    return Ok(Some(Received {
                        message: sample.into_value(),
                        source_time_s,
                    }));
                }
                Ok(None) => return Ok(None),
                Err(rustdds::dds::result::ReadError::Deserialization { reason }) => {
                    self.counts.refused.fetch_add(1, Ordering::Relaxed);
                    self.last_refusal = Some(reason);
                    self.end.check_peer_types(&M::dds_type_name())?;
                }
                Err(e) => {
                    return Err(Ros2Error::Read {
                        topic: self.end.topic.clone(),
                        why: e.to_string(),
                    });
                }
            }
        }
        Ok(None)
    }

    /// Publishers matched now (discovered writers on the topic).
    pub fn publishers(&self) -> usize {
        self.end.writers()
    }

    /// Waits up to `within` for a publisher; their number.
    ///
    /// # Errors
    /// [`Ros2Error::NoPublisher`] when none came, [`Ros2Error::WrongType`] when a peer uses
    /// the topic with another type.
    pub fn wait_for_publisher(&self, within: Duration) -> Result<usize, Ros2Error> {
        self.end
            .wait_for_peer(&M::dds_type_name(), within, || self.publishers())?
            .ok_or(Ros2Error::NoPublisher {
                topic: self.end.topic.clone(),
                domain_id: self.end.domain_id,
                waited_s: within.as_secs_f64(),
            })
    }
}
