//! [`CoilArray`]: a field command at the estimated tip, realised through coil currents: allocate
//! (within the limits), then drive.

use nalgebra::{SVector, Vector3};
use serde::Serialize;
use steer_framework::{Actuator, IoError};

use super::allocation::{
    Allocation, AllocationSettings, AllocationStatus, GradientRequest, allocate,
};
use super::calibration::Calibration;
use super::driver::CurrentDriver;

/// One command the array could not realise exactly and saturated instead.
///
/// # Example
/// ```
/// # use nalgebra::{SVector, Vector3};
/// # use steer_emns::*;
/// # use steer_framework::Actuator;
/// # let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
/// # let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
/// # driver.enable();
/// # let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
/// # let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, true);
/// # array.set_tip(Vector3::zeros());
/// array.command(&SVector::from([0.0, 2.0, 0.0]))?; // 2 T: out of reach, saturated
/// let short = &array.saturations()[0];
/// assert_eq!((short.command, short.asked_t), (0, [0.0, 2.0, 0.0]));
/// assert!(short.miss_t > 1.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldShortfall {
    /// Index of the command.
    pub command: usize,
    /// The field asked, T.
    pub asked_t: [f64; 3],
    /// The field realised at the tip estimate, T.
    pub achieved_t: [f64; 3],
    /// `|achieved − asked|`, T.
    pub miss_t: f64,
}

/// The old name of [`FieldShortfall`] (three unrelated types were called `Saturation`).
#[deprecated(note = "renamed `FieldShortfall`")]
pub type Saturation = FieldShortfall;

/// An eMNS as the needle's field actuator: `command([Bx, By, Bz])` allocates currents for that
/// field (less the file's offset field) at the last tip estimate ([`CoilArray::set_tip`]) with the gradient request and limits
/// of its settings, and sets them on the driver. A command out of reach is refused (typed
/// [`IoError::Refused`] naming the miss) unless `saturate` is on; then the best fit within the
/// limits is applied and the saturation logged.
///
/// # Example
/// ```
/// use nalgebra::{SVector, Vector3};
/// use steer_emns::*;
/// use steer_framework::Actuator;
/// let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
/// let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
/// driver.enable();
/// let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
/// let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, false);
/// array.set_tip(Vector3::zeros());
/// array.command(&SVector::from([0.0, 0.02, 0.0]))?;      // 20 mT: within reach
/// assert!(array.command(&SVector::from([0.0, 2.0, 0.0])).is_err()); // 2 T: refused
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct CoilArray<D: CurrentDriver> {
    calibration: Calibration,
    driver: D,
    settings: AllocationSettings,
    gradient: GradientRequest,
    saturate: bool,
    tip: Vector3<f64>,
    commands: usize,
    saturations: Vec<FieldShortfall>,
    last: Option<Allocation>,
}

impl<D: CurrentDriver> CoilArray<D> {
    /// The array of `calibration` behind `driver`.
    pub fn new(
        calibration: Calibration,
        driver: D,
        settings: AllocationSettings,
        gradient: GradientRequest,
        saturate: bool,
    ) -> Self {
        Self {
            calibration,
            driver,
            settings,
            gradient,
            saturate,
            tip: Vector3::zeros(),
            commands: 0,
            saturations: Vec::new(),
            last: None,
        }
    }

    /// Where the next field command is allocated: the estimated tip, m.
    pub fn set_tip(&mut self, p: Vector3<f64>) {
        self.tip = p;
    }

