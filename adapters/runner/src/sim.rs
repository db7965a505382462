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

/// Per-component command limits of a simulated actuator (`lower ≤ u ≤ upper`); what happens to a
/// command outside them is an [`OutOfLimits`] policy.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// let l = steer_runner::CommandLimits { lower: SVector::<f64, 1>::from([0.0]), upper: SVector::from([1.0]) };
/// assert_eq!(l.upper[0], 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits<const NU: usize> {
    /// Lower bounds.
    pub lower: SVector<f64, NU>,
    /// Upper bounds.
    pub upper: SVector<f64, NU>,
}

/// What a simulated actuator does with a command outside its [`CommandLimits`].
///
/// # Example
/// ```
/// assert_ne!(steer_runner::OutOfLimits::Refuse, steer_runner::OutOfLimits::Saturate);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutOfLimits {
    /// Refuse it with [`IoError::Refused`], as the Actuator contract asks of hardware.
    Refuse,
    /// Clip it to the limits and record the saturation ([`SimulatedPlant::saturations`]).
    Saturate,
}

/// One saturated command: when, what was asked and what was applied.
///
/// # Example
/// ```
/// # use nalgebra::SVector;
/// # use steer_runner::{CommandLimits, OutOfLimits, SimulatedPlant};
/// # use steer_framework::{Actuator, Sensor};
/// # use steer_plants::{PositionCamera, TipNeedle};
/// # let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
/// # let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, 0)?;
/// let limits = CommandLimits { lower: SVector::from([0.0, -0.04, -0.04, -0.04]), upper: SVector::from([5e-3, 0.04, 0.04, 0.04]) };
/// let mut sim = sim.with_limits(limits, OutOfLimits::Saturate);
/// sim.command(&SVector::from([0.0, 0.1, 0.0, 0.0]))?; // 100 mT asked
/// let clipped = sim.saturations()[0];
/// assert_eq!((clipped.asked[1], clipped.applied[1]), (0.1, 0.04));
/// # Ok::<(), steer_framework::IoError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaturatedCommand<const NU: usize> {
    /// Simulation time, s.
    pub t: f64,
    /// The command asked for.
    pub asked: SVector<f64, NU>,
    /// The command applied.
    pub applied: SVector<f64, NU>,
}

/// The old name of [`SaturatedCommand`] (three unrelated types were called `Saturation`).
#[deprecated(note = "renamed `SaturatedCommand`")]
pub type Saturation<const NU: usize> = SaturatedCommand<NU>;

