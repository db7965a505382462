//! Options whose values are the applications' named choices ([`steer_apps::Named`]): clap lists
//! each name with its one line of help, and parses the name into the choice.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use steer_apps::Named;

/// The value parser of an option that takes one of `T`'s names.
///
/// # Example
/// ```no_run
/// use steer_apps::needle::TrackTrajectory;
/// #[derive(clap::Parser)]
/// struct Args {
///     #[arg(long, default_value = "cube", value_parser = steer_cli::choices::named::<TrackTrajectory>())]
///     trajectory: TrackTrajectory,
/// }
/// ```
pub fn named<T: Named + Send + Sync>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(
        T::ALL
            .iter()
            .map(|c| PossibleValue::new(c.name()).help(c.description())),
    )
    .try_map(|name| T::from_name(&name))
}
