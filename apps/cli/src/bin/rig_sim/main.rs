//! `rig-sim`: a simulated needle or catheter rig served over OpenIGTLink, for `needle track
//! --rig` and `catheter track --rig`.
//!
//! It serves the rig file's plant (the tip needle with the thesis's κ, or the catheter with the
//! model mismatch of `catheter track`) behind its tracker (TRANSFORM frames, mm; for the
//! needle the tool axis is the heading) and field/insertion device (SENSOR commands
//! `[v (m/s) or L (m), Bx, By, Bz (T)]` answered by STATUS; outside the limits they are
//! refused), through the coils of its `[emns]` calibration when it names one, and renders its
//! `[cameras]` as IMAGE frames. It also publishes the true tip as `TrueTip`, which a real rig
//! does not have.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use steer::adapters::SensorFaults;
use steer::apps::needle::TrackTrajectory;
use steer::apps::rig::{RigFaults, RigFile, RigPlant, RigStart, catheter_rig_config, serve_rig};

#[derive(Debug, Parser)]
#[command(
    name = "rig-sim",
    version,
    about = "A simulated needle or catheter rig served over OpenIGTLink (see docs/decisions/0014)"
)]
struct Cli {
    /// The rig file (TOML: link, tracker, field, simulation; optionally emns and cameras).
    #[arg(long)]
    rig: PathBuf,
    /// A needle rig's needle starts where this scenario starts (its offset start state).
    #[arg(long, default_value = "cube", value_parser = steer_cli::choices::named::<TrackTrajectory>())]
    trajectory: TrackTrajectory,
    /// Stop after this much simulated time, s (default: the scenario, plus 5 s).
    #[arg(long)]
    duration: Option<f64>,
    /// Fault: probability that a tracker frame is not sent.
    #[arg(long, default_value_t = 0.0)]
    dropout: f64,
    /// Fault: every tracker frame leaves this much later, s (simulated time).
    #[arg(long, default_value_t = 0.0)]
    delay: f64,
    /// Fault: each tracker frame leaves up to this much later again (uniform), s.
    #[arg(long, default_value_t = 0.0)]
    jitter: f64,
    /// Fault: probability that a tracker frame is held back and sent after the next one.
    #[arg(long, default_value_t = 0.0)]
    reorder: f64,
    /// Fault: probability that a tracker frame carries NaN.
    #[arg(long, default_value_t = 0.0)]
    nan: f64,
    /// Fault: from this time on the tracker repeats its last position (a frozen image), s.
    #[arg(long)]
    stuck_value_at: Option<f64>,
    /// Fault: from this time on the tracker repeats its last stamp (a stuck clock), s.
    #[arg(long)]
    stuck_clock_at: Option<f64>,
    /// Fault: `FROM,OFFSET`: from FROM on the tracker's stamps are shifted by OFFSET, s.
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    stamp_jump: Option<(f64, f64)>,
    /// Fault: the tracker stops sending at this simulated time, s (a stalled camera).
    #[arg(long)]
    stall_at: Option<f64>,
    /// Fault: after this many applied commands the device refuses every command.
    #[arg(long)]
    refuse_after: Option<usize>,
    /// Fault: the device refuses STOP (a failing safe stop).
    #[arg(long)]
    refuse_stop: bool,
    /// Fault: `FROM,DX,DY,DZ`: from FROM (s) on the tracker's positions are off by (DX, DY, DZ)
    /// mm (a jump).
    #[arg(long, value_parser = parse_offset, allow_hyphen_values = true)]
    tracker_offset: Option<(f64, [f64; 3])>,
    /// Fault: from this time on (s) the tracker reports its x axis reversed.
    #[arg(long)]
    mirror_x_at: Option<f64>,
    /// Publish no true tip (`TrueTip`), as a real rig: the client then has no error to report.
    #[arg(long)]
    no_true_tip: bool,
    /// Write what it did as JSON here (`-` = stdout).
    #[arg(long)]
    json: Option<PathBuf>,
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let rig = RigFile::load(&cli.rig)?;
    let (start, scenario_s) = match rig.simulation.plant {
        RigPlant::Needle => (
            RigStart::Needle(cli.trajectory),
            // the scenario at the tracking loop's 1 mm/s
            cli.trajectory.path()?.length() / 1e-3,
        ),
        RigPlant::Catheter => (RigStart::Catheter, catheter_rig_config(&rig).duration_s()),
    };
    let duration = cli.duration.unwrap_or(scenario_s + 5.0);
    if !(duration.is_finite() && duration > 0.0) {
        anyhow::bail!("--duration {duration} s must be positive");
    }
    eprintln!(
        "rig-sim: serving a {} rig{}{} on {} ({}), {}× real time, for {duration:.0} s",
        format!("{:?}", rig.simulation.plant).to_lowercase(),
        if rig.emns.is_some() {
            " through its eMNS"
        } else {
            ""
        },
        match (&rig.cameras, &rig.ros2) {
            (None, _) => String::new(),
            (Some(_), Some(r)) => format!(
                " (cameras on {} and {})",
                r.topics.left_camera, r.topics.right_camera
            ),
            (Some(c), None) => format!(" (cameras on {})", c.address),
        },
        rig.link_description(),
        rig.devices_description(),
        rig.simulation.speed_up
    );
    let faults = RigFaults {
        tracker: SensorFaults {
            dropout: cli.dropout,
            delay_s: cli.delay,
            jitter_s: cli.jitter,
            reorder: cli.reorder,
            stuck_value_from: cli.stuck_value_at,
            stuck_clock_from: cli.stuck_clock_at,
            nan: cli.nan,
            stamp_jump: cli.stamp_jump,
            disconnect_at: cli.stall_at,
        },
        refuse_after: cli.refuse_after,
        refuse_stop: cli.refuse_stop,
        hide_true_tip: cli.no_true_tip,
        tracker_offset: cli.tracker_offset,
        tracker_mirror_x: cli.mirror_x_at,
    };
    let report = serve_rig(&rig, start, duration, faults, &AtomicBool::new(false), None)?;
    eprintln!(
        "rig-sim: {} frames, {} commands applied, {} refused, stopped: {}",
        report.frames, report.commands, report.refused, report.stopped
    );
    if let Some(target) = &cli.json {
        let text = serde_json::to_string_pretty(&report)?;
        if target.as_os_str() == "-" {
            println!("{text}");
        } else {
            std::fs::write(target, text)?;
        }
    }
    Ok(())
}

/// `FROM,OFFSET` in seconds.
fn parse_pair(text: &str) -> Result<(f64, f64), String> {
    let (a, b) = text
        .split_once(',')
        .ok_or_else(|| format!("\"{text}\": expected FROM,OFFSET (seconds)"))?;
    let number = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|e| format!("\"{v}\" in \"{text}\": {e}"))
    };
    Ok((number(a)?, number(b)?))
}

/// `FROM,DX,DY,DZ` (s and mm) as (s, m).
fn parse_offset(text: &str) -> Result<(f64, [f64; 3]), String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|e| format!("\"{v}\" in \"{text}\": {e}"))
        })
        .collect::<Result<_, _>>()?;
    match values[..] {
        [from, dx, dy, dz] if values.iter().all(|v| v.is_finite()) => {
            Ok((from, [dx / 1e3, dy / 1e3, dz / 1e3]))
        }
        _ => Err(format!(
            "\"{text}\": expected FROM,DX,DY,DZ (s, then mm), all finite"
        )),
    }
}

fn main() -> ExitCode {
    match run(&Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rig-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
