//! The thesis's simulation study (§2.5, Table 2.1): EM identification of κ, Q and R of the
//! magnetic needle model from simulated data with an identity measurement.

use std::time::Instant;

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::{Deserialize, Serialize};
use steer_framework::{Discretized, Gaussian, Outcome, Plant, Rk4};
use steer_observers::{
    EmProgress, EmSettings, EstimationProblem, ProcessNoise, SensorModel, StateSpaceModel,
    Structure, identify,
};
use steer_plants::{BicycleNeedle, FullState, MagneticNeedle};

use super::{SensorPlan, StudyError, s_turn, simulate_needle_data};

/// Which needle model EM fits.
///
/// # Example
/// ```
/// use steer_apps::thesis::NeedleModelKind;
/// assert_eq!(NeedleModelKind::Binm.parameter_name(), "inv_length");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NeedleModelKind {
    /// The magnetic needle model (parameter κ, 1/m).
    Mnm,
    /// The bicycle needle model (parameter 1/ℓ, 1/m).
    Binm,
}

impl crate::Named for NeedleModelKind {
    const WHAT: &'static str = "model";
    const ALL: &'static [Self] = &[Self::Mnm, Self::Binm];
    fn name(self) -> &'static str {
        match self {
            Self::Mnm => "mnm",
            Self::Binm => "binm",
        }
    }
    fn description(self) -> &'static str {
        match self {
            Self::Mnm => "The magnetic needle model (parameter κ, 1/m)",
            Self::Binm => "The bicycle needle model (parameter 1/ℓ, 1/m)",
        }
    }
}
crate::names::named_text!(NeedleModelKind);

impl NeedleModelKind {
    /// Name of the model's parameter.
    pub fn parameter_name(self) -> &'static str {
        match self {
            Self::Mnm => "kappa",
            Self::Binm => "inv_length",
        }
    }
}

/// What EM holds per sample of the needle models, bytes (measured: the resident memory of
/// `identify --simulate` grows by 665 B per sample from N = 4×10⁴ to 1.6×10⁵): the simulated
/// data, the time grid, the smoothed trajectory the report keeps and the E-step's smoothed
/// means. The filter's and the smoother's moments (10-state augmented model) are not kept per
/// sample: a long pass is streamed in segments (docs/design/em-memory.md); a short one keeps
/// them within a fixed 64 MiB.
pub const EM_BYTES_PER_SAMPLE: usize = 700;

/// Most samples an EM run takes (about 7 GB at [`EM_BYTES_PER_SAMPLE`]).
pub const MAX_EM_SAMPLES: usize = 10_000_000;

/// Configuration of one Table 2.1 run; defaults are the thesis's defaults.
///
/// # Example
/// ```
/// let c = steer_apps::thesis::Table21Settings::default();
/// assert_eq!((c.kappa_true, c.kappa_guess, c.samples), (10.0, 15.0, 100));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table21Settings {
    /// True κ, 1/m (thesis default 10, range 10–1000).
    pub kappa_true: f64,
    /// Initial guess of κ (thesis 15).
    pub kappa_guess: f64,
    /// True process noise on the 9 states, per second (thesis 5e-7; 0 on κ).
    pub q_true: f64,
    /// True measurement noise variance (thesis: equal to `q_true`).
    pub r_true: f64,
    /// `Q_guess / Q_true` (thesis 0.1).
    pub q_guess_factor: f64,
    /// `R_guess / R_true` (thesis 10).
    pub r_guess_factor: f64,
    /// Number of samples N over the insertion (thesis 100, range 100–2000).
    pub samples: usize,
    /// Insertion duration, s (thesis 27).
    pub duration: f64,
    /// Insertion speed, m/s (thesis 2 mm/s).
    pub speed: f64,
    /// Peak field rate of the S-turn, rad/s.
    pub omega_peak: f64,
    /// Random seed of the simulated data.
    pub seed: u64,
    /// EM iteration limit (thesis 100).
    pub max_iterations: usize,
    /// EM tolerance (relative change of κ, Q, R).
    pub tolerance: f64,
    /// E-step IEKS: stop when x₀ moves less than this many prior standard deviations.
    pub ieks_tolerance: f64,
    /// E-step IEKS: at most this many EKS passes per EM iteration (1 = plain EM).
    pub ieks_max_passes: usize,
}

