//! `needle replay`: a recorded run's camera readings through the EKF and a (new) law, offline;
//! the commands it would have sent beside the recorded ones.

use std::path::PathBuf;

use clap::Args;
use steer::adapters::Recording;
use steer::apps::replay::run_track_replay;

use crate::track::{TrackArgs, config, path_and_start};

/// Options of `needle replay`.
#[derive(Debug, Args)]
pub(crate) struct ReplayArgs {
    /// The recorded run (`needle track --log FILE.jsonl`).
    #[arg(long)]
    recording: PathBuf,
    /// The scenario and the law to replay with (the recorded run's scenario, and the law or
    /// gains to evaluate); --json gets the comparison.
    #[command(flatten)]
    track: TrackArgs,
}

pub(crate) fn run(args: &ReplayArgs) -> anyhow::Result<()> {
    steer_cli::output::check_outputs(
        &[("--json", args.track.json.as_deref(), true)],
        &[args.recording.as_path()],
    )?;
    if args.track.log.is_some()
        || args.track.emns.is_some()
        || args.track.plot.is_some()
        || args.track.rig.is_some()
    {
        anyhow::bail!(
            "needle replay takes --recording and the law's options, not --log, --emns, --rig or --plot"
        );
    }
    let cfg = config(&args.track)?;
    let (path, x0) = path_and_start(&args.track, &cfg)?;
    let recording = Recording::load(&args.recording)?;
    let r = run_track_replay(&cfg, path.as_ref(), x0, &recording)?;
    note!(
        "needle replay {} ({:?}): {} steps, {} matched, {} identical to the recording\n  \
         speed difference mean {:.3e} m/s, max {:.3e} m/s; field difference mean {:.3} mT, max {:.3} mT",
        args.recording.display(),
        cfg.law,
        r.steps,
        r.matched_steps,
        r.identical_steps,
        r.mean_speed_difference_m_per_s,
        r.max_speed_difference_m_per_s,
        r.mean_field_difference_t * 1e3,
        r.max_field_difference_t * 1e3
    );
    if let Some(target) = &args.track.json {
        crate::write_json(target, &steer::apps::report_json(&r)?)?;
    }
    Ok(())
}
