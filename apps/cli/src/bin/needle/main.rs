//! `needle`: simulate, identify and steer magnetic needles.
//!
//! Every command prints a short human summary on stderr and writes machine-readable JSON
//! (`--json FILE`, or `-` for stdout) so that it composes with scripts.

#[macro_use]
extern crate steer_cli;
mod compare;
mod demo;
mod identify;
mod montecarlo;
mod plan;
mod plan_study;
mod plot;
mod recorded;
mod replay;
mod sweep;
mod table32;
mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
pub(crate) use steer_cli::output::write_json;

/// Magnetic needle steering: simulation, identification and control.
#[derive(Debug, Parser)]
#[command(name = "needle", version, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate a magnetic-needle insertion along an S-turn; write CSV, PNG and a JSON summary.
    #[command(allow_negative_numbers = true)]
    Demo(demo::DemoArgs),
    /// EM identification of κ (or 1/ℓ), Q and R: the thesis's Table 2.1 study (--simulate) or
    /// recorded data (--data FILE.csv).
    #[command(allow_negative_numbers = true)]
    Identify(identify::IdentifyArgs),
    /// Table 2.1 sweeps (κ_true, N, Q_true, guesses): CSV, JSON and a plot per sweep.
    #[command(allow_negative_numbers = true)]
    Sweep(sweep::SweepArgs),
    /// Fit the magnetic and the bicycle needle models to the same data (thesis §2.8.2).
    #[command(allow_negative_numbers = true)]
    Compare(compare::CompareArgs),
    /// Simulate a needle insertion and write inputs + measurements in the CSV schema `identify --data` reads.
    #[command(allow_negative_numbers = true)]
    Simulate(recorded::SimulateArgs),
    /// Closed-loop Lyapunov steering of the tip needle on the thesis's scenarios.
    #[command(allow_negative_numbers = true)]
    Track(track::TrackArgs),
    /// The thesis's Table 3.2 scenarios (circle, S-turn, straight offset) with noise and
    /// saturation over seeds, next to the thesis's numbers.
    #[command(allow_negative_numbers = true)]
    Table32(table32::Table32Args),
    /// Plan a path from an entry point and direction to a target around spherical obstacles,
    /// within the needle's curvature and wire-angle limits (JSON for `track --path`, PNG).
    #[command(allow_negative_numbers = true)]
    Plan(plan::PlanArgs),
    /// Random reachable targets behind obstacles, planned then tracked with noise and saturation:
    /// share within the 2 mm clinical target, planning time.
    #[command(allow_negative_numbers = true)]
    PlanStudy(plan_study::PlanStudyArgs),
    /// Replay a recorded run (`track --log`) through the EKF and a law offline: the commands it
    /// would have sent beside the recorded ones (JSON).
    #[command(allow_negative_numbers = true)]
    Replay(replay::ReplayArgs),
    /// Monte Carlo study of the Lyapunov law (random paths, no noise, no saturation).
    #[command(allow_negative_numbers = true)]
    Montecarlo(montecarlo::MonteCarloArgs),
    /// Merge Monte Carlo shard summaries.
    #[command(allow_negative_numbers = true)]
    Merge(montecarlo::MergeArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Identify(args) => identify::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Compare(args) => compare::run(&args),
        Command::Simulate(args) => recorded::simulate(&args),
        Command::Track(args) => track::run(&args),
        Command::Table32(args) => table32::run(&args),
        Command::Plan(args) => plan::run(&args),
        Command::PlanStudy(args) => plan_study::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Montecarlo(args) => montecarlo::run(&args),
        Command::Merge(args) => montecarlo::merge(&args),
    };
    steer_cli::output::exit("needle", result)
}
