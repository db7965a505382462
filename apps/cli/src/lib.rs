//! # steer-cli
//!
//! The command-line tools of steer: `needle`, `catheter`, `emns` and `rig-sim`. Every command
//! prints a short human summary on stderr and writes JSON (`--json FILE`, or `-` for stdout) so
//! that it composes with scripts. This library holds what the four binaries share; the
//! applications themselves are in `steer-apps`.

pub mod choices;
pub mod font;
pub mod output;
pub mod progress;

/// `eprintln!` that cannot panic: with stderr closed (`2>&-`, a reader that left) the line is
/// lost and the run goes on.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
