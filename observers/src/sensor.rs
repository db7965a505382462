//! Sensors as the estimators see them: a named, object-safe view of a
//! [`steer_framework::Measurement`] with its noise covariance.

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DMatrix, DVector, DefaultAllocator, Dim, Dyn, OMatrix, SMatrix, SVector};
use steer_framework::{
    Measurement, ModelError, Signal, linearize_measurement, linearize_measurement_state,
};

use crate::inference::{
    CorrectionMemo, Factor, InferenceError, SigmaPoints, SigmaRule, correct, correct_reusing,
    correct_square_root,
};

/// The belief a correction updates in place.
#[derive(Debug)]
pub enum BeliefMut<'a, const NX: usize> {
    /// Mean and covariance (Joseph-form update).
    Covariance {
        /// Mean.
        mean: &'a mut SVector<f64, NX>,
        /// Covariance.
        cov: &'a mut SMatrix<f64, NX, NX>,
    },
    /// Mean and covariance factor `P = S Sᵀ` (square-root update).
    SquareRoot {
        /// Mean.
        mean: &'a mut SVector<f64, NX>,
        /// Factor `S`.
        sqrt_cov: &'a mut SMatrix<f64, NX, NX>,
    },
}

/// The two forms a [`BeliefMut`] stores its covariance in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CovarianceForm {
    Covariance,
    SquareRoot,
}

impl<'a, const NX: usize> BeliefMut<'a, NX> {
    /// The mean, the stored matrix (`P` or `S`) and which of the two it is.
    pub(crate) fn into_parts(
        self,
    ) -> (
        &'a mut SVector<f64, NX>,
        &'a mut SMatrix<f64, NX, NX>,
        CovarianceForm,
    ) {
        match self {
            Self::Covariance { mean, cov } => (mean, cov, CovarianceForm::Covariance),
            Self::SquareRoot { mean, sqrt_cov } => (mean, sqrt_cov, CovarianceForm::SquareRoot),
        }
    }

    /// A belief of `form` over `mean` and `matrix`.
    pub(crate) fn from_parts(
        mean: &'a mut SVector<f64, NX>,
        matrix: &'a mut SMatrix<f64, NX, NX>,
        form: CovarianceForm,
    ) -> Self {
        match form {
            CovarianceForm::Covariance => Self::Covariance { mean, cov: matrix },
            CovarianceForm::SquareRoot => Self::SquareRoot {
                mean,
                sqrt_cov: matrix,
            },
        }
    }

    fn mean(&self) -> &SVector<f64, NX> {
        match self {
            Self::Covariance { mean, .. } | Self::SquareRoot { mean, .. } => mean,
        }
    }

    /// The covariance `P` (`S Sᵀ` for the square-root form).
    fn covariance(&self) -> SMatrix<f64, NX, NX> {
        match self {
            Self::Covariance { cov, .. } => **cov,
            Self::SquareRoot { sqrt_cov, .. } => **sqrt_cov * sqrt_cov.transpose(),
        }
    }

    /// The point a sensor is linearized at, and for an expansion about a nominal state the
    /// shift `x̂ − x̄` its prediction adds `H (x̂ − x̄)` for.
    pub(crate) fn expansion(
        &self,
        how: SensorLinearization<'_, NX>,
    ) -> (SVector<f64, NX>, Option<SVector<f64, NX>>) {
        match how {
            SensorLinearization::About(xbar) => (*xbar, Some(self.mean() - xbar)),
            _ => (*self.mean(), None),
        }
    }
}

/// How a sensor is linearized for a correction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorLinearization<'a, const NX: usize> {
    /// At the current mean (the EKF): `ŷ = h(x̂)`, `H = ∂h/∂x` by AD.
    AtMean,
    /// About a nominal state (Gauss–Newton iterated smoothing): `ŷ = h(x̄) + H (x̂ − x̄)`.
    About(&'a SVector<f64, NX>),
    /// By sigma points (the UKF): the statistically linearized factor `H = Cᵀ P⁻¹`,
    /// noise `R + P_yy − H P Hᵀ`.
    Unscented(SigmaRule),
}

