//! Reproducible studies of the thesis (shared by the `needle` binary, the integration tests and
//! the benches): data generation for the needle models and the EM identification studies.
//!
//! This is application wiring, not algorithms: every estimator used here lives in
//! `steer_observers`, every model in `steer_plants`.

mod catheter_emns;
mod catheter_shape;
mod catheter_track;
mod compare;
mod data;
mod emns_track;
mod gate;
mod inputs;
mod montecarlo;
mod observed;
mod planning;
mod recorded;
mod replay;
mod rig;
mod table21;
mod table32;
mod tracking;

pub use catheter_emns::{CatheterEmnsReport, CatheterEmnsSettings, run_catheter_track_emns};
pub use catheter_shape::{CatheterShape, CatheterShapeError, CatheterShapeOptions};
pub use catheter_track::{
    CatheterTrackConfig, CatheterTrackReport, CatheterTrackSample, catheter_disturbance_walk,
    cube_target, run_catheter_track,
};
pub use compare::{CompareConfig, CompareReport, CompareTrajectory, ModelFit, run_compare};
pub use data::{NeedleData, SensorPlan, simulate_needle_data};
pub use emns_track::{EMNS_COILS, EmnsSettings, EmnsTrackReport, run_track_emns};
pub use inputs::{constant_turn, s_turn};
pub use montecarlo::{MAX_TRAJECTORIES, MonteCarloSummary, run_montecarlo};
pub use observed::{
    CartPole, CartPoleConfig, CartPoleCost, CartPoleModel, CartPoleProblem, CartPoleReport,
    CartPoleSample, NeedleObservedConfig, NeedleObservedReport, cartpole_problem, run_cartpole,
    run_needle_observed,
};
pub use planning::{PlanStudyConfig, PlanStudyReport, PlannedInsertion, Spread, run_plan_study};
pub use recorded::{
    MIN_MEASUREMENT_ROWS, MIN_SAMPLE_SPACING_S, RECORDED_INPUT, RecordedData, RecordedFit,
    RecordedFitSettings, RecordedLimits, RecordedNoise, UnitConversion, fit_recorded,
    fit_recorded_with_progress,
};
pub use replay::{RECORDED_CAMERA, ReplayReport, run_track_replay};
pub use rig::{
    CatheterRigReport, DEFAULT_LENGTH_LIMITS_M, MAX_CAMERA_PX, MAX_SPEED_UP, MAX_TRACKER_RATE_HZ,
    NIS_GATE_3, RigAddresses, RigCamera, RigCameras, RigEmns, RigFailure, RigFaults, RigField,
    RigFile, RigLink, RigLinkReport, RigPlant, RigSafety, RigSimReport, RigSimulation, RigStart,
    RigTrackReport, RigTracker, TRUE_TIP_DEVICE, catheter_rig_config, needle_rig_scenario,
    run_catheter_track_rig, run_track_rig, serve_rig, spawn_rig,
};
pub use table21::{
    EM_BYTES_PER_SAMPLE, MAX_EM_SAMPLES, NeedleModelKind, Table21Config, Table21Report,
    run_table21, run_table21_with_progress,
};
pub use table32::{MeanSd, Table32Config, Table32Report, Table32Row, run_table32};
pub use tracking::{
    TrackConfig, TrackReport, TrackSample, TrackStep, TrackTrajectory, run_track, run_track_path,
    run_track_recorded, track_limits,
};

use steer_framework::{DataError, IntegrationError, ModelError};
use steer_observers::EstimationError;

/// A failure of a study.
///
/// # Example
/// ```
/// use steer::studies::StudyError;
/// let e = StudyError::Config("N must be at least 2".into());
/// assert!(e.to_string().contains("N must"));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StudyError {
    /// Invalid study configuration.
    #[error("invalid study configuration: {0}")]
    Config(String),
    /// A data file that cannot be used: the message names the file, line and column.
    #[error("{0}")]
    Input(String),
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
    Infeasible(Box<steer_controllers::feasibility::LimitUse>),
    /// An estimator failed outright (EM failures are a status, not this error).
    #[error(transparent)]
    Estimation(#[from] EstimationError),
    /// A result holds a NaN or an infinity (JSON would write `null`, which reads as "absent"):
    /// the field named.
    #[error("the result is not finite: {0}")]
    NotFinite(String),
    /// A run on a rig failed: why, and whether its STOP was acknowledged (the JSON a failed
    /// `track --rig` writes).
    #[error("rig: {}{}", .0.error, if .0.stop_acknowledged { "" } else { " (STOP was not acknowledged: the device may still be energized)" })]
    RigRun(Box<rig::RigFailure>),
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
/// assert_eq!(steer::studies::report_json(&R { error_mm: 0.5 })?["error_mm"], 0.5);
/// assert!(steer::studies::report_json(&R { error_mm: f64::NAN }).is_err());
/// # Ok::<(), steer::studies::StudyError>(())
/// ```
pub fn report_json<T: serde::Serialize>(report: &T) -> Result<serde_json::Value, StudyError> {
    steer_framework::finite::check_finite_except(report, &["config"])
        .map_err(|e| StudyError::NotFinite(e.to_string()))?;
    serde_json::to_value(report).map_err(|e| StudyError::Config(format!("the report: {e}")))
}
