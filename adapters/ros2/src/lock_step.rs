//! Lock step over ROS 2: the runner's simulated clock shared with a simulator on the ROS 2
//! network (docs/guides/ros2.md, "Lock step"). The runner asks the simulator to release its
//! readings up to a time, on `/steer/lock_step/release`; the simulator publishes every reading
//! up to it on reliable topics, waits until steer's readers have acknowledged them, and then
//! answers on `/steer/lock_step/released`. Commands are acknowledged before the runner asks
//! again, so the simulator has each one before it simulates past it. The run is then as
//! deterministic as one in process, whatever the speed of either end.
//!
//! Both topics carry `std_msgs/msg/Float64MultiArray` `[until_s, inclusive]` (`inclusive` is
//! 1 when the readings stamped `until_s` are released too, 0 when only those before it are).
//! A request not answered within half a second is sent again (a sample sent before the other
//! end had matched is not delivered), so a simulator answers a time it has already released
//! again, publishing nothing new. The clock opens with a handshake, a release up to
//! [`HANDSHAKE_S`]: a simulator answers requests only once it sees steer's readers of its
//! topics.

use std::time::{Duration, Instant};

use steer_framework::IoError;
use steer_runner::SharedClock;

use crate::error::Ros2Error;
use crate::messages::std_msgs::{Float64MultiArray, MultiArrayDimension, MultiArrayLayout};
use crate::node::Ros2Node;
use crate::qos::TopicQos;
use crate::topic::{TopicReader, TopicWriter};

/// The request topic of lock step.
pub const RELEASE_TOPIC: &str = "/steer/lock_step/release";
/// The answer topic of lock step.
pub const RELEASED_TOPIC: &str = "/steer/lock_step/released";

/// A lock-step request or answer as its message.
///
/// # Example
/// ```
/// let m = steer_ros2::release_message(0.5, true);
/// assert_eq!(m.data, [0.5, 1.0]);
/// assert_eq!(steer_ros2::parse_release(&m), Some((0.5, true)));
/// ```
pub fn release_message(until_s: f64, inclusive: bool) -> Float64MultiArray {
    Float64MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: "until_s,inclusive".into(),
                size: 2,
                stride: 2,
            }],
            data_offset: 0,
        },
        data: vec![until_s, if inclusive { 1.0 } else { 0.0 }],
    }
}

/// `(until_s, inclusive)` of a lock-step message; `None` when it is not one.
pub fn parse_release(message: &Float64MultiArray) -> Option<(f64, bool)> {
    let is = |v: f64, w: f64| v.total_cmp(&w) == std::cmp::Ordering::Equal;
    match message.data[..] {
        [t, flag] if t.is_finite() && (is(flag, 0.0) || is(flag, 1.0)) => Some((t, is(flag, 1.0))),
        _ => None,
    }
}

/// Whether a simulator's answer `(t, inclusive)` covers the request `(until, wanted)`.
fn covers(answer: (f64, bool), request: (f64, bool)) -> bool {
    match answer.0.total_cmp(&request.0) {
        std::cmp::Ordering::Greater => true,
        std::cmp::Ordering::Equal => answer.1 || !request.1,
        std::cmp::Ordering::Less => false,
    }
}

/// The runner's side of lock step over ROS 2, as its [`SharedClock`].
///
/// # Example
/// ```no_run
/// use std::time::Duration;
/// use steer_ros2::{Ros2LockStep, Ros2Node, Ros2Settings};
/// use steer_runner::SharedClock;
/// let node = Ros2Node::new(&Ros2Settings::new(0, "/"))?;
/// let mut clock = Ros2LockStep::open(&node, Duration::from_secs(2))?;
/// clock.release(0.1, true)?; // every reading up to 0.1 s has arrived
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct Ros2LockStep {
    request: TopicWriter<Float64MultiArray>,
    answer: TopicReader<Float64MultiArray>,
    timeout: Duration,
    released: Option<(f64, bool)>,
}

impl Ros2LockStep {
    /// Opens the two topics and waits (up to the node's discovery timeout) for the simulator.
    /// `timeout` bounds each release.
    ///
    /// # Errors
    /// The topics' errors ([`Ros2Error::NoSubscriber`] when no simulator listens, …).
    pub fn open(node: &Ros2Node, timeout: Duration) -> Result<Self, Ros2Error> {
        let qos = TopicQos::commands();
        let request = node.writer::<Float64MultiArray>(RELEASE_TOPIC, qos)?;
        let answer = node.reader::<Float64MultiArray>(RELEASED_TOPIC, qos)?;
        let within = node.settings().discovery_timeout;
        request.wait_for_subscriber(within)?;
        answer.wait_for_publisher(within)?;
        let mut clock = Self {
            request,
            answer,
            timeout,
            released: None,
        };
        // the handshake: a release of nothing, answered once the simulator sees steer's ends
        // (discovery is not symmetric: steer may see the simulator before it sees steer)
        clock
            .release(HANDSHAKE_S, false)
            .map_err(|e| Ros2Error::Read {
                topic: RELEASED_TOPIC.into(),
                why: format!("the simulator did not answer the lock-step handshake: {e}"),
            })?;
        Ok(clock)
    }
}

/// The time of the handshake's release: before any reading (stamps start at 0).
pub const HANDSHAKE_S: f64 = -1.0;

/// How long a release waits for its answer before it asks again (a request or an answer sent
/// before the other end had matched is not delivered).
const ASK_AGAIN: Duration = Duration::from_millis(500);

impl SharedClock for Ros2LockStep {
    fn release(&mut self, until: f64, inclusive: bool) -> Result<(), IoError> {
        let device = || RELEASE_TOPIC.to_string();
        let wanted = (until, inclusive);
        if self.released.is_some_and(|r| covers(r, wanted)) {
            return Ok(());
        }
        let link = |e: Ros2Error| IoError::Link {
            device: device(),
            message: e.to_string(),
        };
        let deadline = Instant::now() + self.timeout;
        loop {
            self.request
                .publish(release_message(until, inclusive))
                .map_err(link)?;
            let asked = Instant::now();
            self.request
                .wait_acknowledged("release", self.timeout)
                .map_err(link)?;
            loop {
                while let Some(got) = self.answer.take().map_err(link)? {
                    let Some(answer) = parse_release(&got.message) else {
                        return Err(IoError::Device {
                            device: RELEASED_TOPIC.into(),
                            message: format!("not a lock-step answer: {:?}", got.message.data),
                        });
                    };
                    self.released = Some(answer);
                }
                if self.released.is_some_and(|r| covers(r, wanted)) {
                    return Ok(());
                }
                if Instant::now() >= deadline {
                    return Err(IoError::Timeout {
                        device: RELEASED_TOPIC.into(),
                        waited_s: self.timeout.as_secs_f64(),
                    });
                }
                if asked.elapsed() >= ASK_AGAIN {
                    break;
                }
                std::thread::sleep(Duration::from_micros(100));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::covers;

    #[test]
    fn an_answer_covers_what_it_released() {
        assert!(covers((1.0, true), (1.0, true)));
        assert!(covers((1.0, true), (1.0, false)));
        assert!(covers((1.0, false), (1.0, false)));
        assert!(!covers((1.0, false), (1.0, true)));
        assert!(covers((1.5, false), (1.0, true)));
        assert!(!covers((0.5, true), (1.0, false)));
    }
}