/// One reading with what its model needs.
#[derive(Debug, Clone, Copy)]
pub struct Reading<'a, const NU: usize, const NP: usize> {
    /// The measured values.
    pub y: &'a [f64],
    /// Its noise covariance `R`.
    pub noise: &'a DMatrix<f64>,
    /// Input.
    pub u: &'a SVector<f64, NU>,
    /// Parameters.
    pub p: &'a SVector<f64, NP>,
    /// Time, s.
    pub t: f64,
    /// NIS gate.
    pub gate: Option<f64>,
}

/// What a correction reports.
///
/// # Example
/// A camera reading of `x = 1` on a unit prior: innovation 1, `S = 2`, NIS ½:
/// ```
/// use nalgebra::{DMatrix, SMatrix, SVector};
/// use steer_observers::{BeliefMut, ObservationModel, Reading, SensorLinearization, SensorModel};
/// use steer_plants::PositionCameraXY;
/// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
/// let (mut mean, mut cov) = (SVector::<f64, 9>::zeros(), SMatrix::<f64, 9, 9>::identity());
/// let reading = Reading { y: &[1.0, 0.0], noise: &DMatrix::identity(2, 2), u: &SVector::<f64, 4>::zeros(),
///     p: &SVector::<f64, 1>::zeros(), t: 0.0, gate: None };
/// let c = ObservationModel::<9, 4, 1>::correct(&cam, BeliefMut::Covariance { mean: &mut mean, cov: &mut cov },
///     &reading, SensorLinearization::AtMean)?;
/// assert_eq!(c.innovation, vec![1.0, 0.0]);
/// assert!(c.accepted && (c.nis - 0.5).abs() < 1e-15);
/// let expected = -0.5 * (0.5 + 2.0 * 2f64.ln() + 2.0 * (2.0 * std::f64::consts::PI).ln()); // S = 2 I
/// assert!((c.log_likelihood - expected).abs() < 1e-14);
/// # Ok::<(), steer_observers::CorrectionError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SensorCorrection {
    /// Innovation `y − ŷ`.
    pub innovation: crate::Innovation,
    /// Normalized innovation squared.
    pub nis: f64,
    /// Gaussian log-likelihood of the innovation.
    pub log_likelihood: f64,
    /// False when the gate rejected it.
    pub accepted: bool,
}

/// Why a correction failed.
///
/// # Example
/// ```
/// use steer_observers::CorrectionError;
/// use steer_observers::inference::InferenceError;
/// let e = CorrectionError::from(InferenceError::NonFinite { what: "innovation" });
/// assert!(e.to_string().contains("innovation"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CorrectionError {
    /// The measurement model failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The Gaussian update failed.
    #[error(transparent)]
    Inference(#[from] InferenceError),
}

/// A predicted measurement with its Jacobians `H = ∂h/∂x` and `Hp = ∂h/∂p`.
///
/// # Example
/// The x-y camera reads the first two states: `H = [I₂ 0]`, and it has no parameters:
/// ```
/// use nalgebra::SVector;
/// use steer_observers::{ObservationModel, SensorModel};
/// use steer_plants::PositionCameraXY;
/// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
/// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
/// let lin = ObservationModel::<9, 4, 1>::linearize(&cam, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!((lin.h.nrows(), lin.h.ncols(), lin.hp.ncols()), (2, 9, 1));
/// assert_eq!(lin.h.columns(0, 2), nalgebra::DMatrix::<f64>::identity(2, 2));
/// assert!(lin.h.columns(2, 7).iter().all(|&v| v == 0.0) && lin.hp.iter().all(|&v| v == 0.0));
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationLinearization {
    /// Predicted measurement.
    pub y: DVector<f64>,
    /// `∂h/∂x` (NY × NX).
    pub h: DMatrix<f64>,
    /// `∂h/∂p` (NY × NP).
    pub hp: DMatrix<f64>,
}

