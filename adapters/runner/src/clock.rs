//! A clock the runner shares with its devices: a simulator in lock step releases its readings
//! up to a time only when the runner asks, so a run over real sockets is as deterministic as
//! one in process (docs/rig-protocol.md, "Lock step").

use steer_framework::IoError;

/// A clock shared with the devices, for a run in simulated time over a link
/// ([`crate::Runner::with_shared_clock`]): before the runner's clock moves on to the next
/// control slot, it asks the devices to release every reading up to that slot and waits until
/// they have.
///
/// # Example
/// ```
/// use steer_runner::SharedClock;
/// use steer_framework::IoError;
/// /// Records what it was asked (a device in process has nothing to wait for).
/// struct Log(Vec<(f64, bool)>);
/// impl SharedClock for Log {
///     fn release(&mut self, until: f64, inclusive: bool) -> Result<(), IoError> {
///         self.0.push((until, inclusive));
///         Ok(())
///     }
/// }
/// let mut c = Log(Vec::new());
/// c.release(0.2, true)?;
/// assert_eq!(c.0, [(0.2, true)]);
/// # Ok::<(), IoError>(())
/// ```
pub trait SharedClock {
    /// Makes every reading stamped before `until` (and at `until` when `inclusive`) available
    /// to the sensors' `next_stamp`/`poll`, and returns once it is.
    ///
    /// # Errors
    /// [`IoError`] when the devices cannot be reached or do not answer in time; the runner
    /// stops the run safely.
    fn release(&mut self, until: f64, inclusive: bool) -> Result<(), IoError>;
}
