//! State augmentation for parameter identification: `x_a = [x; p]` with `p⁺ = p`.
//!
//! Any plant's parameters become states with zero process noise, so the smoother estimates them
//! and EM identifies them with no work from the plant's author.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};

use crate::inference::CorrectionMemo;
use crate::sensor::{
    JACOBIAN_P, JACOBIAN_X, apply_reusing, check_dimensions, check_shape, correct_dynamic,
    expanded_factor, fixed_reading,
};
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

impl<const NX: usize, const NU: usize, const NP: usize, const NA: usize>
    AugmentedSensor<NX, NU, NP, NA>
{
    /// The extended correction with `H_a = [∂h/∂x, ∂h/∂p]` at its compile-time size: in
    /// column-major order `H_a`'s entries are those of `∂h/∂x` followed by those of `∂h/∂p`,
    /// so the inner sensor writes both straight into it.
    #[inline(always)]
    fn correct_fixed<const NY: usize>(
        &self,
        belief: BeliefMut<'_, NA>,
        reading: &Reading<'_, NU, 0>,
        how: SensorLinearization<'_, NA>,
        memo: Option<&mut CorrectionMemo>,
    ) -> Result<SensorCorrection, CorrectionError> {
        let (y, noise) = fixed_reading::<NY, NU, 0>(reading)?;
        let (at, shift) = belief.expansion(how);
        let (x, p) = split::<f64, NX, NP, NA>(&at);
        let mut predicted = SVector::<f64, NY>::zeros();
        let mut jacobian = SMatrix::<f64, NY, NA>::zeros();
        let (hx, hp) = jacobian.as_mut_slice().split_at_mut(NY * NX);
        self.inner.linearize_into(
            &x,
            reading.u,
            &p,
            reading.t,
            predicted.as_mut_slice(),
            hx,
            hp,
        )?;
        let factor = expanded_factor((y, noise), predicted, jacobian, shift);
        apply_reusing(belief, &factor, reading.gate, memo)
    }

    /// The correction of [`ObservationModel::correct`] and [`ObservationModel::correct_reusing`]
    /// (inlined into each, so that the one without a memo is the plain update's code).
    #[inline(always)]
    fn correct_with(
        &self,
        belief: BeliefMut<'_, NA>,
        reading: &Reading<'_, NU, 0>,
        how: SensorLinearization<'_, NA>,
        memo: Option<&mut CorrectionMemo>,
    ) -> Result<SensorCorrection, CorrectionError> {
        if NP != 0 {
            if matches!(how, SensorLinearization::Unscented(_)) {
                return correct_dynamic(self, belief, reading, how);
            }
            return match self.inner.dimension() {
                1 => self.correct_fixed::<1>(belief, reading, how, memo),
                2 => self.correct_fixed::<2>(belief, reading, how, memo),
                3 => self.correct_fixed::<3>(belief, reading, how, memo),
                4 => self.correct_fixed::<4>(belief, reading, how, memo),
                5 => self.correct_fixed::<5>(belief, reading, how, memo),
                6 => self.correct_fixed::<6>(belief, reading, how, memo),
                7 => self.correct_fixed::<7>(belief, reading, how, memo),
                8 => self.correct_fixed::<8>(belief, reading, how, memo),
                9 => self.correct_fixed::<9>(belief, reading, how, memo),
                _ => correct_dynamic(self, belief, reading, how),
            };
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
        let belief = BeliefMut::from_parts(&mut m, &mut c, form);
        let out = match memo {
            Some(memo) => self.inner.correct_reusing(belief, &inner, how, memo)?,
            None => self.inner.correct(belief, &inner, how)?,
        };
        mean.fixed_rows_mut::<NX>(0).copy_from(&m);
        matrix.fixed_view_mut::<NX, NX>(0, 0).copy_from(&c);
        Ok(out)
    }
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
        check_shape(JACOBIAN_X, lin.h.shape(), (ny, NX))?;
        check_shape(JACOBIAN_P, lin.hp.shape(), (ny, NP))?;
        let mut h = DMatrix::zeros(ny, NA);
        h.view_mut((0, 0), (ny, NX)).copy_from(&lin.h);
        h.view_mut((0, NX), (ny, NP)).copy_from(&lin.hp);
        Ok(ObservationLinearization {
            y: lin.y,
            h,
            hp: DMatrix::zeros(ny, 0),
        })
    }

    /// `H_a = [∂h/∂x, ∂h/∂p]` in column-major order is `∂h/∂x`'s entries followed by
    /// `∂h/∂p`'s: the inner sensor writes both straight into `h` (no allocation for a
    /// [`crate::SensorModel`]); `hp` is empty (the augmented model has no parameters).
    fn linearize_into(
        &self,
        xa: &SVector<f64, NA>,
        u: &SVector<f64, NU>,
        _p: &SVector<f64, 0>,
        t: f64,
        y: &mut [f64],
        h: &mut [f64],
        hp: &mut [f64],
    ) -> Result<(), ModelError> {
        let ny = y.len();
        check_dimensions([
            ("augmented measurement Jacobian", ny * NA, h.len()),
            (
                "augmented parameter Jacobian (the augmented model has none)",
                0,
                hp.len(),
            ),
        ])?;
        let (x, p) = split::<f64, NX, NP, NA>(xa);
        let (hx, hpar) = h.split_at_mut(ny * NX);
        self.inner.linearize_into(&x, u, &p, t, y, hx, hpar)
    }

    /// Without parameters (`NP = 0`) the augmented state is the plant's: the inner sensor's own
    /// correction runs on copies of the belief (its sizes known at compile time, no
    /// allocation). With parameters, `H = [∂h/∂x, ∂h/∂p]` is assembled at a fixed size for
    /// sensors of up to nine outputs (the needle's full state) (no allocation either); larger sensors and
    /// the unscented correction go the run-time-sized way.
    fn correct(
        &self,
        belief: BeliefMut<'_, NA>,
        reading: &Reading<'_, NU, 0>,
        how: SensorLinearization<'_, NA>,
    ) -> Result<SensorCorrection, CorrectionError> {
        self.correct_with(belief, reading, how, None)
    }
    fn correct_reusing(
        &self,
        belief: BeliefMut<'_, NA>,
        reading: &Reading<'_, NU, 0>,
        how: SensorLinearization<'_, NA>,
        memo: &mut CorrectionMemo,
    ) -> Result<SensorCorrection, CorrectionError> {
        self.correct_with(belief, reading, how, Some(memo))
    }
}

