//! The thesis's Table 3.2 in simulation: the circle at maximum curvature, the S-turn and the
//! straight line with an initial offset, each tracked with noise and saturation through the EKF
//! over several seeds, next to the thesis's hardware numbers.

use rayon::prelude::*;
use serde::Serialize;

use super::{StudyError, TrackReport, TrackSettings, TrackTrajectory, run_track};

/// Configuration of [`run_table32`].
///
/// # Example
/// ```
/// let c = steer_apps::thesis::Table32Settings::default();
/// assert_eq!((c.seeds, c.process_noise_scale), (10, 0.05));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Table32Settings {
    /// Seeds 1 ..= `seeds` per scenario.
    pub seeds: u64,
    /// Scale of the Table 2.2 process noise (0.05 reproduces the thesis's noisy cube,
    /// docs/decisions/0007).
    pub process_noise_scale: f64,
}

impl Default for Table32Settings {
    fn default() -> Self {
        Self {
            seeds: 10,
            process_noise_scale: 0.05,
        }
    }
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanSd {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
}

impl MeanSd {
    /// Of `values` (NaN mean when empty).
    ///
    /// # Example
    /// ```
    /// let m = steer_apps::thesis::MeanSd::of(&[1.0, 3.0]);
    /// assert!((m.mean - 2.0).abs() < 1e-15 && (m.sd - 2f64.sqrt()).abs() < 1e-15);
    /// ```
    pub fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let sd = if values.len() > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Self { mean, sd }
    }
}

/// One row of the table: a scenario over the seeds against the thesis.
#[derive(Debug, Clone, Serialize)]
pub struct Table32Row {
    /// Scenario.
    pub trajectory: TrackTrajectory,
    /// The thesis's avg / final / max error after convergence, mm.
    pub thesis_mm: [f64; 3],
    /// Average error after convergence (first below 1 mm), mm.
    pub avg_mm: MeanSd,
    /// Final error, mm.
    pub final_mm: MeanSd,
    /// Largest error after convergence, mm.
    pub max_mm: MeanSd,
    /// `avg_mm.mean` minus the thesis's average, mm.
    pub avg_difference_mm: f64,
    /// Mean distance of the EKF's estimate from the true tip, mm (the estimator's share).
    pub estimation_mm: MeanSd,
    /// Share of control steps with a clipped command.
    pub clipped_share: MeanSd,
    /// How far the path goes toward the curvature bound (1 = at it).
    pub curvature_use: f64,
    /// The largest wire-to-tip angle along the path, degrees.
    pub wire_angle_deg: f64,
    /// Seeds that never converged below 1 mm (left out of the means).
    pub never_converged: usize,
    /// Every run, seed 1 first (for plots; not written to JSON).
    #[serde(skip)]
    pub runs: Vec<TrackReport>,
}

/// Outcome of [`run_table32`].
#[derive(Debug, Clone, Serialize)]
pub struct Table32Report {
    /// Configuration.
    pub config: Table32Settings,
    /// Circle, S-turn, straight offset.
    pub rows: Vec<Table32Row>,
    /// Mean of the three averages, mm (thesis 0.52).
    pub mean_of_averages_mm: f64,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// The thesis's Table 3.2 (avg / final / max after convergence, mm).
const THESIS: [(TrackTrajectory, [f64; 3]); 3] = [
    (TrackTrajectory::Circle, [0.56, 0.61, 1.52]),
    (TrackTrajectory::STurn, [0.57, 1.18, 2.07]),
    (TrackTrajectory::StraightOffset, [0.44, 0.24, 0.957]),
];

/// Runs the three scenarios with noise and saturation over the seeds (in parallel).
///
/// # Errors
/// [`StudyError`] from any run (every scenario is feasible; see [`crate::needle::track_limits`]).
///
/// # Example
/// ```no_run
/// let r = steer_apps::thesis::run_table32(&steer_apps::thesis::Table32Settings::default())?;
/// assert_eq!(r.rows.len(), 3);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_table32(cfg: &Table32Settings) -> Result<Table32Report, StudyError> {
    if cfg.seeds == 0 {
        return Err(StudyError::Config("at least one seed".into()));
    }
    let started = std::time::Instant::now();
    let mut rows = Vec::with_capacity(THESIS.len());
    for (trajectory, thesis_mm) in THESIS {
        let runs: Vec<TrackReport> = (1..=cfg.seeds)
            .into_par_iter()
            .map(|seed| {
                run_track(&TrackSettings {
                    noise: true,
                    saturate: true,
                    seed,
                    process_noise_scale: cfg.process_noise_scale,
                    ..TrackSettings::new(trajectory)
                })
            })
            .collect::<Result<_, _>>()?;
        let converged: Vec<&TrackReport> = runs
            .iter()
            .filter(|r| r.converged_avg_error_mm.is_some())
            .collect();
        let pick = |f: &dyn Fn(&TrackReport) -> Option<f64>| {
            MeanSd::of(&converged.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
        };
        let avg_mm = pick(&|r| r.converged_avg_error_mm);
        let feasibility = runs.first().map(|r| r.feasibility);
        rows.push(Table32Row {
            trajectory,
            thesis_mm,
            avg_difference_mm: avg_mm.mean - thesis_mm[0],
            avg_mm,
            final_mm: pick(&|r| Some(r.final_error_mm)),
            max_mm: pick(&|r| r.max_error_mm),
            estimation_mm: MeanSd::of(
                &runs
                    .iter()
                    .map(|r| r.estimation_error_mm)
                    .collect::<Vec<_>>(),
            ),
            clipped_share: MeanSd::of(
                &runs
                    .iter()
                    .map(|r| r.clipped_commands as f64 / r.control_steps.max(1) as f64)
                    .collect::<Vec<_>>(),
            ),
            curvature_use: feasibility.map_or(f64::NAN, |f| f.curvature.ratio),
            wire_angle_deg: feasibility.map_or(f64::NAN, |f| f.wire_angle.value),
            never_converged: runs.len() - converged.len(),
            runs,
        });
    }
    let mean_of_averages_mm = rows.iter().map(|r| r.avg_mm.mean).sum::<f64>() / rows.len() as f64;
    Ok(Table32Report {
        config: *cfg,
        rows,
        mean_of_averages_mm,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}