/// An object-safe measurement model over `f64`, so sensors of different sizes can share a list.
///
/// Implemented for [`SensorModel`], which wraps any [`Measurement`] and gets its Jacobians by AD.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_observers::{ObservationModel, SensorModel};
/// use steer_plants::PositionCameraXY;
/// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
/// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
/// let lin = ObservationModel::<9, 4, 1>::linearize(&cam, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert_eq!(lin.y.as_slice(), &[0.0, 1.0]);
/// assert_eq!(lin.h[(1, 1)], 1.0);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
pub trait ObservationModel<const NX: usize, const NU: usize, const NP: usize>: Send + Sync {
    /// Sensor name (matches the sensor column prefix in a measurement CSV).
    fn name(&self) -> &str;
    /// Output signals.
    fn outputs(&self) -> Vec<Signal>;
    /// Number of outputs.
    fn dimension(&self) -> usize;
    /// Predicted measurement.
    ///
    /// # Errors
    /// The model's error.
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<DVector<f64>, ModelError>;
    /// Predicted measurement and Jacobians.
    ///
    /// # Errors
    /// The model's error.
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<ObservationLinearization, ModelError>;

    /// [`ObservationModel::linearize`] into the caller's buffers: the prediction into `y`
    /// (NY), `∂h/∂x` into `h` (NY × NX) and `∂h/∂p` into `hp` (NY × NP), both column-major. A
    /// fixed-size caller (EM's augmented sensors) allocates nothing; [`SensorModel`] writes
    /// straight from its compile-time-sized Jacobians, the default copies `linearize`'s.
    ///
    /// # Errors
    /// The model's error; [`ModelError::Dimension`] when a buffer does not have its size.
    ///
    /// # Example
    /// ```
    /// use nalgebra::SVector;
    /// use steer_observers::{ObservationModel, SensorModel};
    /// use steer_plants::PositionCameraXY;
    /// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
    /// let x = SVector::<f64, 9>::from_fn(|i, _| i as f64);
    /// let (mut y, mut h, mut hp) = ([0.0; 2], [0.0; 18], [0.0; 2]);
    /// ObservationModel::<9, 4, 1>::linearize_into(&cam, &x, &SVector::zeros(), &SVector::zeros(), 0.0,
    ///     &mut y, &mut h, &mut hp)?;
    /// assert_eq!((y, h[0], h[3], hp), ([0.0, 1.0], 1.0, 1.0, [0.0; 2])); // H = [I₂ 0]
    /// assert!(ObservationModel::<9, 4, 1>::linearize_into(&cam, &x, &SVector::zeros(), &SVector::zeros(), 0.0,
    ///     &mut [0.0; 3], &mut h, &mut hp).is_err());
    /// # Ok::<(), steer_framework::ModelError>(())
    /// ```
    fn linearize_into(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
        y: &mut [f64],
        h: &mut [f64],
        hp: &mut [f64],
    ) -> Result<(), ModelError> {
        let lin = self.linearize(x, u, p, t)?;
        // the shapes too: a transposed Jacobian has the right length and the wrong layout
        let ny = lin.y.len();
        check_shape(JACOBIAN_X, lin.h.shape(), (ny, NX))?;
        check_shape(JACOBIAN_P, lin.hp.shape(), (ny, NP))?;
        write_linearization(
            [lin.y.as_slice(), lin.h.as_slice(), lin.hp.as_slice()],
            [y, h, hp],
        )
    }

