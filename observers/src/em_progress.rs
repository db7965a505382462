//! A hook that EM calls after every iteration: progress bars, logs, early looks at a long fit.

use std::fmt;
use std::sync::Arc;

use crate::EmIteration;

/// The function [`EmProgress`] calls: the iteration's number (from 1) and its record.
type Hook = dyn Fn(usize, &EmIteration) + Send + Sync;

/// What EM reports after each iteration (default: nothing). Cloning shares the hook; two
/// settings that differ only in their hooks compare equal (the hook does not change the fit).
///
/// # Example
/// ```
/// use std::sync::atomic::{AtomicUsize, Ordering};
/// use std::sync::Arc;
/// use steer_observers::EmProgress;
/// let seen = Arc::new(AtomicUsize::new(0));
/// let counter = Arc::clone(&seen);
/// let progress = EmProgress::new(move |iteration, _record| counter.store(iteration, Ordering::Relaxed));
/// assert!(progress.is_set() && !EmProgress::default().is_set());
/// ```
#[derive(Clone, Default)]
pub struct EmProgress(Option<Arc<Hook>>);

impl EmProgress {
    /// A hook called after every EM iteration with its number (from 1) and record.
    pub fn new(hook: impl Fn(usize, &EmIteration) + Send + Sync + 'static) -> Self {
        Self(Some(Arc::new(hook)))
    }

    /// Whether a hook is set.
    #[must_use]
    pub fn is_set(&self) -> bool {
        self.0.is_some()
    }

    /// Calls the hook, if any.
    pub(crate) fn report(&self, iteration: usize, record: &EmIteration) {
        if let Some(hook) = &self.0 {
            hook(iteration, record);
        }
    }
}

impl fmt::Debug for EmProgress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.is_set() {
            "EmProgress(hook)"
        } else {
            "EmProgress(none)"
        })
    }
}

impl PartialEq for EmProgress {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}
