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

/// How far a link has got: every frame before `t` was sent, and those at `t` too when
/// `inclusive`. A mark `before t` (for `ADVANCE_BEFORE t`) does not cover the frames at `t`, so
/// an `ADVANCE t` that follows it waits for its own mark.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Mark {
    t: f64,
    inclusive: bool,
}

impl Mark {
    const NONE: Self = Self {
        t: f64::NEG_INFINITY,
        inclusive: false,
    };

    /// Whether a link marked `self` has sent every frame `other` asks for.
    fn covers(self, other: Self) -> bool {
        match self.t.total_cmp(&other.t) {
            std::cmp::Ordering::Greater => true,
            std::cmp::Ordering::Equal => self.inclusive || !other.inclusive,
            std::cmp::Ordering::Less => false,
        }
    }
}

/// The mark a simulator sends after `ADVANCE t` (`"t"`) or `ADVANCE_BEFORE t` (`"before t"`).
///
/// # Example
/// ```
/// assert_eq!(steer_igtl::lock_step_mark(2.5, true), "2.5");
/// assert_eq!(steer_igtl::lock_step_mark(2.5, false), "before 2.5");
/// ```
pub fn lock_step_mark(t: f64, inclusive: bool) -> String {
    if inclusive {
        format!("{t}")
    } else {
        format!("before {t}")
    }
}

/// A mark's text as [`lock_step_mark`] writes it: `(t, inclusive)`.
pub(crate) fn parse_mark(text: &str) -> Option<(f64, bool)> {
    let text = text.trim();
    match text.strip_prefix("before ") {
        Some(t) => Some((t.trim().parse().ok()?, false)),
        None => Some((text.parse().ok()?, true)),
    }
}

/// Where each lock-step sensor's link has got to: the last mark each has seen.
///
/// # Example
/// ```
/// let sync = steer_igtl::LockStepSync::new();
/// assert_eq!(sync.sensors(), 0);
/// ```
#[derive(Clone, Default)]
pub struct LockStepSync {
    marks: Arc<(Mutex<Vec<Mark>>, Condvar)>,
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
    pub fn new() -> Self {
        Self::default()
    }

    /// Sensors registered.
    pub fn sensors(&self) -> usize {
        self.marks.0.lock().map_or(0, |m| m.len())
    }

    /// A new sensor, with no mark yet.
    pub(crate) fn register(&self) -> usize {
        match self.marks.0.lock() {
            Ok(mut m) => {
                m.push(Mark::NONE);
                m.len() - 1
            }
            // a poisoned lock: the sensor is never marked and the clock times out, safely
            Err(_) => usize::MAX,
        }
    }

    /// Sensor `slot` has every frame up to `t`.
    pub(crate) fn mark(&self, slot: usize, t: f64, inclusive: bool) {
        let mark = Mark { t, inclusive };
        if let Ok(mut m) = self.marks.0.lock()
            && let Some(at) = m.get_mut(slot)
        {
            if !at.covers(mark) {
                *at = mark;
            }
            self.marks.1.notify_all();
        }
    }

    /// Waits until every sensor has a mark at or after `t`, or fails at `deadline`.
    fn wait(&self, t: f64, inclusive: bool, deadline: Instant) -> Result<(), String> {
        let asked = Mark { t, inclusive };
        let (lock, changed) = &*self.marks;
        let mut marks = lock.lock().map_err(|_| "a sensor panicked".to_string())?;
        loop {
            if marks.iter().all(|m| m.covers(asked)) {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let behind: Vec<String> = marks
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| !m.covers(asked))
                    .map(|(i, m)| format!("sensor {i} at {} s", m.t))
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
/// The runner releases the simulator's time through it (needs a lock-step simulator, such as
/// `rig-sim` with `lock_step = true`, at the address):
/// ```no_run
/// use steer_igtl::{IgtlActuator, LinkSettings, LockStepSync};
/// use steer_runner::SharedClock;
/// let sync = LockStepSync::new();
/// let field = IgtlActuator::<4>::connect(LinkSettings::new("127.0.0.1:18944".parse()?, "Field"))?;
/// let mut clock = field.lock_step_clock(sync.clone());
/// clock.release(0.5, true)?; // the simulator has run to 0.5 s and every reading up to it is here
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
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
                inclusive,
                Instant::now() + timeout.max(Duration::from_millis(1)),
            )
            .map_err(|message| IoError::Device { device, message })
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::{LockStepSync, parse_mark};

    #[test]
    fn a_mark_before_t_does_not_answer_an_advance_to_t() {
        // the protocol: `ADVANCE_BEFORE t` sends the frames before t, `ADVANCE t` those at t too
        let sync = LockStepSync::new();
        let slot = sync.register();
        let soon = || Instant::now() + Duration::from_millis(20);
        sync.mark(slot, 10.0, false);
        assert!(sync.wait(10.0, false, soon()).is_ok());
        assert!(sync.wait(9.8, true, soon()).is_ok());
        assert!(
            sync.wait(10.0, true, soon()).is_err(),
            "the frames at 10 s may still be on the way"
        );
        sync.mark(slot, 10.0, true);
        assert!(sync.wait(10.0, true, soon()).is_ok());
        // a late, smaller mark does not move a link back
        sync.mark(slot, 10.0, false);
        assert!(sync.wait(10.0, true, soon()).is_ok());
        assert_eq!(parse_mark("before 2.5"), Some((2.5, false)));
        assert_eq!(parse_mark(" 2.5 "), Some((2.5, true)));
        assert_eq!(parse_mark("later"), None);
    }
}
