//! State augmentation for parameter identification: `x_a = [x; p]` with `p⁺ = p`.
//!
//! Any plant's parameters become states with zero process noise, so the smoother estimates them
//! and EM identifies them with no work from the plant's author.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, SVector};
use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};

use crate::sensor::correct_dynamic;
use crate::{
    BeliefMut, CorrectionError, ObservationLinearization, ObservationModel, Reading,
    SensorCorrection, SensorLinearization,
};

/// Checks `NA == NX + NP` at compile time.
struct SizeCheck<const NX: usize, const NP: usize, const NA: usize>;
impl<const NX: usize, const NP: usize, const NA: usize> SizeCheck<NX, NP, NA> {
    const OK: () = assert!(NA == NX + NP, "NA must equal NX + NP");
}

/// The augmented transition `[x; p]⁺ = [F(x, u, p, t, dt); p]` of a [`DiscretePlant`].
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{DiscretePlant, Discretized, Rk4};
/// use steer_observers::Augmented;
/// use steer_plants::MagneticNeedle;
/// let model = Discretized::new(MagneticNeedle::default(), Rk4);
/// let aug = Augmented::<_, 9, 4, 1, 10>::new(&model);
/// let xa = SVector::<f64, 10>::from([0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0, 10.0]);
/// let next = aug.transition(&xa, &SVector::from([0.002, 0.0, 0.0, 0.0]), &SVector::zeros(), 0.0, 1.0)?;
/// assert_eq!(next[9], 10.0); // κ carried unchanged
/// assert_eq!(aug.states()[9].name, "kappa");
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug)]
pub struct Augmented<'a, F, const NX: usize, const NU: usize, const NP: usize, const NA: usize> {
    inner: &'a F,
}

impl<F, const NX: usize, const NU: usize, const NP: usize, const NA: usize> Clone
    for Augmented<'_, F, NX, NU, NP, NA>
{
    fn clone(&self) -> Self {
        *self
    }
}

impl<F, const NX: usize, const NU: usize, const NP: usize, const NA: usize> Copy
    for Augmented<'_, F, NX, NU, NP, NA>
{
}

impl<'a, F, const NX: usize, const NU: usize, const NP: usize, const NA: usize>
    Augmented<'a, F, NX, NU, NP, NA>
where
    F: DiscretePlant<NX, NU, NP>,
{
    /// Wraps a transition (`NA` must equal `NX + NP`, checked at compile time).
    pub fn new(inner: &'a F) -> Self {
        let () = SizeCheck::<NX, NP, NA>::OK;
        Self { inner }
    }
}

/// Splits `[x; p]`.
pub(crate) fn split<D: Scalar, const NX: usize, const NP: usize, const NA: usize>(
    xa: &SVector<D, NA>,
) -> (SVector<D, NX>, SVector<D, NP>) {
    (
        SVector::from_fn(|i, _| xa[i]),
        SVector::from_fn(|i, _| xa[NX + i]),
    )
}

impl<F, const NX: usize, const NU: usize, const NP: usize, const NA: usize> DiscretePlant<NA, NU, 0>
    for Augmented<'_, F, NX, NU, NP, NA>
where
    F: DiscretePlant<NX, NU, NP>,
{
    fn states(&self) -> [Signal; NA] {
        let (xs, ps) = (self.inner.states(), self.inner.parameters());
        std::array::from_fn(|i| if i < NX { xs[i] } else { ps[i - NX] })
    }
    fn inputs(&self) -> [Signal; NU] {
        self.inner.inputs()
    }
    fn parameters(&self) -> [Signal; 0] {
        []
    }
    fn transition<D: Scalar>(
        &self,
        xa: &SVector<D, NA>,
        u: &SVector<D, NU>,
        _p: &SVector<D, 0>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, NA>, ModelError> {
        let (x, p) = split::<D, NX, NP, NA>(xa);
        let next = self.inner.transition(&x, u, &p, t, dt)?;
        Ok(SVector::from_fn(
            |i, _| if i < NX { next[i] } else { p[i - NX] },
        ))
    }
}

/// A sensor of the original model seen on the augmented state: `H_a = [∂h/∂x, ∂h/∂p]`.
pub(crate) struct AugmentedSensor<
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NA: usize,
> {
    pub inner: Arc<dyn ObservationModel<NX, NU, NP>>,
}

impl<const NX: usize, const NU: usize, const NP: usize, const NA: usize> ObservationModel<NA, NU, 0>
    for AugmentedSensor<NX, NU, NP, NA>
{
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn outputs(&self) -> Vec<Signal> {
        self.inner.outputs()
    }
    fn dimension(&self) -> usize {
        self.inner.dimension()
    }
    fn observe(
        &self,
        xa: &SVector<f64, NA>,
        u: &SVector<f64, NU>,
        _p: &SVector<f64, 0>,
        t: f64,
    ) -> Result<DVector<f64>, ModelError> {
        let (x, p) = split::<f64, NX, NP, NA>(xa);
        self.inner.observe(&x, u, &p, t)
    }
    fn linearize(
        &self,
        xa: &SVector<f64, NA>,
        u: &SVector<f64, NU>,
        _p: &SVector<f64, 0>,
        t: f64,
    ) -> Result<ObservationLinearization, ModelError> {
        let (x, p) = split::<f64, NX, NP, NA>(xa);
        let lin = self.inner.linearize(&x, u, &p, t)?;
        let ny = lin.y.len();
        let mut h = DMatrix::zeros(ny, NA);
        h.view_mut((0, 0), (ny, NX)).copy_from(&lin.h);
        h.view_mut((0, NX), (ny, NP)).copy_from(&lin.hp);
        Ok(ObservationLinearization {
            y: lin.y,
            h,
            hp: DMatrix::zeros(ny, 0),
        })
    }

    /// Without parameters (`NP = 0`) the augmented state is the plant's: the inner sensor's own
    /// correction runs on copies of the belief (its sizes known at compile time, no
    /// allocation); with parameters `H = [∂h/∂x, ∂h/∂p]` goes the run-time-sized way.
    fn correct(
        &self,
        belief: BeliefMut<'_, NA>,
        reading: &Reading<'_, NU, 0>,
        how: SensorLinearization<'_, NA>,
    ) -> Result<SensorCorrection, CorrectionError> {
        if NP != 0 {
            return correct_dynamic(self, belief, reading, how);
        }
        let x_of = |v: &SVector<f64, NA>| v.fixed_rows::<NX>(0).into_owned();
        let p = SVector::<f64, NP>::zeros();
        let inner = Reading {
            y: reading.y,
            noise: reading.noise,
            u: reading.u,
            p: &p,
            t: reading.t,
            gate: reading.gate,
        };
        let nominal;
        let how = match how {
            SensorLinearization::AtMean => SensorLinearization::AtMean,
            SensorLinearization::About(xbar) => {
                nominal = x_of(xbar);
                SensorLinearization::About(&nominal)
            }
            SensorLinearization::Unscented(rule) => SensorLinearization::Unscented(rule),
        };
        // NP = 0: the augmented state is the plant's, copied in and out as fixed views
        let (mean, matrix, form) = belief.into_parts();
        let mut m = x_of(mean);
        let mut c = matrix.fixed_view::<NX, NX>(0, 0).into_owned();
        let out = self
            .inner
            .correct(BeliefMut::from_parts(&mut m, &mut c, form), &inner, how)?;
        mean.fixed_rows_mut::<NX>(0).copy_from(&m);
        matrix.fixed_view_mut::<NX, NX>(0, 0).copy_from(&c);
        Ok(out)
    }
}
