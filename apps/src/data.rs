//! Simulated needle data: truth by adaptive DOP853 with process noise added at every model step,
//! and noisy measurements from several sensors at their own rates.

use nalgebra::{DMatrix, SMatrix, SVector};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
use steer_framework::{
    AdaptiveMethod, AdaptiveSettings, InputSchedule, Measurement, Plant, Trajectory,
    integrate_adaptive,
};
use steer_plants::{FieldSensor, FullState, MagneticNeedle, PositionCameraXY};

use super::StudyError;

/// Which sensors to simulate, how often (every `k`-th model step) and with what noise.
///
/// # Example
/// ```
/// use steer_apps::thesis::SensorPlan;
/// let plan = SensorPlan::FullState { every: 1, variance: 5e-7 };
/// assert!(matches!(plan, SensorPlan::FullState { .. }));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorPlan {
    /// `y = x` (all 9 states), variance per component; sensor name `state`.
    FullState {
        /// Every k-th step.
        every: usize,
        /// Noise variance.
        variance: f64,
    },
    /// Overhead camera `[p_x, p_y]` (m), sensor name `camera`.
    CameraXY {
        /// Every k-th step.
        every: usize,
        /// Noise variance, m².
        variance: f64,
    },
    /// Field direction `B`, sensor name `field`.
    Field {
        /// Every k-th step.
        every: usize,
        /// Noise variance.
        variance: f64,
    },
}

impl SensorPlan {
    /// The sensor's name in logs and models.
    ///
    /// # Example
    /// ```
    /// assert_eq!(steer_apps::thesis::SensorPlan::Field { every: 1, variance: 1e-12 }.name(), "field");
    /// ```
    pub fn name(&self) -> &'static str {
        match self {
            Self::FullState { .. } => "state",
            Self::CameraXY { .. } => "camera",
            Self::Field { .. } => "field",
        }
    }

    fn every(&self) -> usize {
        match self {
            Self::FullState { every, .. }
            | Self::CameraXY { every, .. }
            | Self::Field { every, .. } => *every,
        }
    }

    fn variance(&self) -> f64 {
        match self {
            Self::FullState { variance, .. }
            | Self::CameraXY { variance, .. }
            | Self::Field { variance, .. } => *variance,
        }
    }

    fn observe(&self, x: &SVector<f64, 9>) -> Result<Vec<f64>, StudyError> {
        let (u, p) = (SVector::<f64, 4>::zeros(), SVector::<f64, 1>::zeros());
        Ok(match self {
            Self::FullState { .. } => Measurement::<9, 4, 1, 9>::observe(
                &FullState::new(MagneticNeedle::default().states()),
                x,
                &u,
                &p,
                0.0,
            )?
            .iter()
            .copied()
            .collect(),
            Self::CameraXY { .. } => {
                Measurement::<9, 4, 1, 2>::observe(&PositionCameraXY, x, &u, &p, 0.0)?
                    .iter()
                    .copied()
                    .collect()
            }
            Self::Field { .. } => Measurement::<9, 4, 1, 3>::observe(&FieldSensor, x, &u, &p, 0.0)?
                .iter()
                .copied()
                .collect(),
        })
    }

    /// The channel description of this sensor.
    ///
    /// # Example
    /// ```
    /// let c = steer_apps::thesis::SensorPlan::CameraXY { every: 3, variance: 2.7e-9 }.channel();
    /// assert_eq!(c.outputs[1].name, "py");
    /// ```
    pub fn channel(&self) -> SensorChannel {
        match self {
            Self::FullState { .. } => {
                SensorChannel::new("state", &MagneticNeedle::default().states())
            }
            Self::CameraXY { .. } => SensorChannel::new(
                "camera",
                &Measurement::<9, 4, 1, 2>::outputs(&PositionCameraXY),
            ),
            Self::Field { .. } => {
                SensorChannel::new("field", &Measurement::<9, 4, 1, 3>::outputs(&FieldSensor))
            }
        }
    }

    /// The noise covariance `variance · I`.
    ///
    /// # Example
    /// ```
    /// let r = steer_apps::thesis::SensorPlan::Field { every: 1, variance: 2.0 }.covariance();
    /// assert_eq!(r.nrows(), 3);
    /// ```
    pub fn covariance(&self) -> DMatrix<f64> {
        let n = self.channel().dimension();
        DMatrix::identity(n, n) * self.variance()
    }
}

