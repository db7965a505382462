//! `rig-sim`: a simulated needle rig served over OpenIGTLink, for `needle track --rig`.
//!
//! It serves a simulated tip needle (DOP853 truth, the thesis's κ) behind the rig file's
//! tracker (TRANSFORM frames, mm, tool axis = heading) and field/insertion device (SENSOR
//! commands `[v (m/s), Bx, By, Bz (T)]` answered by STATUS; outside the limits they are
//! refused). It also publishes the true tip as `TrueTip`, which a real rig does not have.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use steer::studies::{RigFaults, RigFile, TrackTrajectory, serve_rig};

#[derive(Debug, Parser)]
#[command(
    name = "rig-sim",
    version,
    about = "A simulated needle rig served over OpenIGTLink (see docs/decisions/0014)"
)]
struct Cli {
    /// The rig file (TOML: link, tracker, field, simulation).
    #[arg(long)]
    rig: PathBuf,
    /// The needle starts where this scenario starts (its offset start state).
    #[arg(long, value_enum, default_value = "cube")]
    trajectory: TrackTrajectory,
    /// Stop after this much simulated time, s (default: the scenario at 1 mm/s, plus 5 s).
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
    let path = cli.trajectory.path()?;
    let x0 = cli.trajectory.start_state(path.as_ref());
    let duration = cli.duration.unwrap_or(path.length() / 1e-3 + 5.0);
    if !(duration.is_finite() && duration > 0.0) {
        anyhow::bail!("--duration {duration} s must be positive");
    }
    eprintln!(
        "rig-sim: serving on {} (tracker \"{}\" at {} Hz, field \"{}\"), {}× real time, for {duration:.0} s",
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
    let report = serve_rig(&rig, x0, duration, faults, &AtomicBool::new(false), None)?;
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