/// The simulated device. The truth advances when the sensor is read (to its next sample time,
/// one sample period after the previous one) and when a command is given at a later time
/// ([`Actuator::command_at`]: the zero-order hold then starts exactly there), so a closed loop
/// run is deterministic for a seed.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_runner::SimulatedPlant;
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
    next_sample: f64,
    period: f64,
    /// Square root of the per-period process noise `Q·Δt` (computed once).
    process_noise_root: Option<SMatrix<f64, NX, NX>>,
    sensor_std: SVector<f64, NY>,
    limits: Option<(CommandLimits<NU>, OutOfLimits)>,
    saturations: Vec<SaturatedCommand<NU>>,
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
            next_sample: 1.0 / rate_hz,
            period: 1.0 / rate_hz,
            process_noise_root: None,
            sensor_std: SVector::zeros(),
            limits: None,
            saturations: Vec::new(),
            stopped: false,
            rng: StdRng::seed_from_u64(seed),
            settings,
        })
    }

    /// Adds process noise: a Gaussian increment of covariance `Q·Δt` (Q per second) per sample
    /// period, drawn through a matrix square root of `Q·Δt`: its Cholesky factor, or for a
    /// semidefinite `Q` the symmetric root from its eigendecomposition (eigenvalues within
    /// rounding of zero, `|λ| ≤ 1e-12 max|λ|`, count as zero).
    ///
    /// # Errors
    /// [`IoError::Device`] for a non-finite, asymmetric or indefinite `Q`, naming its smallest
    /// eigenvalue.
    ///
    /// # Example
    /// A rank-one Q (the two states move together) has no Cholesky factor but a square root:
    /// ```
    /// use nalgebra::{Matrix2, SVector};
    /// use steer_runner::SimulatedPlant;
    /// use steer_plants::{PositionCamera, TipNeedle};
    /// let sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera,
    ///     SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SVector::from([455.0]), 30.0, 0)?;
    /// let mut q = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    /// q.fixed_view_mut::<2, 2>(0, 0).copy_from(&Matrix2::new(1e-6, 1e-6, 1e-6, 1e-6));
    /// assert!(sim.with_process_noise(q).is_ok());
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    pub fn with_process_noise(
        mut self,
        q_per_second: SMatrix<f64, NX, NX>,
    ) -> Result<Self, IoError> {
        self.process_noise_root = Some(matrix_root(&(q_per_second * self.period))?);
        Ok(self)
    }

    /// Adds independent Gaussian sensor noise with these standard deviations.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::SVector;
    /// # use steer_runner::SimulatedPlant;
    /// # use steer_framework::Sensor;
    /// # use steer_plants::{PositionCamera, TipNeedle};
    /// # let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    /// let camera = |seed| SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, seed);
    /// let mut exact = camera(1)?;
    /// let mut noisy = camera(1)?.with_sensor_noise(SVector::from([5e-5, 5e-5, 5e-5])); // σ = 0.05 mm
    /// let (a, b) = (exact.read()?, noisy.read()?);
    /// assert_eq!(a.t, b.t);
    /// let off = (a.value - b.value).norm();
    /// assert!(off > 0.0 && off < 1e-3); // noise of the stated size, nothing else
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    #[must_use]
    pub fn with_sensor_noise(mut self, std: SVector<f64, NY>) -> Self {
        self.sensor_std = std;
        self
    }

    /// Limits the commands: outside them a command is refused or saturated (and recorded),
    /// as `policy` says.
    #[must_use]
    pub fn with_limits(mut self, limits: CommandLimits<NU>, policy: OutOfLimits) -> Self {
        self.limits = Some((limits, policy));
        self
    }

    /// The true state.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::SVector;
    /// # use steer_runner::{CommandLimits, OutOfLimits, SimulatedPlant};
    /// # use steer_framework::{Actuator, Sensor};
    /// # use steer_plants::{PositionCamera, TipNeedle};
    /// # let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    /// # let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, 0)?;
    /// sim.command(&SVector::from([1e-3, 0.0, 0.0, 0.0]))?; // 1 mm/s straight down
    /// sim.read()?;
    /// sim.read()?;                                          // the truth advances frame by frame
    /// assert!(sim.time() > 0.0 && (sim.state()[2] - 1e-3 * sim.time()).abs() < 1e-12);
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.state
    }

    /// The simulation time, s.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::SVector;
    /// # use steer_runner::{CommandLimits, OutOfLimits, SimulatedPlant};
    /// # use steer_framework::{Actuator, Sensor};
    /// # use steer_plants::{PositionCamera, TipNeedle};
    /// # let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    /// # let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, 0)?;
    /// sim.read()?;
    /// let first = sim.time();
    /// sim.read()?;
    /// assert!((sim.time() - first - 1.0 / 30.0).abs() < 1e-12); // one 30 Hz camera period
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    pub fn time(&self) -> f64 {
        self.t
    }

    /// How many commands were saturated to the limits.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::SVector;
    /// # use steer_runner::{CommandLimits, OutOfLimits, SimulatedPlant};
    /// # use steer_framework::{Actuator, Sensor};
    /// # use steer_plants::{PositionCamera, TipNeedle};
    /// # let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    /// let limits = CommandLimits { lower: SVector::from([0.0, -0.04, -0.04, -0.04]), upper: SVector::from([5e-3, 0.04, 0.04, 0.04]) };
    /// let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, 0)?
    ///     .with_limits(limits, OutOfLimits::Saturate);
    /// sim.command(&SVector::from([1e-3, 0.0, 0.0, 0.0]))?; // within the limits
    /// sim.command(&SVector::from([1e-2, 0.0, 0.0, 0.0]))?; // too fast: clipped
    /// assert_eq!(sim.clipped_commands(), 1);
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    pub fn clipped_commands(&self) -> usize {
        self.saturations.len()
    }

    /// Every saturated command, in order.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::{CommandLimits, OutOfLimits, SimulatedPlant};
    /// use steer_framework::Actuator;
    /// use steer_plants::{PositionCamera, TipNeedle};
    /// let limits = CommandLimits { lower: SVector::from([0.0, -0.04, -0.04, -0.04]), upper: SVector::from([5e-3, 0.04, 0.04, 0.04]) };
    /// let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    /// let make = |policy| SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, 0)
    ///     .map(|s| s.with_limits(limits, policy));
    /// let too_fast = SVector::from([1e-2, 0.0, 0.0, 0.0]);
    /// assert!(make(OutOfLimits::Refuse)?.command(&too_fast).is_err());
    /// let mut sim = make(OutOfLimits::Saturate)?;
    /// sim.command(&too_fast)?;
    /// assert_eq!(sim.saturations()[0].applied[0], 5e-3);
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    pub fn saturations(&self) -> &[SaturatedCommand<NU>] {
        &self.saturations
    }

    /// Integrates the truth to `t` under the current command (no noise: that is drawn once per
    /// sample period).
    fn advance_to(&mut self, t: f64) -> Result<(), IoError> {
        if t <= self.t {
            return Ok(());
        }
        let (next, _) = integrate_adaptive(
            AdaptiveMethod::Dop853,
            &self.plant,
            &self.state,
            &self.command,
            &self.params,
            self.t,
            t,
            &self.settings,
        )
        .map_err(|e| device_error(format!("truth integration at t = {} s: {e}", self.t)))?;
        self.state = next;
        self.t = t;
        Ok(())
    }

    /// Whether `safe_stop` was called.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::SVector;
    /// # use steer_runner::{CommandLimits, OutOfLimits, SimulatedPlant};
    /// # use steer_framework::{Actuator, Sensor};
    /// # use steer_plants::{PositionCamera, TipNeedle};
    /// # let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    /// # let mut sim = SimulatedPlant::<_, _, 6, 4, 1, 3>::new(TipNeedle::default(), PositionCamera, x0, SVector::from([455.0]), 30.0, 0)?;
    /// assert!(!sim.is_stopped());
    /// sim.safe_stop()?;
    /// assert!(sim.is_stopped());
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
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
        if let Some((l, policy)) = &self.limits {
            let c = cmd.zip_zip_map(&l.lower, &l.upper, |v, lo, hi| v.clamp(lo, hi));
            if c != cmd {
                if *policy == OutOfLimits::Refuse {
                    return Err(IoError::Refused {
                        device: "simulated plant".into(),
                        why: format!(
                            "command {:?} outside the limits [{:?}, {:?}]",
                            cmd.as_slice(),
                            l.lower.as_slice(),
                            l.upper.as_slice()
                        ),
                    });
                }
                self.saturations.push(SaturatedCommand {
                    t: self.t,
                    asked: cmd,
                    applied: c,
                });
            }
            cmd = c;
        }
        self.command = cmd;
        Ok(())
    }

    fn command_at(&mut self, t: f64, u: &SVector<f64, NU>) -> Result<(), IoError> {
        if self.stopped {
            return self.command(u);
        }
        self.advance_to(t)?;
        self.command(u)
    }

    fn name(&self) -> &str {
        "simulated plant"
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
        let t1 = self.next_sample;
        self.advance_to(t1)?;
        self.next_sample = t1 + self.period;
        if let Some(root) = self.process_noise_root {
            let z = SVector::<f64, NX>::from_fn(|_, _| StandardNormal.sample(&mut self.rng));
            self.state += root * z;
        }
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

    fn name(&self) -> &str {
        "simulated plant"
    }

    fn next_stamp(&self) -> Option<f64> {
        Some(self.next_sample)
    }
}

