//! The run's typed log: every control step, rejection, late step and the end, written as it
//! happens so it is intact up to any fault.

use std::io::Write;

use serde::Serialize;

use crate::settings::LatePolicy;

/// Why a reading was not passed to the estimator (see [`crate::Safety`]).
///
/// # Example
/// ```
/// assert_eq!(serde_json::to_string(&steer_runner::Rejection::Stale).unwrap(), "\"stale\"");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// A value or the stamp is NaN or infinite.
    NonFinite,
    /// The stamp is not after the same sensor's previous one (stuck or backward clock).
    NotAdvancing,
    /// The stamp is older than the estimator's time.
    Stale,
    /// The stamp lags the runner's clock by more than allowed (a clock that jumped back, a
    /// link that queued it for too long).
    TooOld,
    /// The stamp is further ahead of the runner's clock than allowed.
    FromTheFuture,
    /// A value lies outside the sensor's bounds (the rig's workspace).
    OutOfBounds,
    /// The estimator refused it as implausible (an innovation gate: [`crate::Implausible`]).
    Implausible,
    /// More readings of the sensor in one control period than allowed: dropped so that a
    /// flood cannot starve the loop (`Safety::max_readings_per_period`).
    Coalesced,
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "non-finite",
            Self::NotAdvancing => "a stamp not after the previous one",
            Self::Stale => "older than the estimate",
            Self::TooOld => "too far behind the clock",
            Self::FromTheFuture => "too far ahead of the clock",
            Self::OutOfBounds => "outside the sensor's bounds",
            Self::Implausible => "implausible to the estimator",
            Self::Coalesced => "beyond the readings a control period takes",
        })
    }
}

/// One entry of the run's log.
///
/// # Example
/// ```
/// use steer_runner::LogEntry;
/// let e: LogEntry<'_, ()> = LogEntry::End { t: 2.0, outcome: "duration reached" };
/// assert!(serde_json::to_string(&e).unwrap().contains("\"kind\":\"end\""));
/// ```
#[derive(Debug, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LogEntry<'a, R> {
    /// A control step: when it ran, its slot, the command sent and the application's record.
    Step {
        /// Time the step ran, s.
        t: f64,
        /// Its slot on the schedule, s.
        scheduled_t: f64,
        /// The command, as the actuators received it (SI units, the plant's input order).
        command: &'a [f64],
        /// What the application logs for this step.
        record: &'a R,
    },
    /// An accepted reading (only with [`crate::Safety::log_readings`]).
    Reading {
        /// Its stamp, s.
        t: f64,
        /// The sensor's name.
        sensor: &'a str,
        /// Its values.
        values: &'a [f64],
    },
    /// A rejected reading.
    Rejected {
        /// The runner's clock, s.
        t: f64,
        /// The sensor's name.
        sensor: &'a str,
        /// The reading's stamp, s.
        stamp: f64,
        /// Why.
        reason: Rejection,
    },
    /// A read that timed out (counted; the run goes on).
    Missed {
        /// The runner's clock, s.
        t: f64,
        /// The sensor's name.
        sensor: &'a str,
    },
    /// A late control step (wall clock only) and what was done with it.
    Late {
        /// The runner's clock, s.
        t: f64,
        /// The step's slot, s.
        scheduled_t: f64,
        /// What was done.
        policy: LatePolicy,
    },
    /// The run ended (normally or not); the actuators have been stopped.
    End {
        /// The runner's clock, s.
        t: f64,
        /// What ended it.
        outcome: &'a str,
    },
}

/// Where the runner writes its log. Closures `FnMut(&LogEntry<R>) -> io::Result<()>` are logs;
/// [`JsonLinesLog`] writes one JSON object per line.
///
/// # Example
/// ```
/// use steer_runner::{LogEntry, RunLog};
/// let mut steps = 0;
/// let mut log = |e: &LogEntry<'_, f64>| { if matches!(e, LogEntry::Step { .. }) { steps += 1; } Ok(()) };
/// log.write(&LogEntry::Step { t: 0.0, scheduled_t: 0.0, command: &[1.0], record: &0.5 })?;
/// assert_eq!(steps, 1);
/// # Ok::<(), std::io::Error>(())
/// ```
pub trait RunLog<R> {
    /// Writes one entry.
    ///
    /// # Errors
    /// Any I/O failure; the runner stops the device.
    fn write(&mut self, entry: &LogEntry<'_, R>) -> std::io::Result<()>;
}

impl<R, F: FnMut(&LogEntry<'_, R>) -> std::io::Result<()>> RunLog<R> for F {
    fn write(&mut self, entry: &LogEntry<'_, R>) -> std::io::Result<()> {
        self(entry)
    }
}

/// A log of one JSON object per line (`kind` names the entry), flushed after every control step
/// and at the end, so a crash loses at most the readings since the last step.
///
/// # Example
/// ```
/// use steer_runner::{JsonLinesLog, LogEntry, RunLog};
/// let mut log = JsonLinesLog::new(Vec::new());
/// let end: LogEntry<'_, ()> = LogEntry::End { t: 1.0, outcome: "duration reached" };
/// log.write(&end)?;
/// assert_eq!(String::from_utf8(log.into_inner()).unwrap(), "{\"kind\":\"end\",\"t\":1.0,\"outcome\":\"duration reached\"}\n");
/// # Ok::<(), std::io::Error>(())
/// ```
#[derive(Debug)]
pub struct JsonLinesLog<W: Write> {
    out: W,
}

impl<W: Write> JsonLinesLog<W> {
    /// Writes to `out` (wrap a file in a `BufWriter`: the log flushes at every step).
    pub fn new(out: W) -> Self {
        Self { out }
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }
}

impl<R: Serialize, W: Write> RunLog<R> for JsonLinesLog<W> {
    fn write(&mut self, entry: &LogEntry<'_, R>) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.out, entry)?;
        self.out.write_all(b"\n")?;
        if matches!(entry, LogEntry::Step { .. } | LogEntry::End { .. }) {
            self.out.flush()?;
        }
        Ok(())
    }
}
