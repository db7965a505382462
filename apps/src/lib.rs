//! # steer-apps
//!
//! The applications of steer as a library, shared by the `needle`, `catheter`, `emns` and
//! `rig-sim` binaries (crate `steer-cli`) and the Python package. This is application wiring,
//! not algorithms: every estimator lives in `steer-observers`, every model in `steer-plants`,
//! every control law in `steer-needle-steering` and `steer-observed-control`, every device link
//! in `steer-runner`, `steer-igtl`, `steer-cameras` and `steer-emns`.
//!
//! One module per application (docs/architecture.md has the map):
//! - [`needle`]: the needle's closed loop on a reference path (`needle track`);
//! - [`catheter`]: the catheter's closed loop, its shape and its coils (`catheter track`,
//!   `catheter shape`);
//! - [`coils`]: the needle steered by an eMNS coil array (`needle track --emns`);
//! - [`rig`]: the TOML rig file, the rig simulator (`rig-sim`) and runs over OpenIGTLink;
//! - [`recorded`]: recorded tracker data: reading it and fitting the needle models to it;
//! - [`replay`]: a recorded run replayed through the runner;
//! - [`thesis`]: the thesis's reproductions (Table 2.1, Table 3.2, the model comparison, the
//!   Monte Carlo study, the planner study) and the data they simulate;
//! - [`observed`]: the observed-control paper's studies (the cart-pole swing-up, the needle's
//!   helix under observed control).
//!
//! # Example
//! ```
//! use steer_apps::needle::{TrackSettings, TrackTrajectory, run_track};
//! let mut config = TrackSettings::new(TrackTrajectory::StraightOffset);
//! config.seed = 7;
//! let report = run_track(&config)?;
//! assert!(report.final_error_mm < 1.0); // converges onto the line from a 4 mm offset
//! # Ok::<(), steer_apps::StudyError>(())
//! ```

mod catheter_emns;
mod catheter_shape;
mod catheter_track;
mod compare;
mod data;
mod emns_track;
mod gate;
mod inputs;
mod montecarlo;
mod names;
mod observed_studies;
mod planning;
mod recorded_data;
mod replay_run;
mod table21;
mod table32;
mod tracking;

#[cfg(feature = "rig")]
pub mod rig;

pub use names::{Named, UnknownName};

/// The needle's closed loop on a reference path: truth simulation, tracker, estimator, the
/// Lyapunov law, and the report `needle track` writes.
pub mod needle {
    /// The old name of [`TrackSettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `TrackSettings`")]
    pub type TrackConfig = crate::tracking::TrackSettings;

    pub use crate::tracking::{
        TrackReport, TrackSample, TrackSettings, TrackStep, TrackTrajectory, run_track,
        run_track_path, run_track_recorded, track_limits,
    };
}

/// The catheter's closed loop (`catheter track`), its coils (`catheter track --emns`) and its
/// shape (`catheter shape`).
pub mod catheter {
    /// The old name of [`CatheterTrackSettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `CatheterTrackSettings`")]
    pub type CatheterTrackConfig = crate::catheter_track::CatheterTrackSettings;
    /// The old name of [`CatheterShapeSettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `CatheterShapeSettings`")]
    pub type CatheterShapeOptions = crate::catheter_shape::CatheterShapeSettings;

    pub use crate::catheter_emns::{
        CatheterEmnsReport, CatheterEmnsSettings, run_catheter_track_emns,
    };
    pub use crate::catheter_shape::{CatheterShape, CatheterShapeError, CatheterShapeSettings};
    pub use crate::catheter_track::{
        CatheterTrackReport, CatheterTrackSample, CatheterTrackSettings, catheter_disturbance_walk,
        cube_target, cube_vertices, run_catheter_track,
    };
}

/// The needle steered by the currents of an eMNS coil array (`needle track --emns`).
pub mod coils {
    pub use crate::emns_track::{EMNS_COILS, EmnsSettings, EmnsTrackReport, run_track_emns};
}

/// Recorded tracker data: the CSV reader with its units and limits, and the fit of the needle
/// models to it (`needle identify --data`).
pub mod recorded {
    pub use crate::recorded_data::{
        MIN_MEASUREMENT_ROWS, MIN_SAMPLE_SPACING_S, RECORDED_INPUT, RecordedData, RecordedFit,
        RecordedFitSettings, RecordedLimits, RecordedNoise, UnitConversion, fit_recorded,
        fit_recorded_with_progress,
    };
}

