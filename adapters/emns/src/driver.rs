//! Coil drivers (docs/decisions/0012-emns-actuation.md): the [`CurrentDriver`] trait a rig's amplifier
//! adapter implements, and [`SimulatedDriver`], coils with first-order L/R dynamics behind
//! voltage amplifiers (slew and saturation) and I²R heating with an over-temperature trip.

use serde::Serialize;

/// A failure of a coil driver.
///
/// # Example
/// ```
/// let e = steer_emns::DriverError::OverTemperature { coil: 2, temperature_c: 91.0, limit_c: 90.0 };
/// assert!(e.to_string().contains("coil 2"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    /// A setpoint beyond a coil's current limit, or of the wrong length.
    #[error("current setpoint refused: {0}")]
    Refused(String),
    /// The driver is disabled (after `disable`, a safe stop or a trip).
    #[error("the driver is disabled")]
    Disabled,
    /// A coil overheated; the driver disabled itself and its currents decay to zero.
    #[error("coil {coil} reached {temperature_c:.1} °C (limit {limit_c:.1} °C): driver tripped")]
    OverTemperature {
        /// The coil.
        coil: usize,
        /// Its temperature, °C.
        temperature_c: f64,
        /// The limit, °C.
        limit_c: f64,
    },
}

/// What a rig's current amplifiers do for steer.
pub trait CurrentDriver {
    /// Number of coils.
    fn coils(&self) -> usize;
    /// Sets the current setpoints, A (one per coil).
    ///
    /// # Errors
    /// [`DriverError::Refused`] beyond a limit, [`DriverError::Disabled`] when disabled, or the
    /// trip that happened since the last call.
    fn set_currents(&mut self, currents: &[f64]) -> Result<(), DriverError>;
    /// The currents the coils carry now, A.
    fn measured_currents(&self) -> Vec<f64>;
    /// Enables the amplifiers.
    fn enable(&mut self);
    /// Disables the amplifiers (the coils' currents decay).
    fn disable(&mut self);
    /// Ramps every setpoint to zero within [`Self::stop_time_s`], then disables.
    fn safe_stop(&mut self);
    /// The time a safe stop takes, s.
    fn stop_time_s(&self) -> f64;
}

/// One coil and its amplifier.
///
/// # Example
/// ```
/// let c = steer_emns::CoilModel::default();
/// assert!((c.time_constant_s() - 0.05).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CoilModel {
    /// Resistance, Ω.
    pub resistance_ohm: f64,
    /// Inductance, H.
    pub inductance_h: f64,
    /// Amplifier's largest output voltage, V.
    pub max_voltage_v: f64,
    /// Largest current setpoint, A.
    pub max_current_a: f64,
    /// Largest rate of the setpoint, A/s.
    pub slew_a_per_s: f64,
    /// Heat capacity, J/K.
    pub heat_capacity_j_per_k: f64,
    /// Thermal resistance to ambient, K/W.
    pub thermal_resistance_k_per_w: f64,
    /// Ambient temperature, °C.
    pub ambient_c: f64,
    /// Trip temperature, °C.
    pub max_temperature_c: f64,
}

impl Default for CoilModel {
    /// A cored coil of 1 Ω and 50 mH (τ = 50 ms), 48 V, 20 A, 1 kA/s, 2 kJ/K and 0.2 K/W
    /// (thermal time constant 400 s), trip at 90 °C.
    fn default() -> Self {
        Self {
            resistance_ohm: 1.0,
            inductance_h: 0.05,
            max_voltage_v: 48.0,
            max_current_a: 20.0,
            slew_a_per_s: 1000.0,
            heat_capacity_j_per_k: 2000.0,
            thermal_resistance_k_per_w: 0.2,
            ambient_c: 25.0,
            max_temperature_c: 90.0,
        }
    }
}

impl CoilModel {
    /// `L/R`, s.
    pub fn time_constant_s(&self) -> f64 {
        self.inductance_h / self.resistance_ohm
    }
}

