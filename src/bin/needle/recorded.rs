//! Identification from recorded data (placeholder filled below).
use std::path::{Path, PathBuf};

use steer::studies::NeedleModelKind;

pub(crate) fn identify(
    _path: &Path,
    _model: NeedleModelKind,
    _guess: f64,
    _max_iterations: usize,
    _json: Option<&PathBuf>,
) -> anyhow::Result<()> {
    anyhow::bail!("--data is not available yet")
}
