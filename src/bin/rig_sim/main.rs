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
use steer::studies::{
    RigFaults, RigFile, RigPlant, RigStart, TrackTrajectory, catheter_rig_config, serve_rig,
};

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
    #[arg(long, value_enum, default_value = "cube")]
    trajectory: TrackTrajectory,
    /// Stop after this much simulated time, s (default: the scenario, plus 5 s).
    #[arg(long)]
    duration: Option<f64>,
    /// Fault: probability that a tracker frame is not sent.
    #[arg(long, default_value_t = 0.0)]
    dropout: f64,
    /// Fault: the tracker stops sending at this simulated time, s (a stalled camera).
    #[arg(long)]
    stall_at: Option<f64>,
    /// Fault: after this many applied commands the device refuses every command.
    #[arg(long)]
    refuse_after: Option<usize>,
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
        "rig-sim: serving a {} rig{}{} on {} (tracker \"{}\" at {} Hz, field \"{}\"), {}× real time, for {duration:.0} s",
        format!("{:?}", rig.simulation.plant).to_lowercase(),
        if rig.emns.is_some() {
            " through its eMNS"
        } else {
            ""
        },
        rig.cameras
            .as_ref()
            .map_or(String::new(), |c| format!(" (cameras on {})", c.address)),
        rig.link.address,
        rig.tracker.device,
        rig.tracker.rate_hz,
        rig.field.device,
        rig.simulation.speed_up
    );
    let faults = RigFaults {
        dropout: cli.dropout,
        stall_at_s: cli.stall_at,
        refuse_after: cli.refuse_after,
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

fn main() -> ExitCode {
    match run(&Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rig-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
