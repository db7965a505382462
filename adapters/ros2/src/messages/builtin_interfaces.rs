//! `builtin_interfaces`: time stamps.

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the clock's epoch.
///
/// # Example
/// ```
/// use steer_ros2::messages::builtin_interfaces::Time;
/// let t = Time::from_seconds(12.5).expect("in range");
/// assert_eq!((t.sec, t.nanosec), (12, 500_000_000));
/// assert_eq!(t.seconds(), 12.5);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0 to 999 999 999.
    pub nanosec: u32,
}

impl Time {
    /// The time `seconds` after the epoch, to the nearest nanosecond; `None` when it is not
    /// finite or outside what `sec: i32` holds.
    pub fn from_seconds(seconds: f64) -> Option<Self> {
        if !seconds.is_finite() {
            return None;
        }
        let whole = seconds.floor();
        if whole < f64::from(i32::MIN) || whole > f64::from(i32::MAX) {
            return None;
        }
        let mut sec = whole as i64;
        let mut nanosec = ((seconds - whole) * 1e9).round() as i64;
        if nanosec >= 1_000_000_000 {
            sec += 1;
            nanosec -= 1_000_000_000;
        }
        Some(Self {
            sec: i32::try_from(sec).ok()?,
            nanosec: u32::try_from(nanosec).ok()?,
        })
    }

    /// The time in seconds.
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

crate::messages::ros_messages!("builtin_interfaces": Time);
