//! A simulated device: the truth of any [`Plant`] integrated by adaptive DOP853 under zero-order
//! hold of the last command, with optional process noise, behind the [`Actuator`] and [`Sensor`]
//! traits, and a noisy sensor sampling it at a fixed rate.

use nalgebra::{SMatrix, SVector};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use steer_framework::{
    Actuator, AdaptiveMethod, AdaptiveSettings, IoError, Measurement, Plant, Sensor, Stamped,
    integrate_adaptive,
};

/// Per-component command limits of a simulated actuator (`lower ≤ u ≤ upper`); commands outside
/// are clipped and counted (a real device would refuse; the simulation reports instead).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// let l = steer_adapters::CommandLimits { lower: SVector::<f64, 1>::from([0.0]), upper: SVector::from([1.0]) };
/// assert_eq!(l.upper[0], 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits<const NU: usize> {
    /// Lower bounds.
    pub lower: SVector<f64, NU>,
    /// Upper bounds.
    pub upper: SVector<f64, NU>,
}

/// The simulated device. Time advances only when the sensor is read (one sample period per
/// reading), so a closed loop run is deterministic for a seed.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_adapters::SimulatedPlant;
/// use steer_framework::{Actuator, Sensor};
/// use steer_plants::{PositionCamera, TipNeedle};
/// let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera,
///     SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SVector::from([455.0]), 30.0, 0)?;
/// sim.command(&SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// let first = sim.read()?; // 1/30 s later, no noise configured
/// assert!((first.t - 1.0 / 30.0).abs() < 1e-12 && (first.value[2] - 1e-3 / 30.0).abs() < 1e-12);
/// # Ok::<(), steer_framework::IoError>(())
/// ```
#[derive(Debug)]
pub struct SimulatedPlant<P, M, const NX: usize, const NU: usize, const NP: usize, const NY: usize>
{
    plant: P,
    sensor: M,
    params: SVector<f64, NP>,
    state: SVector<f64, NX>,
    command: SVector<f64, NU>,
    t: f64,
    period: f64,
    /// Square root of the per-period process noise `Q·Δt` (computed once).
    process_noise_root: Option<SMatrix<f64, NX, NX>>,
    sensor_std: SVector<f64, NY>,
    limits: Option<CommandLimits<NU>>,
    clipped: usize,
    stopped: bool,
    rng: StdRng,
    settings: AdaptiveSettings,
}

fn device_error(message: impl Into<String>) -> IoError {
    IoError::Device {
        device: "simulated plant".into(),
        message: message.into(),
    }
}

impl<P, M, const NX: usize, const NU: usize, const NP: usize, const NY: usize>
    SimulatedPlant<P, M, NX, NU, NP, NY>