    /// Corrects `belief` with one reading: builds the factor by `how` and applies the inference
    /// core's update ([`crate::inference::correct`] or [`crate::inference::correct_square_root`]).
    /// [`SensorModel`] does it with its sizes known at compile time (no allocation but the
    /// innovation's); the default goes through run-time-sized matrices.
    ///
    /// # Errors
    /// Model failures and failed updates; on error the belief is unchanged.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, SMatrix, SVector};
    /// use steer_observers::{BeliefMut, ObservationModel, Reading, SensorLinearization, SensorModel};
    /// use steer_plants::PositionCameraXY;
    /// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
    /// let (mut mean, mut cov) = (SVector::<f64, 9>::zeros(), SMatrix::<f64, 9, 9>::identity());
    /// let reading = Reading { y: &[1.0, 0.0], noise: &DMatrix::identity(2, 2), u: &SVector::<f64, 4>::zeros(),
    ///     p: &SVector::<f64, 1>::zeros(), t: 0.0, gate: None };
    /// let c = ObservationModel::<9, 4, 1>::correct(&cam, BeliefMut::Covariance { mean: &mut mean, cov: &mut cov },
    ///     &reading, SensorLinearization::AtMean)?;
    /// assert!((mean[0] - 0.5).abs() < 1e-15 && (c.nis - 0.5).abs() < 1e-15);
    /// # Ok::<(), steer_observers::CorrectionError>(())
    /// ```
    fn correct(
        &self,
        belief: BeliefMut<'_, NX>,
        reading: &Reading<'_, NU, NP>,
        how: SensorLinearization<'_, NX>,
    ) -> Result<SensorCorrection, CorrectionError> {
        correct_dynamic(self, belief, reading, how)
    }

    /// [`ObservationModel::correct`], reusing the covariance part of the sensor's last
    /// correction kept in `memo` when `P`, `H` and `R` repeat to the bit
    /// ([`crate::inference::correct_reusing`]); the EKF keeps one memo per sensor. The numbers
    /// are `correct`'s to the bit. [`SensorModel`] reuses for the covariance form linearized at
    /// the mean or about a nominal state; the default ignores `memo` and calls `correct`.
    ///
    /// # Errors
    /// As [`ObservationModel::correct`].
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, SMatrix, SVector};
    /// use steer_observers::inference::CorrectionMemo;
    /// use steer_observers::{BeliefMut, ObservationModel, Reading, SensorLinearization, SensorModel};
    /// use steer_plants::PositionCameraXY;
    /// let cam = SensorModel::<_, 2>::new("camera", PositionCameraXY);
    /// let reading = Reading { y: &[1.0, 0.0], noise: &DMatrix::identity(2, 2), u: &SVector::<f64, 4>::zeros(),
    ///     p: &SVector::<f64, 1>::zeros(), t: 0.0, gate: None };
    /// let mut memo = CorrectionMemo::default();
    /// for _ in 0..2 {
    ///     let (mut mean, mut cov) = (SVector::<f64, 9>::zeros(), SMatrix::<f64, 9, 9>::identity());
    ///     let c = ObservationModel::<9, 4, 1>::correct_reusing(&cam,
    ///         BeliefMut::Covariance { mean: &mut mean, cov: &mut cov }, &reading, SensorLinearization::AtMean, &mut memo)?;
    ///     assert!((mean[0] - 0.5).abs() < 1e-15 && (c.nis - 0.5).abs() < 1e-15);
    /// }
    /// assert_eq!(memo.reuses(), 1); // the second correction had the first one's P, H and R
    /// # Ok::<(), steer_observers::CorrectionError>(())
    /// ```
    fn correct_reusing(
        &self,
        belief: BeliefMut<'_, NX>,
        reading: &Reading<'_, NU, NP>,
        how: SensorLinearization<'_, NX>,
        memo: &mut CorrectionMemo,
    ) -> Result<SensorCorrection, CorrectionError> {
        let _ = memo;
        self.correct(belief, reading, how)
    }
}

/// The factor of reading `(y, noise)` for a sensor predicting `predicted` with Jacobian
/// `jacobian` at the expansion point; about a nominal state the prediction adds
/// `jacobian · shift` (`shift = x̂ − x̄`, [`BeliefMut::expansion`]).
pub(crate) fn expanded_factor<const NY: usize, const N: usize>(
    (y, noise): (SVector<f64, NY>, SMatrix<f64, NY, NY>),
    mut predicted: SVector<f64, NY>,
    jacobian: SMatrix<f64, NY, N>,
    shift: Option<SVector<f64, N>>,
) -> Factor<Const<N>, Const<NY>> {
    if let Some(shift) = shift {
        predicted += jacobian * shift;
    }
    Factor {
        residual: y - predicted,
        jacobian,
        noise,
    }
}

