//! `catheter`: shape, estimation and observed control of a magnetic catheter.
//!
//! The Cosserat-rod catheter model and its commands arrive with the catheter work; this binary
//! already parses its command line so that scripts get a clear message instead of a missing file.

use std::process::ExitCode;

use clap::Parser;

/// Magnetic catheter: quasi-static Cosserat-rod model and observed control.
#[derive(Debug, Parser)]
#[command(name = "catheter", version, about, long_about = None)]
struct Cli {
    /// Command (none is available yet in this release).
    command: Option<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    eprintln!(
        "catheter: {}: the catheter commands (shape, track, demo) are not in this release; \
         see README.md for what is available",
        cli.command.as_deref().unwrap_or("no command given")
    );
    ExitCode::from(2)
}