where
    P: Plant<NX, NU, NP>,
    M: Measurement<NX, NU, NP, NY>,
{
    /// A device at `state` with the true parameters `params`, sampled at `rate_hz`, seeded.
    ///
    /// # Errors
    /// [`IoError::Device`] for a non-positive rate or a non-finite state.
    ///
    /// # Example
    /// See [`SimulatedPlant`].
    pub fn new(
        plant: P,
        sensor: M,
        state: SVector<f64, NX>,
        params: SVector<f64, NP>,
        rate_hz: f64,
        seed: u64,
    ) -> Result<Self, IoError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) || state.iter().any(|v| !v.is_finite()) {
            return Err(device_error(
                "needs a positive sample rate and a finite initial state",
            ));
        }
        let settings =
            AdaptiveSettings::new(1e-10, 1e-12).map_err(|e| device_error(e.to_string()))?;
        Ok(Self {
            plant,
            sensor,
            params,
            state,
            command: SVector::zeros(),
            t: 0.0,
            period: 1.0 / rate_hz,
            process_noise_root: None,
            sensor_std: SVector::zeros(),
            limits: None,
            clipped: 0,
            stopped: false,
            rng: StdRng::seed_from_u64(seed),
            settings,
        })
    }

    /// Adds process noise: a Gaussian increment of covariance `Q·Δt` (Q per second) per sample
    /// period.
    ///
    /// # Example
    /// See the closed-loop tests.
    #[must_use]
    pub fn with_process_noise(mut self, q_per_second: SMatrix<f64, NX, NX>) -> Self {
        let cov = q_per_second * self.period;
        let root = cov
            .cholesky()
            .map(|c| c.l())
            .unwrap_or_else(|| cov.map(|v| v.max(0.0).sqrt()));
        self.process_noise_root = Some(root);
        self
    }

    /// Adds independent Gaussian sensor noise with these standard deviations.
    ///
    /// # Example
    /// See the closed-loop tests.
    #[must_use]
    pub fn with_sensor_noise(mut self, std: SVector<f64, NY>) -> Self {
        self.sensor_std = std;
        self
    }

    /// Clips commands to `limits` (counted in [`SimulatedPlant::clipped_commands`]).
    ///
    /// # Example
    /// See [`CommandLimits`].
    #[must_use]
    pub fn with_limits(mut self, limits: CommandLimits<NU>) -> Self {
        self.limits = Some(limits);
        self
    }

    /// The true state.
    ///
    /// # Example
    /// See [`SimulatedPlant`].
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.state
    }

    /// The simulation time, s.
    ///
    /// # Example
    /// See [`SimulatedPlant`].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// How many commands were clipped to the limits.
    ///
    /// # Example
    /// See [`SimulatedPlant`].
    pub fn clipped_commands(&self) -> usize {
        self.clipped
    }

    /// Whether `safe_stop` was called.
    ///
    /// # Example
    /// See [`SimulatedPlant`].
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }
}

impl<P, M, const NX: usize, const NU: usize, const NP: usize, const NY: usize> Actuator<NU>
    for SimulatedPlant<P, M, NX, NU, NP, NY>
where
    P: Plant<NX, NU, NP>,
    M: Measurement<NX, NU, NP, NY>,
{
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        if self.stopped {
            return Err(IoError::Refused {
                device: "simulated plant".into(),
                why: "stopped".into(),
            });
        }
        if u.iter().any(|v| !v.is_finite()) {
            return Err(IoError::Refused {
                device: "simulated plant".into(),
                why: format!("non-finite command {u:?}"),
            });
        }
        let mut cmd = *u;
        if let Some(l) = &self.limits {
            let c = cmd.zip_zip_map(&l.lower, &l.upper, |v, lo, hi| v.clamp(lo, hi));
            if c != cmd {
                self.clipped += 1;
            }
            cmd = c;
        }
        self.command = cmd;
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.command = SVector::zeros();
        self.stopped = true;
        Ok(())
    }
}

impl<P, M, const NX: usize, const NU: usize, const NP: usize, const NY: usize> Sensor<NY>
    for SimulatedPlant<P, M, NX, NU, NP, NY>
where
    P: Plant<NX, NU, NP>,
    M: Measurement<NX, NU, NP, NY>,
{
    fn read(&mut self) -> Result<Stamped<SVector<f64, NY>>, IoError> {
        let t1 = self.t + self.period;
        let (next, _) = integrate_adaptive(
            AdaptiveMethod::Dop853,
            &self.plant,
            &self.state,
            &self.command,
            &self.params,
            self.t,
            t1,
            &self.settings,
        )
        .map_err(|e| device_error(format!("truth integration at t = {} s: {e}", self.t)))?;
        self.state = next;
        if let Some(root) = self.process_noise_root {
            let z = SVector::<f64, NX>::from_fn(|_, _| StandardNormal.sample(&mut self.rng));
            self.state += root * z;
        }
        self.t = t1;
        let y = self
            .sensor
            .observe(&self.state, &self.command, &self.params, t1)
            .map_err(|e| device_error(e.to_string()))?;
        let noise = SVector::<f64, NY>::from_fn(|i, _| {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            z * self.sensor_std[i]
        });
        Ok(Stamped {
            t: t1,
            value: y + noise,
        })
    }
}
