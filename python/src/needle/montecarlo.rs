//! The needle studies with the CLI's JSON keys: the Monte Carlo study, whole or as a shard, and
//! the merge of shard summaries (for job arrays and Dask).

use pyo3::prelude::*;
use steer_apps::thesis::{MonteCarloSummary, run_montecarlo};

use crate::errors::{invalid, steer_error};

/// The summary as `needle montecarlo --json` writes it.
fn summary_json(summary: &MonteCarloSummary) -> PyResult<serde_json::Value> {
    let mut value = serde_json::to_value(summary).map_err(|e| invalid("summary", e))?;
    value["trajectories_per_second"] =
        serde_json::json!(summary.trajectories as f64 / summary.wall_seconds.max(1e-9));
    Ok(value)
}

/// The Monte Carlo study of the Lyapunov law: `trajectories` in all, `shard = (k, n)` runs
/// trajectories k, k+n, k+2n, … (0-based); the dict has `needle montecarlo --json`'s keys.
#[pyfunction]
#[pyo3(signature = (trajectories, seed=1, shard=None))]
pub(crate) fn montecarlo(
    py: Python<'_>,
    #[pyo3(from_py_with = crate::conversions::counts::trajectories)] trajectories: u64,
    #[pyo3(from_py_with = crate::conversions::counts::seed)] seed: u64,
    #[pyo3(from_py_with = crate::conversions::counts::shard)] shard: Option<(u64, u64)>,
) -> PyResult<Py<PyAny>> {
    let (k, n) = shard.unwrap_or((0, 1));
    let summary = py
        .detach(|| run_montecarlo(trajectories, seed, k, n, &|| {}))
        .map_err(|e| steer_error(&e))?;
    crate::conversions::json::to_python(py, &summary_json(&summary)?)
}

/// Merges shard summaries (as JSON text) of one run; the shards must partition it exactly.
#[pyfunction]
pub(crate) fn montecarlo_merge(py: Python<'_>, summaries: Vec<String>) -> PyResult<Py<PyAny>> {
    let mut parts = Vec::with_capacity(summaries.len());
    for (i, text) in summaries.iter().enumerate() {
        let part: MonteCarloSummary =
            serde_json::from_str(text).map_err(|e| invalid(&format!("summary {}", i + 1), e))?;
        parts.push(part);
    }
    let merged = MonteCarloSummary::merge(&parts).map_err(|e| steer_error(&e))?;
    crate::conversions::json::to_python(py, &summary_json(&merged)?)
}
