//! `needle replay`: a recorded tracking run's camera readings drive the EKF and a law again,
//! offline, and every command it would have sent is set beside the recorded one.

use nalgebra::SVector;
use serde::Serialize;
use steer_needle_steering::paths::Path;
use steer_runner::{CommandPair, LogEntry, Recording, ReplayActuator, RunSettings, Runner, Shared};

use super::StudyError;
use super::tracking::{TrackSettings, TrackStep, estimator, lyapunov_law, tracker};

/// The sensor name under which `needle track --log` records the camera.
pub const RECORDED_CAMERA: &str = "needle rig";

/// How the replayed law's commands compare with the recorded ones (SI units).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Control steps replayed.
    pub steps: usize,
    /// Steps with a recorded command at the same time.
    pub matched_steps: usize,
    /// Matched steps whose command is identical to the last bit.
    pub identical_steps: usize,
    /// Mean |Δv| over matched steps, m/s.
    pub mean_speed_difference_m_per_s: f64,
    /// Largest |Δv|, m/s.
    pub max_speed_difference_m_per_s: f64,
    /// Mean ‖ΔB‖ over matched steps, T.
    pub mean_field_difference_t: f64,
    /// Largest ‖ΔB‖, T.
    pub max_field_difference_t: f64,
    /// Every step: time, new command, recorded command.
    pub commands: Vec<CommandPair>,
}

/// Replays `recording` (written by `needle track --log`) through the EKF and the law of `cfg`
/// on `path` from `x0`, as fast as possible, for the recorded length; `cfg`'s control period
/// must be the recording's.
///
/// # Errors
/// [`StudyError::Config`] for a recording without camera readings or control steps, of
/// another control period, or a failed run.
///
/// # Example
/// ```no_run
/// use steer_apps::replay::run_track_replay;
/// use steer_apps::needle::{TrackSettings, TrackTrajectory};
/// let cfg = TrackSettings::new(TrackTrajectory::Cube);
/// let path = cfg.trajectory.path()?;
/// let recording = steer_runner::Recording::load("cube.jsonl".as_ref())?;
/// let r = run_track_replay(&cfg, path.as_ref(), cfg.trajectory.start_state(path.as_ref()), &recording)?;
/// println!("{} of {} commands identical", r.identical_steps, r.matched_steps);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run_track_replay(
    cfg: &TrackSettings,
    path: &dyn Path,
    x0: SVector<f64, 6>,
    recording: &Recording,
) -> Result<ReplayReport, StudyError> {
    let camera = recording
        .sensor::<6>(RECORDED_CAMERA)
        .map_err(|e| StudyError::failed("replay", e))?;
    let (Some(period), Some(duration)) = (recording.control_period(), recording.duration()) else {
        return Err(StudyError::failed(
            "replay",
            "the recording holds fewer than two control steps",
        ));
    };
    // the recorded slots are sums of stamps: they give the period only to rounding
    if (period - cfg.control_period).abs() > 1e-6 {
        return Err(StudyError::failed(
            "replay",
            format!(
                "the recording's control period is {period} s, the configuration's {} s",
                cfg.control_period
            ),
        ));
    }
    let (model, prior) = estimator(cfg, x0)?;
    let mut law = lyapunov_law(cfg, path)?;
    let mut app = tracker(&model, prior, &mut law, path, cfg)?;
    let actuator = Shared::new("replay", ReplayActuator::<4>::new(recording));
    Runner::<4>::new(RunSettings::simulated(cfg.control_period, duration))
        .map_err(|e| StudyError::failed("replay", e))?
        .with_sensor(camera)
        .with_actuator::<_, 4>(actuator.clone())
        .run(&mut app, &mut |_: &LogEntry<'_, TrackStep>| Ok(()))
        .map_err(|e| StudyError::failed("replay", e))?;
    let commands = actuator
        .with(|a| a.pairs().to_vec())
        .ok_or_else(|| StudyError::failed("replay", "the replay actuator is still in use"))?;
    Ok(compare(commands))
}

fn compare(commands: Vec<CommandPair>) -> ReplayReport {
    let diffs: Vec<(f64, f64, bool)> = commands
        .iter()
        .filter_map(|c| {
            let r = c.recorded.as_ref()?;
            let dv = (c.new.first()? - r.first()?).abs();
            let db = c
                .new
                .iter()
                .zip(r)
                .skip(1)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            let same = c.new.len() == r.len()
                && c.new.iter().zip(r).all(|(a, b)| a.to_bits() == b.to_bits());
            Some((dv, db, same))
        })
        .collect();
    let n = diffs.len().max(1) as f64;
    ReplayReport {
        steps: commands.len(),
        matched_steps: diffs.len(),
        identical_steps: diffs.iter().filter(|d| d.2).count(),
        mean_speed_difference_m_per_s: diffs.iter().map(|d| d.0).sum::<f64>() / n,
        max_speed_difference_m_per_s: diffs.iter().map(|d| d.0).fold(0.0, f64::max),
        mean_field_difference_t: diffs.iter().map(|d| d.1).sum::<f64>() / n,
        max_field_difference_t: diffs.iter().map(|d| d.1).fold(0.0, f64::max),
        commands,
    }
}