#[cfg(test)]
mod tests {
    //! The fixed-size augmented correction against the run-time-sized one it replaced: the same
    //! extended update, so the two agree to round-off (an equivalence of two implementations).

    use super::*;
    use crate::{BeliefMut, SensorModel};
    use nalgebra::SMatrix;
    use steer_framework::{Measurement, Scalar};

    /// `y = (x₀ + p x₁, p x₀ x₁)`: depends on the state and the parameter.
    struct Mixed;
    impl Measurement<2, 1, 1, 2> for Mixed {
        fn outputs(&self) -> [Signal; 2] {
            [Signal::new("a", "m"), Signal::new("b", "m")]
        }
        fn observe<D: Scalar>(
            &self,
            x: &SVector<D, 2>,
            _u: &SVector<D, 1>,
            p: &SVector<D, 1>,
            _t: f64,
        ) -> Result<SVector<D, 2>, ModelError> {
            Ok(SVector::from([x[0] + p[0] * x[1], p[0] * x[0] * x[1]]))
        }
    }

    fn both(
        how: impl Fn(&SVector<f64, 3>) -> Option<SVector<f64, 3>>,
    ) -> [(SVector<f64, 3>, SMatrix<f64, 3, 3>, f64); 2] {
        let sensor = AugmentedSensor::<2, 1, 1, 3> {
            inner: Arc::new(SensorModel::<_, 2>::new("mixed", Mixed)),
        };
        let noise = DMatrix::from_row_slice(2, 2, &[0.04, 0.01, 0.01, 0.09]);
        let reading = Reading {
            y: &[1.3, 0.4],
            noise: &noise,
            u: &SVector::zeros(),
            p: &SVector::zeros(),
            t: 0.0,
            gate: None,
        };
        let mean0 = SVector::from([0.9, 0.7, 0.5]);
        let cov0 = SMatrix::<f64, 3, 3>::from_row_slice(&[
            0.5, 0.1, 0.05, 0.1, 0.4, -0.02, 0.05, -0.02, 0.3,
        ]);
        let nominal = how(&mean0);
        let run = |fixed: bool| {
            let (mut mean, mut cov) = (mean0, cov0);
            let belief = BeliefMut::Covariance {
                mean: &mut mean,
                cov: &mut cov,
            };
            let lin = match &nominal {
                Some(n) => SensorLinearization::About(n),
                None => SensorLinearization::AtMean,
            };
            let c = if fixed {
                sensor.correct(belief, &reading, lin)
            } else {
                correct_dynamic(&sensor, belief, &reading, lin)
            };
            let nis = c.map(|c| c.nis).unwrap_or(f64::NAN);
            (mean, cov, nis)
        };
        [run(true), run(false)]
    }