/// Simulated coils: per coil `L dI/dt = V − R I` with the amplifier driving
/// `V = clamp(R I_set, ±V_max)` from a setpoint that moves at most `slew` toward the command;
/// `C dT/dt = R I² − (T − T_amb)/R_th`, tripping (disable, currents decay) above the limit.
/// Within each internal step (≤ τ/20) the voltage is constant and the current exact.
///
/// # Example
/// ```
/// use steer_emns::{CoilModel, CurrentDriver, SimulatedDriver};
/// let mut d = SimulatedDriver::new(vec![CoilModel { slew_a_per_s: 1e9, ..CoilModel::default() }; 2], 0.5);
/// d.enable();
/// d.set_currents(&[1.0, -2.0])?;
/// d.advance(0.05); // one time constant: 1 − e⁻¹ of the step
/// let i = d.measured_currents();
/// assert!((i[0] - (1.0 - (-1f64).exp())).abs() < 1e-6);
/// # Ok::<(), steer_emns::DriverError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedDriver {
    coils: Vec<CoilModel>,
    commanded: Vec<f64>,
    setpoints: Vec<f64>,
    currents: Vec<f64>,
    temperatures_c: Vec<f64>,
    enabled: bool,
    stopping: Option<Vec<f64>>,
    stop_time_s: f64,
    tripped: Option<DriverError>,
    time_s: f64,
}

impl SimulatedDriver {
    /// Coils at ambient temperature, no current, disabled; a safe stop takes `stop_time_s`.
    pub fn new(coils: Vec<CoilModel>, stop_time_s: f64) -> Self {
        let n = coils.len();
        Self {
            temperatures_c: coils.iter().map(|c| c.ambient_c).collect(),
            coils,
            commanded: vec![0.0; n],
            setpoints: vec![0.0; n],
            currents: vec![0.0; n],
            enabled: false,
            stopping: None,
            stop_time_s,
            tripped: None,
            time_s: 0.0,
        }
    }

    /// Coil temperatures, °C.
    ///
    /// # Example
    /// ```
    /// use steer_emns::{CoilModel, CurrentDriver, SimulatedDriver};
    /// let mut d = SimulatedDriver::new(vec![CoilModel::default()], 0.5);
    /// let ambient = d.temperatures_c()[0];
    /// d.enable();
    /// d.set_currents(&[10.0])?;
    /// d.advance(1.0); // 10 A for a second warms the coil
    /// assert!(d.temperatures_c()[0] > ambient);
    /// # Ok::<(), steer_emns::DriverError>(())
    /// ```
    pub fn temperatures_c(&self) -> &[f64] {
        &self.temperatures_c
    }