/// A recorded run replayed through the runner (`needle replay`).
pub mod replay {
    pub use crate::replay_run::{RECORDED_CAMERA, ReplayReport, run_track_replay};
}

/// The thesis's reproductions: Table 2.1 (EM identification), Table 3.2 (closed-loop
/// tracking), the comparison of the needle models, the Monte Carlo study, the planner study,
/// and the simulated data and input signals they use.
pub mod thesis {
    /// The old name of [`CompareSettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `CompareSettings`")]
    pub type CompareConfig = crate::compare::CompareSettings;
    /// The old name of [`PlanStudySettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `PlanStudySettings`")]
    pub type PlanStudyConfig = crate::planning::PlanStudySettings;
    /// The old name of [`Table21Settings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `Table21Settings`")]
    pub type Table21Config = crate::table21::Table21Settings;
    /// The old name of [`Table32Settings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `Table32Settings`")]
    pub type Table32Config = crate::table32::Table32Settings;

    pub use crate::compare::{
        CompareReport, CompareSettings, CompareTrajectory, ModelFit, run_compare,
    };
    pub use crate::data::{NeedleData, SensorPlan, simulate_needle_data};
    pub use crate::inputs::{constant_turn, s_turn};
    pub use crate::montecarlo::{MAX_TRAJECTORIES, MonteCarloSummary, run_montecarlo};
    pub use crate::planning::{
        PlanStudyReport, PlanStudySettings, PlannedInsertion, Spread, run_plan_study,
    };
    pub use crate::table21::{
        EM_BYTES_PER_SAMPLE, MAX_EM_SAMPLES, NeedleModelKind, Table21Report, Table21Settings,
        run_table21, run_table21_with_progress,
    };
    pub use crate::table32::{MeanSd, Table32Report, Table32Row, Table32Settings, run_table32};
}

/// The observed-control paper's studies: the cart-pole swing-up and the needle's helix under
/// observed control.
pub mod observed {
    /// The old name of [`CartPoleSettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `CartPoleSettings`")]
    pub type CartPoleConfig = crate::observed_studies::CartPoleSettings;
    /// The old name of [`NeedleObservedSettings`] (settings are `*Settings` throughout steer).
    #[deprecated(note = "renamed `NeedleObservedSettings`")]
    pub type NeedleObservedConfig = crate::observed_studies::NeedleObservedSettings;

    pub use crate::observed_studies::{
        CartPole, CartPoleCost, CartPoleModel, CartPoleProblem, CartPoleReport, CartPoleSample,
        CartPoleSettings, NeedleObservedReport, NeedleObservedSettings, cartpole_problem,
        run_cartpole, run_needle_observed,
    };
}

// The names the modules use from one another.
use catheter::{CatheterTrackReport, CatheterTrackSettings, run_catheter_track};
use needle::{TrackReport, TrackSettings, TrackTrajectory, run_track, run_track_path};
use thesis::{
    MAX_EM_SAMPLES, NeedleData, NeedleModelKind, SensorPlan, constant_turn, s_turn,
    simulate_needle_data,
};
#[cfg(feature = "rig")]
use {catheter::CatheterEmnsSettings, coils::EmnsSettings};

use steer_framework::{DataError, IntegrationError, ModelError};
use steer_observers::EstimationError;