    #[test]
    fn the_fixed_augmented_correction_equals_the_run_time_sized_one() {
        for how in [
            (|_: &SVector<f64, 3>| None) as fn(&SVector<f64, 3>) -> Option<SVector<f64, 3>>,
            |m| Some(m + SVector::from([0.05, -0.03, 0.02])),
        ] {
            let [fixed, dynamic] = both(how);
            assert!(fixed.2.is_finite() && fixed.2 > 0.0);
            assert!(
                (fixed.0 - dynamic.0).amax() < 1e-14,
                "{fixed:?} vs {dynamic:?}"
            );
            assert!((fixed.1 - dynamic.1).amax() < 1e-14);
            assert!((fixed.2 - dynamic.2).abs() < 1e-12 * dynamic.2);
        }
    }

    #[test]
    fn a_reading_of_the_wrong_size_is_refused_by_the_fixed_path() {
        let sensor = AugmentedSensor::<2, 1, 1, 3> {
            inner: Arc::new(SensorModel::<_, 2>::new("mixed", Mixed)),
        };
        let noise = DMatrix::identity(2, 2);
        let reading = Reading {
            y: &[1.0, 2.0, 3.0],
            noise: &noise,
            u: &SVector::zeros(),
            p: &SVector::zeros(),
            t: 0.0,
            gate: None,
        };
        let (mut mean, mut cov) = (SVector::<f64, 3>::zeros(), SMatrix::<f64, 3, 3>::identity());
        let belief = BeliefMut::Covariance {
            mean: &mut mean,
            cov: &mut cov,
        };
        let e = sensor.correct(belief, &reading, SensorLinearization::AtMean);
        assert!(e.is_err_and(|e| e.to_string().contains("3 values")));
    }

    /// A hand-written sensor of 2 outputs on 3 states whose Jacobian comes back transposed
    /// (3 × 2): the right number of entries in the wrong layout.
    struct Transposed;
    impl ObservationModel<3, 0, 1> for Transposed {
        fn name(&self) -> &str {
            "transposed"
        }
        fn outputs(&self) -> Vec<Signal> {
            vec![Signal::new("a", "m"), Signal::new("b", "m")]
        }
        fn dimension(&self) -> usize {
            2
        }
        fn observe(
            &self,
            x: &SVector<f64, 3>,
            _u: &SVector<f64, 0>,
            _p: &SVector<f64, 1>,
            _t: f64,
        ) -> Result<DVector<f64>, ModelError> {
            Ok(DVector::from_column_slice(&x.as_slice()[..2]))
        }
        fn linearize(
            &self,
            x: &SVector<f64, 3>,
            u: &SVector<f64, 0>,
            p: &SVector<f64, 1>,
            t: f64,
        ) -> Result<ObservationLinearization, ModelError> {
            Ok(ObservationLinearization {
                y: self.observe(x, u, p, t)?,
                h: DMatrix::zeros(3, 2),
                hp: DMatrix::zeros(2, 1),
            })
        }
    }

    #[test]
    fn a_jacobian_of_the_wrong_shape_is_an_error_not_a_panic_or_a_wrong_layout() {
        let x = SVector::<f64, 3>::from([1.0, 2.0, 3.0]);
        let (u, p) = (SVector::<f64, 0>::zeros(), SVector::<f64, 1>::zeros());
        let (mut y, mut h, mut hp) = ([0.0; 2], [0.0; 6], [0.0; 2]);
        let direct = Transposed.linearize_into(&x, &u, &p, 0.0, &mut y, &mut h, &mut hp);
        assert!(
            matches!(
                direct,
                Err(ModelError::Dimension {
                    expected: 2,
                    got: 3,
                    ..
                })
            ),
            "{direct:?}"
        );
        let augmented = AugmentedSensor::<3, 0, 1, 4> {
            inner: Arc::new(Transposed),
        };
        let xa = SVector::<f64, 4>::from([1.0, 2.0, 3.0, 0.5]);
        let lin = augmented.linearize(&xa, &u, &SVector::zeros(), 0.0);
        assert!(matches!(lin, Err(ModelError::Dimension { .. })), "{lin:?}");
    }
}