/// A reading's values and noise at the sensor's compile-time size `NY`.
///
/// # Errors
/// [`InferenceError::SizeMismatch`] when the reading has another size.
pub(crate) fn fixed_reading<const NY: usize, const NU: usize, const NP: usize>(
    reading: &Reading<'_, NU, NP>,
) -> Result<(SVector<f64, NY>, SMatrix<f64, NY, NY>), CorrectionError> {
    if reading.y.len() != NY || reading.noise.shape() != (NY, NY) {
        return Err(InferenceError::SizeMismatch {
            what: "reading",
            expected: format!("{NY} values and a {NY}×{NY} R"),
            got: format!(
                "{} values, R {}×{}",
                reading.y.len(),
                reading.noise.nrows(),
                reading.noise.ncols()
            ),
        }
        .into());
    }
    Ok((
        SVector::<f64, NY>::from_column_slice(reading.y),
        SMatrix::<f64, NY, NY>::from_column_slice(reading.noise.as_slice()),
    ))
}

/// The names of `∂h/∂x`'s rows and columns in a shape error.
pub(crate) const JACOBIAN_X: (&str, &str) = (
    "rows of the measurement Jacobian (the outputs)",
    "columns of the measurement Jacobian (the states)",
);

/// The names of `∂h/∂p`'s rows and columns in a shape error.
pub(crate) const JACOBIAN_P: (&str, &str) = (
    "rows of the parameter Jacobian (the outputs)",
    "columns of the parameter Jacobian (the parameters)",
);

/// A Jacobian of `shape` where `expected` was due: the rows are compared first, then the
/// columns, each with its own name in the error.
pub(crate) fn check_shape(
    (rows, columns): (&'static str, &'static str),
    shape: (usize, usize),
    expected: (usize, usize),
) -> Result<(), ModelError> {
    check_dimensions([(rows, expected.0, shape.0), (columns, expected.1, shape.1)])
}