impl Default for Table21Settings {
    fn default() -> Self {
        Self {
            kappa_true: 10.0,
            kappa_guess: 15.0,
            q_true: 5e-7,
            r_true: 5e-7,
            q_guess_factor: 0.1,
            r_guess_factor: 10.0,
            samples: 100,
            duration: 27.0,
            speed: 0.002,
            omega_peak: 0.25,
            seed: 1,
            max_iterations: 100,
            tolerance: 1e-3,
            ieks_tolerance: 1e-2,
            ieks_max_passes: 20,
        }
    }
}

/// Outcome of one run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table21Report {
    /// The configuration.
    pub config: Table21Settings,
    /// Which model was fitted.
    pub model: NeedleModelKind,
    /// Identified parameter (κ or 1/ℓ), 1/m.
    pub parameter: f64,
    /// `|κ̂ − κ| / κ` in percent (against κ_true, for either model).
    pub parameter_error_percent: f64,
    /// Identified Q (per second), 9×9, rows.
    pub q_matrix: Vec<Vec<f64>>,
    /// `tr(Q)/3` of the p, h and B blocks.
    pub q_block_traces: Vec<f64>,
    /// Identified R, 9×9, rows.
    pub r_matrix: Vec<Vec<f64>>,
    /// `tr(R)/3` of the p, h and B blocks.
    pub r_block_traces: Vec<f64>,
    /// Identified scalar Q (per second): tr(Q)/9.
    pub q: f64,
    /// Identified scalar R: tr(R)/9.
    pub r: f64,
    /// `|Q̂ − Q| / Q` in percent.
    pub q_error_percent: f64,
    /// `|R̂ − R| / R` in percent.
    pub r_error_percent: f64,
    /// Total (Q, R) error: the sum of the two, percent.
    pub total_qr_error_percent: f64,
    /// RMS over samples of the 3-D distance between smoothed and true positions, mm.
    pub rms_position_error_mm: f64,
    /// The same for the raw position measurements, mm (for scale).
    pub rms_measurement_error_mm: f64,
    /// EM status.
    pub status: Outcome,
    /// EM iterations run.
    pub iterations: usize,
    /// Log-likelihood per iteration.
    pub log_likelihood: Vec<f64>,
    /// Parameter per iteration.
    pub parameter_history: Vec<f64>,
    /// EKS passes of each iteration's E-step.
    pub ieks_passes: Vec<usize>,
    /// Wall time of the EM run (data simulation excluded), s.
    pub em_wall_seconds: f64,
}

impl Table21Report {
    /// `needle identify --simulate --json`'s object: the report's fields (checked finite) and
    /// `wall_seconds`, EM's wall time.
    ///
    /// # Errors
    /// As [`super::report_json`].
    ///
    /// # Example
    /// ```no_run
    /// let r = steer_apps::thesis::run_table21(&Default::default(), steer_apps::thesis::NeedleModelKind::Mnm)?;
    /// assert!(r.to_json()?["wall_seconds"].as_f64().is_some());
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn to_json(&self) -> Result<serde_json::Value, StudyError> {
        let mut value = super::report_json(self)?;
        value["rms_position_error_mm"] = serde_json::json!(self.rms_position_error_mm);
        value["wall_seconds"] = serde_json::json!(self.em_wall_seconds);
        Ok(value)
    }
}

fn rms_position_mm(a: &[SVector<f64, 9>], b: &[SVector<f64, 9>]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    let ss: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x.fixed_rows::<3>(0) - y.fixed_rows::<3>(0)).norm_squared())
        .sum();
    (ss / n as f64).sqrt() * 1e3
}

/// Simulates the study's data and runs EM with the chosen model.
///
/// # Errors
/// [`StudyError`] for an invalid configuration or a failed simulation; EM failures are reported
/// in [`Table21Report::status`].
///
/// # Example
/// ```no_run
/// let report = steer_apps::thesis::run_table21(&Default::default(), steer_apps::thesis::NeedleModelKind::Mnm)?;
/// assert!(report.parameter_error_percent < 1.0);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_table21(
    cfg: &Table21Settings,
    model: NeedleModelKind,
) -> Result<Table21Report, StudyError> {
    run_table21_with_progress(cfg, model, &EmProgress::default())
}

