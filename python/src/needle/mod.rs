//! The needle: `steer.NeedleModel` (the bundled plants and sensors by name),
//! `steer.LyapunovController`, and the `needle` studies (identify, track, the Monte Carlo).

pub(crate) mod lyapunov;
pub(crate) mod model;
pub(crate) mod montecarlo;
pub(crate) mod plants;
pub(crate) mod studies;