    /// Whether the amplifiers are on.
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }

    /// Simulated time, s.
    ///
    /// # Example
    /// ```
    /// use steer_emns::{CoilModel, SimulatedDriver};
    /// let mut d = SimulatedDriver::new(vec![CoilModel::default()], 0.5);
    /// d.advance(0.25);
    /// d.advance(0.25);
    /// assert!((d.time_s() - 0.5).abs() < 1e-12); // advanced in sub-steps
    /// ```
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Advances the coils by `dt` seconds.
    ///
    /// # Example
    /// ```
    /// use steer_emns::{CoilModel, CurrentDriver, SimulatedDriver};
    /// // 20 A in 1 Ω with 0.2 K/W: 400 W would settle 80 K above ambient, past the 90 °C trip
    /// let coil = CoilModel { heat_capacity_j_per_k: 10.0, ..CoilModel::default() };
    /// let mut d = SimulatedDriver::new(vec![coil], 0.5);
    /// d.enable();
    /// d.set_currents(&[20.0])?;
    /// d.advance(60.0);
    /// assert!(!d.is_enabled() && d.measured_currents()[0].abs() < 1e-6);
    /// assert!(d.set_currents(&[1.0]).is_err()); // the trip is reported
    /// # Ok::<(), steer_emns::DriverError>(())
    /// ```
    pub fn advance(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let tau_min = self
            .coils
            .iter()
            .map(CoilModel::time_constant_s)
            .fold(f64::INFINITY, f64::min);
        let steps = (dt / (tau_min / 20.0).min(1e-3)).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for _ in 0..steps {
            self.step(h);
        }
    }

    fn step(&mut self, h: f64) {
        let stop_rate = self.stop_time_s.max(1e-9);
        for k in 0..self.coils.len() {
            let c = self.coils[k];
            // the setpoint moves toward the command at the slew rate (a safe stop ramps it to
            // zero at the rate that reaches zero within the stop time)
            let (target, rate) = match &self.stopping {
                Some(start) => (0.0, (start[k].abs() / stop_rate).max(1e-12)),
                None => (self.commanded[k], c.slew_a_per_s),
            };
            let delta = (target - self.setpoints[k]).clamp(-rate * h, rate * h);
            // the voltage of the step's mean setpoint: it ramps for |Δ|/rate, then holds
            // (second order in h for a slewing setpoint, exact for a step)
            let ramp = (delta.abs() / rate.max(1e-300)).min(h);
            let mid = self.setpoints[k] + delta - delta * ramp / (2.0 * h);
            self.setpoints[k] += delta;
            let v = if self.enabled {
                (c.resistance_ohm * mid).clamp(-c.max_voltage_v, c.max_voltage_v)
            } else {
                0.0
            };
            let steady = v / c.resistance_ohm;
            let decay = (-h / c.time_constant_s()).exp();
            let i0 = self.currents[k];
            self.currents[k] = steady + (i0 - steady) * decay;
            let heat = c.resistance_ohm * 0.5 * (i0 * i0 + self.currents[k] * self.currents[k]);
            let t = self.temperatures_c[k];
            self.temperatures_c[k] += h * (heat - (t - c.ambient_c) / c.thermal_resistance_k_per_w)
                / c.heat_capacity_j_per_k;
            if self.temperatures_c[k] > c.max_temperature_c && self.tripped.is_none() {
                self.tripped = Some(DriverError::OverTemperature {
                    coil: k,
                    temperature_c: self.temperatures_c[k],
                    limit_c: c.max_temperature_c,
                });
                self.enabled = false;
            }
        }
        if self.stopping.is_some() && self.setpoints.iter().all(|s| *s == 0.0) {
            self.enabled = false;
        }
        self.time_s += h;
    }
}

impl CurrentDriver for SimulatedDriver {
    fn coils(&self) -> usize {
        self.coils.len()
    }

    fn set_currents(&mut self, currents: &[f64]) -> Result<(), DriverError> {
        if let Some(trip) = &self.tripped {
            return Err(trip.clone());
        }
        if !self.enabled {
            return Err(DriverError::Disabled);
        }
        if currents.len() != self.coils.len() {
            return Err(DriverError::Refused(format!(
                "{} setpoints for {} coils",
                currents.len(),
                self.coils.len()
            )));
        }
        for (k, (i, c)) in currents.iter().zip(&self.coils).enumerate() {
            if !(i.is_finite() && i.abs() <= c.max_current_a) {
                return Err(DriverError::Refused(format!(
                    "coil {k}: {i} A beyond its ±{} A",
                    c.max_current_a
                )));
            }
        }
        self.commanded.copy_from_slice(currents);
        Ok(())
    }

    fn measured_currents(&self) -> Vec<f64> {
        self.currents.clone()
    }

    fn enable(&mut self) {
        if self.tripped.is_none() {
            self.enabled = true;
            self.stopping = None;
        }
    }

    fn disable(&mut self) {
        self.enabled = false;
    }

    fn safe_stop(&mut self) {
        self.commanded.iter_mut().for_each(|c| *c = 0.0);
        self.stopping = Some(self.setpoints.clone());
    }

    fn stop_time_s(&self) -> f64 {
        self.stop_time_s
    }
}
