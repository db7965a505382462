//! `needle montecarlo` and `needle merge`: the thesis's Monte Carlo study of the Lyapunov law.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use steer::apps::thesis::{MonteCarloSummary, run_montecarlo};

/// Options of `needle montecarlo`.
#[derive(Debug, Args)]
pub(crate) struct MonteCarloArgs {
    /// Number of trajectories (thesis 200000).
    #[arg(long, default_value_t = 1000)]
    trajectories: u64,
    /// Seed; with the same seed every trajectory is the same whatever the threads or shards.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Run only shard K of N (`K/N`, 0-based): trajectories K, K+N, K+2N, …
    #[arg(long)]
    shard: Option<String>,
    /// Write the JSON summary here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Options of `needle merge`.
#[derive(Debug, Args)]
pub(crate) struct MergeArgs {
    /// Shard summaries written by `needle montecarlo --shard`.
    inputs: Vec<PathBuf>,
    /// Write the merged JSON summary here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
}

pub(crate) fn parse_shard(s: &str) -> anyhow::Result<(u64, u64)> {
    let (k, n) = s
        .split_once('/')
        .with_context(|| format!("--shard {s}: expected K/N"))?;
    Ok((
        k.trim().parse().context("shard K")?,
        n.trim().parse().context("shard N")?,
    ))
}

fn report(s: &MonteCarloSummary) {
    note!(
        "needle montecarlo: {} trajectories, {} points ({} failures), {:.1} s\n  \
         points ≤ 1 mm {:.2} % (thesis 95.62 %), final ≤ 1 mm {:.2} % (thesis 99.92 %), points ≤ 5.2 mm {:.3} % (thesis 99.999 %)\n  \
         cases {:?} (Case 1 {:.2} %, thesis 99.75 %)",
        s.trajectories,
        s.points,
        s.failures,
        s.wall_seconds,
        100.0 * s.points_within_1mm,
        100.0 * s.final_within_1mm,
        100.0 * s.points_within_5_2mm,
        s.case_counts,
        100.0 * s.case_counts[0] as f64 / s.case_counts.iter().sum::<u64>().max(1) as f64
    );
}

pub(crate) fn run(args: &MonteCarloArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(&[("--json", args.json.as_deref(), true)], &[])?;
    let (shard, shards) = match &args.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .context("thread pool")?;
    }
    let count = (args.trajectories.saturating_sub(shard)).div_ceil(shards.max(1));
    let bar = ProgressBar::new(count);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} trajectories, {per_sec}, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let done = AtomicU64::new(0);
    let summary = run_montecarlo(args.trajectories, args.seed, shard, shards, &|| {
        let n = done.fetch_add(1, Ordering::Relaxed);
        if n.is_multiple_of(64) {
            bar.set_position(n);
        }
    })?;
    bar.finish_and_clear();
    report(&summary);
    let mut value = steer::apps::report_json(&summary)?;
    value["trajectories_per_second"] =
        serde_json::json!(summary.trajectories as f64 / summary.wall_seconds.max(1e-9));
    if let Some(target) = &args.json {
        crate::write_json(target, &value)?;
    }
    Ok(())
}

pub(crate) fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    if args.inputs.is_empty() {
        bail!("give the shard summaries to merge");
    }
    let inputs: Vec<&std::path::Path> = args.inputs.iter().map(PathBuf::as_path).collect();
    steer_cli::output::check_outputs(&[("--json", args.json.as_deref(), true)], &inputs)?;
    let mut parts = Vec::new();
    for (k, path) in args.inputs.iter().enumerate() {
        if args.inputs[..k]
            .iter()
            .any(|p| p.canonicalize().ok() == path.canonicalize().ok())
        {
            bail!("{} is given twice", path.display());
        }
        let s: MonteCarloSummary = steer::framework::json::load(path)?;
        parts.push(s);
    }
    let merged = MonteCarloSummary::merge(&parts)?;
    // the JSON first: a summary line that cannot be printed must not lose it
    if let Some(target) = &args.json {
        crate::write_json(target, &steer::apps::report_json(&merged)?)?;
    }
    report(&merged);
    Ok(())
}
