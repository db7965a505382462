//! How a run on a rig ended, as its JSON says: whether STOP was acknowledged, what the field
//! device's link carried besides the replies, and the typed failure of a run that did not
//! complete (docs/rig-protocol.md).

use std::sync::atomic::Ordering;

use serde::Serialize;
use steer_igtl::ReplyCounts;
use steer_runner::{RunError, RunSummary};

use crate::StudyError;

/// What the field device's link carried besides the replies it was waited for: each count is
/// of something ignored or repaired, never taken as a reply.
///
/// # Example
/// ```
/// let r = steer_apps::rig::RigLinkReport::default();
/// assert_eq!(r.stale_replies + r.reconnects, 0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RigLinkReport {
    /// Replies matched to their commands.
    pub matched_replies: usize,
    /// Replies to an earlier command (duplicates, or later than their deadline), ignored.
    pub stale_replies: usize,
    /// Replies naming no command sent, ignored.
    pub unmatched_replies: usize,
    /// Other messages seen while a reply was awaited, ignored.
    pub other_messages: usize,
    /// Frames refused on the field link.
    pub refused_frames: usize,
    /// Links lost (closed, broken, out of step, or silent past a deadline).
    pub links_lost: usize,
    /// Reconnections made to deliver a command or STOP.
    pub reconnects: usize,
}

impl RigLinkReport {
    /// The counts of an actuator's link.
    ///
    /// # Example
    /// ```
    /// let c = steer_igtl::ReplyCounts::default();
    /// assert_eq!(steer_apps::rig::RigLinkReport::of(&c).matched_replies, 0);
    /// ```
    pub fn of(counts: &ReplyCounts) -> Self {
        let n = |c: &std::sync::atomic::AtomicUsize| c.load(Ordering::Relaxed);
        Self {
            matched_replies: n(&counts.matched),
            stale_replies: n(&counts.stale),
            unmatched_replies: n(&counts.unmatched),
            other_messages: n(&counts.other),
            refused_frames: n(&counts.refused_frames),
            links_lost: n(&counts.links_lost),
            reconnects: n(&counts.reconnects),
        }
    }
}

/// A run on a rig that did not complete, or whose STOP was not acknowledged: what `track --rig`
/// writes as its JSON before it exits non-zero.
///
/// # Example
/// ```
/// let f = steer_apps::rig::RigFailure { error: "Tip: no accepted reading for 1 s".into(), stop_acknowledged: true, link: Default::default() };
/// let e = steer_apps::StudyError::RigRun(Box::new(f));
/// assert!(e.to_string().contains("no accepted reading"));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigFailure {
    /// Why the run ended.
    pub error: String,
    /// Whether the field device acknowledged STOP at the end.
    pub stop_acknowledged: bool,
    /// The field link's counts.
    pub link: RigLinkReport,
}

impl RigFailure {
    /// The JSON a failed run writes: `completed: false`, the error, `stop_acknowledged` and the
    /// link's counts.
    ///
    /// # Example
    /// ```
    /// let f = steer_apps::rig::RigFailure { error: "x".into(), stop_acknowledged: false, link: Default::default() };
    /// assert_eq!(f.to_json()["completed"], false);
    /// ```
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "completed": false,
            "error": self.error,
            "stop_acknowledged": self.stop_acknowledged,
            "link": self.link,
        })
    }
}

/// The runner's outcome on a rig: the summary of a completed run whose STOP was acknowledged,
/// or [`StudyError::RigRun`] saying why not.
pub(crate) fn rig_outcome(
    result: Result<RunSummary, RunError>,
    counts: &ReplyCounts,
) -> Result<(RunSummary, RigLinkReport), StudyError> {
    outcome_of(
        result,
        RigLinkReport::of(counts),
        counts.stop_acknowledged.load(Ordering::Relaxed),
    )
}

/// [`rig_outcome`] for any link: the run's result, the link's counts and whether the stop was
/// acknowledged.
pub(crate) fn outcome_of(
    result: Result<RunSummary, RunError>,
    link: RigLinkReport,
    stop_acknowledged: bool,
) -> Result<(RunSummary, RigLinkReport), StudyError> {
    match result {
        Ok(summary) if stop_acknowledged => Ok((summary, link)),
        Ok(_) => Err(StudyError::RigRun(Box::new(RigFailure {
            error: "the run completed but the field device did not acknowledge STOP".into(),
            stop_acknowledged,
            link,
        }))),
        Err(e) => Err(StudyError::RigRun(Box::new(RigFailure {
            error: e.to_string(),
            stop_acknowledged,
            link,
        }))),
    }
}