/// [`run_table21`], with `progress` called after every EM iteration.
///
/// # Errors
/// As [`run_table21`].
///
/// # Example
/// ```no_run
/// use steer_apps::thesis::{run_table21_with_progress, NeedleModelKind};
/// let progress = steer_observers::EmProgress::new(|k, it| eprintln!("iteration {k}: log-likelihood {}", it.log_likelihood));
/// let report = run_table21_with_progress(&Default::default(), NeedleModelKind::Mnm, &progress)?;
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_table21_with_progress(
    cfg: &Table21Settings,
    model: NeedleModelKind,
    progress: &EmProgress,
) -> Result<Table21Report, StudyError> {
    if cfg.samples < 3 {
        return Err(StudyError::Config(format!(
            "need at least 3 samples, got {}",
            cfg.samples
        )));
    }
    if cfg.samples > MAX_EM_SAMPLES {
        return Err(StudyError::Config(format!(
            "{} samples: at most {MAX_EM_SAMPLES} (EM holds about {EM_BYTES_PER_SAMPLE} bytes per sample, docs/design/em-memory.md)",
            cfg.samples,
        )));
    }
    for (name, v) in [
        ("kappa_true", cfg.kappa_true),
        ("kappa_guess", cfg.kappa_guess),
        ("q_true", cfg.q_true),
        ("r_true", cfg.r_true),
        ("q_guess_factor", cfg.q_guess_factor),
        ("r_guess_factor", cfg.r_guess_factor),
        ("duration", cfg.duration),
        ("speed", cfg.speed),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(StudyError::Config(format!(
                "{name} must be finite and > 0, got {v}"
            )));
        }
    }
    // a first guess 10⁶ times off is no guess: EM "converged" from 1e308 × R at R = 1.6e299
    for (name, v) in [
        ("q_guess_factor", cfg.q_guess_factor),
        ("r_guess_factor", cfg.r_guess_factor),
    ] {
        if !(1e-6..=1e6).contains(&v) {
            return Err(StudyError::Config(format!(
                "{name} = {v} must lie in [1e-6, 1e6]"
            )));
        }
    }
    let dt = cfg.duration / (cfg.samples - 1) as f64;
    let inputs = s_turn(cfg.speed, cfg.duration, dt, cfg.omega_peak)?;
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
    let q_true = SMatrix::<f64, 9, 9>::identity() * cfg.q_true;
    let sensor = SensorPlan::FullState {
        every: 1,
        variance: cfg.r_true,
    };
    let data = simulate_needle_data(
        &x0,
        cfg.kappa_true,
        &inputs,
        dt,
        cfg.samples,
        &q_true,
        &[sensor],
        cfg.seed,
    )?;
    let start = Instant::now();
    let fitted = match model {
        NeedleModelKind::Mnm => fit(MagneticNeedle::default(), cfg, &data, progress)?,
        NeedleModelKind::Binm => fit(BicycleNeedle::default(), cfg, &data, progress)?,
    };
    let em_wall_seconds = start.elapsed().as_secs_f64();
    let measured: Vec<SVector<f64, 9>> = data
        .log
        .records()
        .iter()
        .map(|r| SVector::from_iterator(r.value.iter().copied()))
        .collect();
    let q_hat = fitted.q.trace() / 9.0;
    let r_hat = fitted
        .r
        .first()
        .map_or(f64::NAN, |(_, m)| m.trace() / m.nrows() as f64);
    let (qe, re) = (
        100.0 * (q_hat - cfg.q_true).abs() / cfg.q_true,
        100.0 * (r_hat - cfg.r_true).abs() / cfg.r_true,
    );
    let q_rows: Vec<Vec<f64>> = (0..9)
        .map(|i| (0..9).map(|j| fitted.q[(i, j)]).collect())
        .collect();
    let r_mat = fitted
        .r
        .first()
        .map(|(_, m)| m.clone())
        .unwrap_or_else(|| DMatrix::zeros(9, 9));
    let r_rows: Vec<Vec<f64>> = (0..r_mat.nrows())
        .map(|i| (0..r_mat.ncols()).map(|j| r_mat[(i, j)]).collect())
        .collect();
    let blocks = |d: &dyn Fn(usize) -> f64| {
        (0..3)
            .map(|b| (0..3).map(|i| d(3 * b + i)).sum::<f64>() / 3.0)
            .collect::<Vec<f64>>()
    };
    let q_block_traces = blocks(&|i| fitted.q[(i, i)]);
    let r_block_traces = blocks(&|i| {
        if i < r_mat.nrows() {
            r_mat[(i, i)]
        } else {
            f64::NAN
        }
    });
    let estimates = [fitted.params[0], q_hat, r_hat];
    if estimates.iter().any(|v| !v.is_finite())
        || fitted.q.iter().any(|v| !v.is_finite())
        || fitted
            .r
            .iter()
            .any(|(_, m)| m.iter().any(|v| !v.is_finite()))
    {
        // a report with `null` estimates would read as a result
        return Err(StudyError::Config(format!(
            "EM ended with non-finite estimates (parameter {}, Q {q_hat:e}, R {r_hat:e}; status {:?}): \
             the guesses are too far from the data",
            fitted.params[0], fitted.outcome
        )));
    }
    Ok(Table21Report {
        config: *cfg,
        q_matrix: q_rows,
        q_block_traces,
        r_matrix: r_rows,
        r_block_traces,
        model,
        parameter: fitted.params[0],
        parameter_error_percent: 100.0 * (fitted.params[0] - cfg.kappa_true).abs() / cfg.kappa_true,
        q: q_hat,
        r: r_hat,
        q_error_percent: qe,
        r_error_percent: re,
        total_qr_error_percent: qe + re,
        rms_position_error_mm: rms_position_mm(&fitted.smoothed_states, &data.truth.states),
        rms_measurement_error_mm: rms_position_mm(&measured, &data.truth.states),
        iterations: fitted.history.len(),
        log_likelihood: fitted.history.iter().map(|h| h.log_likelihood).collect(),
        parameter_history: fitted.history.iter().map(|h| h.params[0]).collect(),
        ieks_passes: fitted.history.iter().map(|h| h.ieks_passes).collect(),
        status: fitted.outcome,
        em_wall_seconds,
    })
}

