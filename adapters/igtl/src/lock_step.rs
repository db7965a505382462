//! Lock step over OpenIGTLink: the runner's simulated clock shared with a simulator behind the
//! link. The client asks the simulator to advance (`STRING "ADVANCE t"` on the commanding link,
//! a command with its identity); the simulator sends every frame up to `t`, then a mark
//! `STRING "t"` of device [`CLOCK_DEVICE`] on every link, then its STATUS. The client's sensors
//! note the marks, and the clock returns once every sensor has its mark: the readings up to `t`
//! are all queued, whatever the speed of either end (docs/rig-protocol.md, "Lock step").

use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use steer_framework::IoError;

use super::actuator::CommandLink;
use super::messages::Message;
use steer_runner::SharedClock;

/// The device name of a lock-step simulator's marks ("every frame up to this time was sent").
pub const CLOCK_DEVICE: &str = "Clock";

/// Where each lock-step sensor's link has got to: the last mark each has seen.
///
/// # Example
/// ```
/// let sync = steer_igtl::LockStepSync::new();
/// assert_eq!(sync.sensors(), 0);
/// ```
#[derive(Clone, Default)]
pub struct LockStepSync {
    marks: Arc<(Mutex<Vec<f64>>, Condvar)>,
}

impl std::fmt::Debug for LockStepSync {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LockStepSync({} sensors)", self.sensors())
    }
}

impl PartialEq for LockStepSync {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.marks, &other.marks)
    }
}

impl LockStepSync {
    /// No sensors yet: each sensor connected with it (`LinkSettings::lock_step`) registers.
    ///
    /// # Example
    /// See [`LockStepSync`].
    pub fn new() -> Self {
        Self::default()
    }

    /// Sensors registered.
    ///
    /// # Example
    /// See [`LockStepSync`].
    pub fn sensors(&self) -> usize {
        self.marks.0.lock().map_or(0, |m| m.len())
    }

    /// A new sensor, with no mark yet.
    pub(crate) fn register(&self) -> usize {
        match self.marks.0.lock() {
            Ok(mut m) => {
                m.push(f64::NEG_INFINITY);
                m.len() - 1
            }
            // a poisoned lock: the sensor is never marked and the clock times out, safely
            Err(_) => usize::MAX,
        }
    }

    /// Sensor `slot` has every frame up to `t`.
    pub(crate) fn mark(&self, slot: usize, t: f64) {
        if let Ok(mut m) = self.marks.0.lock()
            && let Some(at) = m.get_mut(slot)
        {
            *at = at.max(t);
            self.marks.1.notify_all();
        }
    }

    /// Waits until every sensor has a mark at or after `t`, or fails at `deadline`.
    fn wait(&self, t: f64, deadline: Instant) -> Result<(), String> {
        let (lock, changed) = &*self.marks;
        let mut marks = lock.lock().map_err(|_| "a sensor panicked".to_string())?;
        loop {
            if marks.iter().all(|m| *m >= t) {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let behind: Vec<String> = marks
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| **m < t)
                    .map(|(i, m)| format!("sensor {i} at {m} s"))
                    .collect();
                return Err(format!(
                    "no mark of t = {t} s from {} (the simulator sent none)",
                    behind.join(", ")
                ));
            }
            marks = changed
                .wait_timeout(marks, left)
                .map_err(|_| "a sensor panicked".to_string())?
                .0;
        }
    }
}

/// The runner's [`SharedClock`] for a lock-step simulator, driven over an actuator's
/// commanding link ([`super::IgtlActuator::lock_step_clock`]).
///
/// # Example
/// See [`super::IgtlActuator::lock_step_clock`].
#[derive(Debug)]
pub struct LockStepClock {
    link: Arc<Mutex<CommandLink>>,
    sync: LockStepSync,
}

impl LockStepClock {
    pub(crate) fn new(link: Arc<Mutex<CommandLink>>, sync: LockStepSync) -> Self {
        Self { link, sync }
    }
}

impl SharedClock for LockStepClock {
    fn release(&mut self, until: f64, inclusive: bool) -> Result<(), IoError> {
        let verb = if inclusive {
            "ADVANCE"
        } else {
            "ADVANCE_BEFORE"
        };
        let request = Message::String {
            encoding: 3,
            text: format!("{verb} {until}"),
        };
        let (device, timeout) = {
            let mut link = self.link.lock().map_err(|_| IoError::Link {
                device: "shared clock".into(),
                message: "the link's lock was poisoned by a panic".into(),
            })?;
            link.command(until, &request)?;
            link.identity()
        };
        self.sync
            .wait(
                until,
                Instant::now() + timeout.max(Duration::from_millis(1)),
            )
            .map_err(|message| IoError::Device { device, message })
    }
}