    /// The driver (to advance a simulated one, or read its currents).
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{SVector, Vector3};
    /// # use steer_emns::*;
    /// # use steer_framework::Actuator;
    /// # let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
    /// # let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
    /// # driver.enable();
    /// # let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
    /// # let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, false);
    /// # array.set_tip(Vector3::zeros());
    /// array.command(&SVector::from([0.0, 0.02, 0.0]))?;
    /// array.driver_mut().advance(0.05); // the coils follow the new currents for 50 ms
    /// assert!((array.driver().time_s() - 0.05).abs() < 1e-12);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn driver_mut(&mut self) -> &mut D {
        &mut self.driver
    }

    /// The driver.
    pub fn driver(&self) -> &D {
        &self.driver
    }

    /// The calibration.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{SVector, Vector3};
    /// # use steer_emns::*;
    /// # use steer_framework::Actuator;
    /// # let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
    /// # let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
    /// # driver.enable();
    /// # let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
    /// # let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, false);
    /// # array.set_tip(Vector3::zeros());
    /// assert!(array.calibration().in_workspace(&Vector3::zeros()));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Every saturated command so far.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{SVector, Vector3};
    /// # use steer_emns::*;
    /// # use steer_framework::Actuator;
    /// # let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
    /// # let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
    /// # driver.enable();
    /// # let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
    /// # let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, true);
    /// # array.set_tip(Vector3::zeros());
    /// array.command(&SVector::from([0.0, 0.02, 0.0]))?; // within reach
    /// assert!(array.saturations().is_empty());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn saturations(&self) -> &[FieldShortfall] {
        &self.saturations
    }

    /// Field commands realised so far.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{SVector, Vector3};
    /// # use steer_emns::*;
    /// # use steer_framework::Actuator;
    /// # let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
    /// # let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
    /// # driver.enable();
    /// # let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
    /// # let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, false);
    /// # array.set_tip(Vector3::zeros());
    /// array.command(&SVector::from([0.0, 0.02, 0.0]))?;
    /// assert_eq!(array.commands(), 1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn commands(&self) -> usize {
        self.commands
    }

    /// The last allocation.
    ///
    /// # Example
    /// ```
    /// # use nalgebra::{SVector, Vector3};
    /// # use steer_emns::*;
    /// # use steer_framework::Actuator;
    /// # let cal = Calibration::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/emns/octomag.yaml").as_ref())?;
    /// # let mut driver = SimulatedDriver::new(vec![CoilModel::default(); 8], 0.5);
    /// # driver.enable();
    /// # let settings = AllocationSettings { limits: CoilLimits::uniform(8, 20.0), fit: FieldFit::Exact };
    /// # let mut array = CoilArray::new(cal, driver, settings, GradientRequest::Zero, false);
    /// # array.set_tip(Vector3::zeros());
    /// assert!(array.last_allocation().is_none());
    /// array.command(&SVector::from([0.0, 0.02, 0.0]))?;
    /// assert!(array.last_allocation().is_some_and(|a| a.miss_t < 1e-9 && a.currents_a.len() == 8));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn last_allocation(&self) -> Option<&Allocation> {
        self.last.as_ref()
    }

    fn refuse(why: String) -> IoError {
        IoError::Refused {
            device: "coil array".into(),
            why,
        }
    }
}

impl<D: CurrentDriver> Actuator<3> for CoilArray<D> {
    fn command(&mut self, u: &SVector<f64, 3>) -> Result<(), IoError> {
        let field = Vector3::new(u[0], u[1], u[2]);
        let a = allocate(
            &self.calibration,
            &field,
            &self.gradient,
            &self.tip,
            &self.settings,
        )
        .map_err(|e| Self::refuse(e.to_string()))?;
        match &a.status {
            AllocationStatus::Exact => {}
            AllocationStatus::OutOfReach if self.saturate => {
                self.saturations.push(FieldShortfall {
                    command: self.commands,
                    asked_t: [field[0], field[1], field[2]],
                    achieved_t: a.achieved_field_t,
                    miss_t: a.miss_t,
                })
            }
            AllocationStatus::OutOfReach => {
                return Err(Self::refuse(format!(
                    "field {:.1?} mT at the tip is out of reach within the limits (miss {:.3} mT)",
                    [field[0] * 1e3, field[1] * 1e3, field[2] * 1e3],
                    a.miss_t * 1e3
                )));
            }
            AllocationStatus::SolverFailed { solver_status } => {
                return Err(Self::refuse(format!("allocation failed: {solver_status}")));
            }
        }
        self.driver
            .set_currents(&a.currents_a)
            .map_err(|e| IoError::Device {
                device: "coil driver".into(),
                message: e.to_string(),
            })?;
        self.commands += 1;
        self.last = Some(a);
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), IoError> {
        self.driver.safe_stop();
        Ok(())
    }
}