fn fit<P>(
    plant: P,
    cfg: &Table21Settings,
    data: &super::NeedleData,
    progress: &EmProgress,
) -> Result<steer_observers::EmResult<9, 1>, StudyError>
where
    P: Plant<9, 4, 1> + Copy + Send + Sync + 'static,
{
    let r_guess = cfg.r_true * cfg.r_guess_factor;
    let q_guess = cfg.q_true * cfg.q_guess_factor;
    let model = StateSpaceModel::new(
        Discretized::new(plant, Rk4),
        SVector::from([cfg.kappa_guess]),
        ProcessNoise::PerSecond(SMatrix::<f64, 9, 9>::identity() * q_guess),
    )?
    .with_sensor(
        SensorModel::<_, 9>::new("state", FullState::new(MagneticNeedle::default().states())),
        DMatrix::identity(9, 9) * r_guess,
    )?;
    // prior: the first measurement, with the guessed measurement noise; κ: 100 % uncertain
    let y0 = data
        .log
        .records()
        .first()
        .map(|r| SVector::<f64, 9>::from_iterator(r.value.iter().copied()))
        .ok_or_else(|| StudyError::Config("no measurements".into()))?;
    let prior =
        Gaussian::new(y0, SMatrix::<f64, 9, 9>::identity() * r_guess).map_err(|source| {
            steer_observers::EstimationError::Covariance {
                what: "prior",
                source,
            }
        })?;
    let parameter_cov = SMatrix::<f64, 1, 1>::new(cfg.kappa_guess * cfg.kappa_guess);
    let settings = EmSettings {
        max_iterations: cfg.max_iterations,
        tolerance: cfg.tolerance,
        q_structure: Structure::Scalar,
        r_structure: Structure::Scalar,
        initial_condition: steer_observers::InitialConditionSettings {
            tolerance: cfg.ieks_tolerance,
            max_passes: cfg.ieks_max_passes.max(1),
        },
        progress: progress.clone(),
        ..EmSettings::default()
    };
    let problem = EstimationProblem::new(&model, prior, 0.0, &data.inputs, &data.log)?
        .with_parameter_prior(parameter_cov)?;
    Ok(identify(&problem, &settings)?)
}