/// Simulated data: the truth at every model step and the measurement log.
#[derive(Debug, Clone)]
pub struct NeedleData {
    /// True states at the model steps.
    pub truth: Trajectory<9>,
    /// The inputs (zero-order hold).
    pub inputs: InputSchedule<4>,
    /// Measurements of every planned sensor.
    pub log: MeasurementLog,
}

/// The largest κ the needle studies take (the thesis's needles have about 10).
pub const MAX_KAPPA: f64 = 1000.0;

/// Simulates the magnetic needle model: `x(n+1) = Φ(x(n), u(n)) + w(n)`, `w ~ N(0, Q·Δt)` (Q per
/// second), Φ the adaptive DOP853 flow over one model step `dt`; then every sensor samples the
/// truth on its every-k-th step with Gaussian noise. Seeded: equal seeds give equal data.
///
/// # Errors
/// [`StudyError`] for invalid settings or a failed integration.
///
/// # Example
/// ```
/// use nalgebra::{SMatrix, SVector};
/// use steer_apps::thesis::{s_turn, simulate_needle_data, SensorPlan};
/// let u = s_turn(0.002, 27.0, 0.27, 0.25)?;
/// let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0]);
/// let q = SMatrix::<f64, 9, 9>::identity() * 5e-7;
/// let d = simulate_needle_data(&x0, 10.0, &u, 0.27, 100, &q, &[SensorPlan::FullState { every: 1, variance: 5e-7 }], 0)?;
/// assert_eq!(d.truth.len(), 100);
/// assert_eq!(d.log.records().len(), 100);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn simulate_needle_data(
    x0: &SVector<f64, 9>,
    kappa: f64,
    inputs: &InputSchedule<4>,
    dt: f64,
    steps: usize,
    q_per_second: &SMatrix<f64, 9, 9>,
    sensors: &[SensorPlan],
    seed: u64,
) -> Result<NeedleData, StudyError> {
    if steps < 2 || !(dt.is_finite() && dt > 0.0) {
        return Err(StudyError::Config(format!(
            "need ≥ 2 steps of positive length, got {steps} × {dt} s"
        )));
    }
    // κ is the needle's magnetic gain: a negative or zero one is no needle of Eq. 2.5
    if !(kappa.is_finite() && kappa > 0.0 && kappa <= MAX_KAPPA) {
        return Err(StudyError::Config(format!(
            "kappa = {kappa} must be finite, positive and at most {MAX_KAPPA} (the thesis's needles have about 10)"
        )));
    }
    if sensors
        .iter()
        .any(|s| s.every() == 0 || !(s.variance().is_finite() && s.variance() >= 0.0))
    {
        return Err(StudyError::Config(
            "sensor periods must be ≥ 1 step and variances ≥ 0".into(),
        ));
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let q_root = match (q_per_second * dt).cholesky() {
        Some(c) => c.l(),
        None => {
            // semidefinite Q (e.g. zero on some states): eigen square root
            let e = nalgebra::DMatrix::from_column_slice(9, 9, (q_per_second * dt).as_slice())
                .symmetric_eigen();
            let root =
                &e.eigenvectors * DMatrix::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0).sqrt()));
            SMatrix::<f64, 9, 9>::from_column_slice(root.as_slice())
        }
    };
    let plant = MagneticNeedle::default();
    let p = SVector::from([kappa]);
    let settings = AdaptiveSettings::new(1e-10, 1e-13)?;
    let mut truth = Trajectory::new();
    let mut log = MeasurementLog::new(sensors.iter().map(SensorPlan::channel).collect())?;
    let mut x = *x0;
    for n in 0..steps {
        let t = n as f64 * dt;
        truth.push(t, x)?;
        for (j, s) in sensors.iter().enumerate() {
            if n % s.every() == 0 {
                let sd = s.variance().sqrt();
                let y: Vec<f64> = s
                    .observe(&x)?
                    .into_iter()
                    .map(|v| {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        v + sd * z
                    })
                    .collect();
                log.push(t, j, y)?;
            }
        }
        if n + 1 < steps {
            let u = inputs.at(t)?;
            let (next, _) = integrate_adaptive(
                AdaptiveMethod::Dop853,
                &plant,
                &x,
                &u,
                &p,
                t,
                t + dt,
                &settings,
            )?;
            let z = SVector::<f64, 9>::from_fn(|_, _| StandardNormal.sample(&mut rng));
            x = next + q_root * z;
        }
    }
    Ok(NeedleData {
        truth,
        inputs: inputs.clone(),
        log,
    })
}