/// A failure of a study: a setting refused, a file refused, or a part of the study that failed
/// with the typed error of the crate that raised it.
///
/// # Example
/// ```
/// use steer_apps::StudyError;
/// let e = StudyError::Config("N must be at least 2".into());
/// assert!(e.to_string().contains("N must"));
/// // a part that failed keeps its cause's type
/// let io = std::io::Error::new(std::io::ErrorKind::ConnectionRefused, "no tracker");
/// let e = StudyError::failed("rig", io);
/// assert_eq!(e.to_string(), "rig: no tracker");
/// let StudyError::Failed { part, source } = &e else { unreachable!() };
/// assert_eq!((part.as_str(), source.downcast_ref::<std::io::Error>().map(|e| e.kind())),
///     ("rig", Some(std::io::ErrorKind::ConnectionRefused)));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StudyError {
    /// A setting of the study out of range or inconsistent with another; the message names it.
    #[error("invalid study configuration: {0}")]
    Config(String),
    /// A data file that cannot be used: the file and, where known, the line and column.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A part of the study failed (`part`: "rig", "closed loop", "truth at t = 1.20 s", …).
    /// `source` is the error of the crate that raised it (a `steer_runner::RunError`, a
    /// `steer_igtl::IgtlError`, an `std::io::Error`, …), to inspect with `downcast_ref`.
    #[error("{part}: {source}")]
    Failed {
        /// The part of the study that failed.
        part: String,
        /// Its cause.
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// Truth simulation failed.
    #[error("truth simulation: {0}")]
    Integration(#[from] IntegrationError),
    /// A model evaluation failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Data handling failed.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A path breaks the needle's limits (docs/decisions/0011): which limit, where, by how much.
    #[error("the path is infeasible: {0}")]
    Infeasible(Box<steer_needle_steering::feasibility::LimitUse>),
    /// Observed control refused its settings or failed in a solve.
    #[error("observed control: {0}")]
    Control(#[from] steer_observed_control::ObservedControlError),
    /// An estimator failed outright (EM failures are a status, not this error).
    #[error(transparent)]
    Estimation(#[from] EstimationError),
    /// A result holds a NaN or an infinity (JSON would write `null`, which reads as "absent"):
    /// the field named.
    #[error("the result is not finite: {0}")]
    NotFinite(String),
    /// A run on a rig failed: why, and whether its STOP was acknowledged (the JSON a failed
    /// `track --rig` writes).
    #[cfg(feature = "rig")]
    #[error("rig: {}{}", .0.error, if .0.stop_acknowledged { "" } else { " (STOP was not acknowledged: the device may still be energized)" })]
    RigRun(Box<rig::RigFailure>),
}

impl StudyError {
    /// `part` of the study failed because of `source` (any error, or a message).
    pub fn failed(
        part: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>,
    ) -> Self {
        Self::Failed {
            part: part.into(),
            source: source.into(),
        }
    }
}

/// A data file that cannot be used: which file, where in it, and why.
///
/// # Example
/// ```
/// let e = steer_apps::InputError::at("run.csv", 3, Some(2), "not a number");
/// assert_eq!(e.to_string(), "run.csv:3:2: not a number");
/// assert_eq!((e.line, e.column), (Some(3), Some(2)));
/// assert_eq!(steer_apps::InputError::file("run.csv", "empty").to_string(), "run.csv: empty");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}{}{}: {why}", .line.map(|l| format!(":{l}")).unwrap_or_default(), .column.map(|c| format!(":{c}")).unwrap_or_default())]
pub struct InputError {
    /// The file (or the name the caller gave the data).
    pub file: String,
    /// The line, from 1, when the problem has one.
    pub line: Option<u64>,
    /// The column, from 1, when the problem has one.
    pub column: Option<usize>,
    /// What is wrong.
    pub why: String,
}

impl InputError {
    /// A problem at `line` (and `column`, if any) of `file`.
    pub fn at(file: &str, line: u64, column: Option<usize>, why: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            line: Some(line),
            column,
            why: why.into(),
        }
    }

    /// A problem with the whole of `file`.
    pub fn file(file: &str, why: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            line: None,
            column: None,
            why: why.into(),
        }
    }
}

/// A report as the binaries write it: its fields as JSON, checked finite except under `config`
/// (a result that echoes its settings may hold a tolerance set to infinity, i.e. off).
///
/// # Errors
/// [`StudyError::NotFinite`] naming the first non-finite field.
///
/// # Example
/// ```
/// #[derive(serde::Serialize)]
/// struct R { error_mm: f64 }
/// assert_eq!(steer_apps::report_json(&R { error_mm: 0.5 })?["error_mm"], 0.5);
/// assert!(steer_apps::report_json(&R { error_mm: f64::NAN }).is_err());
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn report_json<T: serde::Serialize>(report: &T) -> Result<serde_json::Value, StudyError> {
    steer_framework::finite::check_finite_except(report, &["config"])
        .map_err(|e| StudyError::NotFinite(e.to_string()))?;
    serde_json::to_value(report).map_err(|e| StudyError::failed("the report", e))
}