/// The first of `checks` — `(what, expected, got)` — whose sizes differ, as an error.
pub(crate) fn check_dimensions<const N: usize>(
    checks: [(&'static str, usize, usize); N],
) -> Result<(), ModelError> {
    match checks
        .into_iter()
        .find(|(_, expected, got)| expected != got)
    {
        Some((what, expected, got)) => Err(ModelError::Dimension {
            what,
            expected,
            got,
        }),
        None => Ok(()),
    }
}

/// Copies a prediction and its two Jacobians (`from`) into the caller's buffers (`to`), each of
/// which must have its length.
fn write_linearization(from: [&[f64]; 3], to: [&mut [f64]; 3]) -> Result<(), ModelError> {
    let what = [
        "predicted measurement",
        "measurement Jacobian",
        "parameter Jacobian",
    ];
    for ((what, from), to) in what.into_iter().zip(from).zip(to) {
        if from.len() != to.len() {
            return Err(ModelError::Dimension {
                what,
                expected: to.len(),
                got: from.len(),
            });
        }
        to.copy_from_slice(from);
    }
    Ok(())
}

/// [`ObservationModel::correct`] through run-time-sized matrices: the default for models that
/// do not know their output size at compile time.
///
/// # Errors
/// As [`ObservationModel::correct`].
pub(crate) fn correct_dynamic<O, const NX: usize, const NU: usize, const NP: usize>(
    model: &O,
    belief: BeliefMut<'_, NX>,
    reading: &Reading<'_, NU, NP>,
    how: SensorLinearization<'_, NX>,
) -> Result<SensorCorrection, CorrectionError>
where
    O: ObservationModel<NX, NU, NP> + ?Sized,
{
    let factor = match how {
        SensorLinearization::Unscented(rule) => {
            let points = sigma_points(&belief, rule)?;
            let images = points.images(|x| model.observe(x, reading.u, reading.p, reading.t))?;
            crate::inference::statistical_factor(
                &points,
                &belief.covariance(),
                &images,
                reading.y,
                reading.noise.clone(),
            )?
        }
        SensorLinearization::AtMean | SensorLinearization::About(_) => {
            let (at, shift) = belief.expansion(how);
            let lin = model.linearize(&at, reading.u, reading.p, reading.t)?;
            let h = OMatrix::<f64, Dyn, Const<NX>>::from_column_slice_generic(
                Dyn(lin.h.nrows()),
                Const::<NX>,
                lin.h.as_slice(),
            );
            let mut predicted = lin.y;
            if let Some(shift) = shift {
                predicted += &h * shift;
            }
            Factor {
                residual: DVector::from_column_slice(reading.y) - predicted,
                jacobian: h,
                noise: reading.noise.clone(),
            }
        }
    };
    apply(belief, &factor, reading.gate)
}

/// The sigma points of a belief (the square-root form's factor is its square root).
fn sigma_points<const NX: usize>(
    belief: &BeliefMut<'_, NX>,
    rule: SigmaRule,
) -> Result<SigmaPoints<Const<NX>>, InferenceError> {
    match belief {
        BeliefMut::Covariance { mean, cov } => SigmaPoints::new(mean, cov, rule),
        BeliefMut::SquareRoot { mean, sqrt_cov } => {
            SigmaPoints::from_square_root(mean, sqrt_cov, rule)
        }
    }
}

/// Applies a factor to a belief by the core's update for its form.
pub(crate) fn apply<const NX: usize, M: Dim>(
    belief: BeliefMut<'_, NX>,
    factor: &Factor<Const<NX>, M>,
    gate: Option<f64>,
) -> Result<SensorCorrection, CorrectionError>
where
    DefaultAllocator:
        Allocator<M> + Allocator<M, M> + Allocator<M, Const<NX>> + Allocator<Const<NX>, M>,
{
    let (mean, matrix, form) = belief.into_parts();
    let (nis, log_likelihood, accepted) = match form {
        CovarianceForm::Covariance => {
            let c = correct::<Const<NX>, M>(mean, matrix, factor, gate)?;
            (c.nis, c.log_likelihood, c.accepted)
        }
        CovarianceForm::SquareRoot => {
            let c = correct_square_root::<Const<NX>, M>(mean, matrix, factor, gate)?;
            (c.nis, c.log_likelihood, c.accepted)
        }
    };
    Ok(sensor_correction(factor, (nis, log_likelihood, accepted)))
}

/// What a sensor's correction reports: the factor's residual with the update's NIS,
/// log-likelihood and verdict.
fn sensor_correction<const NX: usize, M: Dim>(
    factor: &Factor<Const<NX>, M>,
    (nis, log_likelihood, accepted): (f64, f64, bool),
) -> SensorCorrection
where
    DefaultAllocator: Allocator<M> + Allocator<M, M> + Allocator<M, Const<NX>>,
{
    SensorCorrection {
        innovation: crate::Innovation::from(factor.residual.as_slice()),
        nis,
        log_likelihood,
        accepted,
    }
}

/// [`apply`], with the covariance form's update reusing `memo` ([`correct_reusing`]) when there
/// is one.
#[inline(always)]
pub(crate) fn apply_reusing<const NX: usize, M: Dim>(
    belief: BeliefMut<'_, NX>,
    factor: &Factor<Const<NX>, M>,
    gate: Option<f64>,
    memo: Option<&mut CorrectionMemo>,
) -> Result<SensorCorrection, CorrectionError>
where
    DefaultAllocator:
        Allocator<M> + Allocator<M, M> + Allocator<M, Const<NX>> + Allocator<Const<NX>, M>,
{
    match (belief, memo) {
        (BeliefMut::Covariance { mean, cov }, Some(memo)) => {
            let c = correct_reusing::<Const<NX>, M>(mean, cov, factor, gate, memo)?;
            Ok(sensor_correction(
                factor,
                (c.nis, c.log_likelihood, c.accepted),
            ))
        }
        // the square-root form keeps no memo
        (belief, _) => apply(belief, factor, gate),
    }
}

/// A named [`Measurement`] with `NY` outputs.
#[derive(Debug, Clone)]
pub struct SensorModel<M, const NY: usize> {
    name: String,
    model: M,
}

impl<M, const NY: usize> SensorModel<M, NY> {
    /// Names a measurement model.
    pub fn new(name: &str, model: M) -> Self {
        Self {
            name: name.to_string(),
            model,
        }
    }
}

impl<M, const NX: usize, const NU: usize, const NP: usize, const NY: usize>
    ObservationModel<NX, NU, NP> for SensorModel<M, NY>
where
    M: Measurement<NX, NU, NP, NY> + Send + Sync,
{
    fn name(&self) -> &str {
        &self.name
    }
    fn outputs(&self) -> Vec<Signal> {
        self.model.outputs().to_vec()
    }
    fn dimension(&self) -> usize {
        NY
    }
    fn observe(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<DVector<f64>, ModelError> {
        let y = self.model.observe(x, u, p, t)?;
        Ok(DVector::from_column_slice(y.as_slice()))
    }
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
    ) -> Result<ObservationLinearization, ModelError> {
        let lin = linearize_measurement(&self.model, x, u, p, t)?;
        Ok(ObservationLinearization {
            y: DVector::from_column_slice(lin.y.as_slice()),
            h: DMatrix::from_column_slice(NY, NX, lin.h.as_slice()),
            hp: DMatrix::from_column_slice(NY, NP, lin.hp.as_slice()),
        })
    }
    fn linearize_into(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        p: &SVector<f64, NP>,
        t: f64,
        y: &mut [f64],
        h: &mut [f64],
        hp: &mut [f64],
    ) -> Result<(), ModelError> {
        let lin = linearize_measurement(&self.model, x, u, p, t)?;
        write_linearization(
            [lin.y.as_slice(), lin.h.as_slice(), lin.hp.as_slice()],
            [y, h, hp],
        )
    }
    fn correct(
        &self,
        belief: BeliefMut<'_, NX>,
        reading: &Reading<'_, NU, NP>,
        how: SensorLinearization<'_, NX>,
    ) -> Result<SensorCorrection, CorrectionError> {
        let (y, noise) = fixed_reading::<NY, NU, NP>(reading)?;
        let factor = match how {
            SensorLinearization::Unscented(rule) => {
                let points = sigma_points(&belief, rule)?;
                let images =
                    points.images(|x| self.model.observe(x, reading.u, reading.p, reading.t))?;
                crate::inference::statistical_factor(
                    &points,
                    &belief.covariance(),
                    &images,
                    reading.y,
                    noise,
                )?
            }
            SensorLinearization::AtMean | SensorLinearization::About(_) => {
                let (at, shift) = belief.expansion(how);
                let lin =
                    linearize_measurement_state(&self.model, &at, reading.u, reading.p, reading.t)?;
                expanded_factor((y, noise), lin.y, lin.h, shift)
            }
        };
        apply(belief, &factor, reading.gate)
    }
    fn correct_reusing(
        &self,
        belief: BeliefMut<'_, NX>,
        reading: &Reading<'_, NU, NP>,
        how: SensorLinearization<'_, NX>,
        memo: &mut CorrectionMemo,
    ) -> Result<SensorCorrection, CorrectionError> {
        // an unscented factor moves with the mean: it never repeats
        if matches!(how, SensorLinearization::Unscented(_)) {
            return self.correct(belief, reading, how);
        }
        let (y, noise) = fixed_reading::<NY, NU, NP>(reading)?;
        let (at, shift) = belief.expansion(how);
        let lin = linearize_measurement_state(&self.model, &at, reading.u, reading.p, reading.t)?;
        let factor = expanded_factor((y, noise), lin.y, lin.h, shift);
        apply_reusing(belief, &factor, reading.gate, Some(memo))
    }
}
