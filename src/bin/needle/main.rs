//! `needle`: simulate, identify and steer magnetic needles.
//!
//! Every command prints a short human summary on stderr and writes machine-readable JSON
//! (`--json FILE`, or `-` for stdout) so that it composes with scripts.

#[path = "../common/mod.rs"]
mod common;
mod compare;
mod demo;
mod identify;
mod montecarlo;
mod plot;
mod recorded;
mod sweep;
mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
pub(crate) use common::write_json;

/// Magnetic needle steering: simulation, identification and control.
#[derive(Debug, Parser)]
#[command(name = "needle", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate a magnetic-needle insertion along an S-turn; write CSV, PNG and a JSON summary.
    Demo(demo::DemoArgs),
    /// EM identification of κ (or 1/ℓ), Q and R: the thesis's Table 2.1 study (--simulate) or
    /// recorded data (--data FILE.csv).
    Identify(identify::IdentifyArgs),
    /// Table 2.1 sweeps (κ_true, N, Q_true, guesses): CSV, JSON and a plot per sweep.
    Sweep(sweep::SweepArgs),
    /// Fit the magnetic and the bicycle needle models to the same data (thesis §2.8.2).
    Compare(compare::CompareArgs),
    /// Simulate a needle insertion and write inputs + measurements in the CSV schema `identify --data` reads.
    Simulate(recorded::SimulateArgs),
    /// Closed-loop Lyapunov steering of the tip needle on the thesis's scenarios.
    Track(track::TrackArgs),
    /// Monte Carlo study of the Lyapunov law (random paths, no noise, no saturation).
    Montecarlo(montecarlo::MonteCarloArgs),
    /// Merge Monte Carlo shard summaries.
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
        Command::Montecarlo(args) => montecarlo::run(&args),
        Command::Merge(args) => montecarlo::merge(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("needle: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