/// A square root `S Sᵀ = C` of a covariance: Cholesky when it exists, else the symmetric root
/// of a semidefinite `C`; an indefinite or non-finite `C` is an error.
fn matrix_root<const N: usize>(c: &SMatrix<f64, N, N>) -> Result<SMatrix<f64, N, N>, IoError> {
    if c.iter().any(|v| !v.is_finite()) {
        return Err(device_error("process noise Q has non-finite entries"));
    }
    let scale = c.amax();
    if (c - c.transpose()).amax() > 1e-12 * scale {
        return Err(device_error("process noise Q is not symmetric"));
    }
    if let Some(l) = c.cholesky() {
        return Ok(l.l());
    }
    // once per device: the dynamic decomposition avoids the const-dimension bounds
    let eig = nalgebra::DMatrix::from_column_slice(N, N, c.as_slice()).symmetric_eigen();
    let largest = eig.eigenvalues.amax();
    let smallest = eig.eigenvalues.min();
    if smallest < -1e-12 * largest {
        return Err(device_error(format!(
            "process noise Q·Δt is indefinite (smallest eigenvalue {smallest:e})"
        )));
    }
    let roots = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
    let root =
        &eig.eigenvectors * nalgebra::DMatrix::from_diagonal(&roots) * eig.eigenvectors.transpose();
    Ok(SMatrix::from_column_slice(root.as_slice()))
}
