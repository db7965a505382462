//! A discrete-time plant as a device: each sample period its transition under the held command,
//! and an exact state sensor (full-state feedback studies, discrete models).

use nalgebra::SVector;
use steer_framework::{Actuator, DiscretePlant, IoError, Sensor, Stamped};

/// A [`DiscretePlant`] behind the [`Actuator`] and [`Sensor`] traits: a read applies one
/// transition over `period` under the last command and returns the exact state, stamped
/// `k · period`. Deterministic; `safe_stop` holds a zero command.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_runner::SampledPlant;
/// use steer_framework::{Actuator, Discretized, Rk4, Sensor};
/// use steer_plants::TipNeedle;
/// let plant = Discretized::new(TipNeedle::default(), Rk4);
/// let mut dev = SampledPlant::new(plant, SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
///     SVector::from([455.0]), 0.1)?;
/// dev.command(&SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
/// let r = dev.read()?;
/// assert!((r.t - 0.1).abs() < 1e-15 && (r.value[2] - 1e-4).abs() < 1e-12);
/// # Ok::<(), steer_framework::IoError>(())
/// ```
#[derive(Debug)]
pub struct SampledPlant<P, const NX: usize, const NU: usize, const NP: usize> {
    plant: P,
    params: SVector<f64, NP>,
    state: SVector<f64, NX>,
    command: SVector<f64, NU>,
    period: f64,
    k: u64,
}

impl<P, const NX: usize, const NU: usize, const NP: usize> SampledPlant<P, NX, NU, NP>
where
    P: DiscretePlant<NX, NU, NP>,
{
    /// The plant at `state` with parameters `params`, one transition per `period` (s).
    ///
    /// # Errors
    /// [`IoError::Device`] for a non-positive period or a non-finite state.
    pub fn new(
        plant: P,
        state: SVector<f64, NX>,
        params: SVector<f64, NP>,
        period: f64,
    ) -> Result<Self, IoError> {
        if !(period.is_finite() && period > 0.0) || state.iter().any(|v| !v.is_finite()) {
            return Err(IoError::Device {
                device: "sampled plant".into(),
                message: format!(
                    "needs a positive period (got {period} s) and a finite initial state"
                ),
            });
        }
        Ok(Self {
            plant,
            params,
            state,
            command: SVector::zeros(),
            period,
            k: 0,
        })
    }

    /// The true state.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_runner::SampledPlant;
    /// use steer_framework::{Actuator, Discretized, Rk4, Sensor};
    /// use steer_plants::TipNeedle;
    /// let mut dev = SampledPlant::new(Discretized::new(TipNeedle::default(), Rk4),
    ///     SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), SVector::from([455.0]), 0.1)?;
    /// dev.command(&SVector::from([1e-3, 0.0, 0.0, 0.0]))?;
    /// let r = dev.read()?;
    /// assert_eq!(*dev.state(), r.value); // the exact state, as read
    /// assert!((dev.state()[2] - 1e-4).abs() < 1e-12);
    /// # Ok::<(), steer_framework::IoError>(())
    /// ```
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.state
    }
}

impl<P, const NX: usize, const NU: usize, const NP: usize> Actuator<NU>
    for SampledPlant<P, NX, NU, NP>
where
    P: DiscretePlant<NX, NU, NP>,
{
    fn command(&mut self, u: &SVector<f64, NU>) -> Result<(), IoError> {
        if u.iter().any(|v| !v.is_finite()) {
            return Err(IoError::Refused {
                device: "sampled plant".into(),
                why: format!("non-finite command {:?}", u.as_slice()),
            });
        }
        self.command = *u;
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.command = SVector::zeros();
        Ok(())
    }

    fn name(&self) -> &str {
        "sampled plant"
    }
}

impl<P, const NX: usize, const NU: usize, const NP: usize> Sensor<NX>
    for SampledPlant<P, NX, NU, NP>
where
    P: DiscretePlant<NX, NU, NP>,
{
    fn read(&mut self) -> Result<Stamped<SVector<f64, NX>>, IoError> {
        let t = self.k as f64 * self.period;
        self.state = self
            .plant
            .transition(&self.state, &self.command, &self.params, t, self.period)
            .map_err(|e| IoError::Device {
                device: "sampled plant".into(),
                message: format!("transition at t = {t} s: {e}"),
            })?;
        self.k += 1;
        Ok(Stamped {
            t: self.k as f64 * self.period,
            value: self.state,
        })
    }

    fn name(&self) -> &str {
        "sampled plant"
    }

    fn next_stamp(&self) -> Option<f64> {
        Some((self.k + 1) as f64 * self.period)
    }
}
