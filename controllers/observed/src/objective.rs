//! Objectives as pseudo-measurements (Table I of the paper): a residual `r_k`, its sensitivity
//! `H_k = ∂h/∂χ` and a covariance `R̀_k`, evaluated at the prior augmented state of each horizon
//! step.

use std::sync::Arc;

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DMatrix, DVector, DefaultAllocator, Dim, Dyn, OVector, SMatrix, SVector};
use steer_framework::num_dual::HyperDual64;
use steer_framework::{Measurement, ModelError, Scalar, linearize_measurement};

use super::linalg::spd_inverse;

/// One horizon step's pseudo-measurement: the update `χ⁺ = χ⁻ + K r` with
/// `K = P Hᵀ (H P Hᵀ + R̀)⁻¹`.
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// let m = steer_observed_control::PseudoMeasurement {
///     residual: DVector::from_vec(vec![1.0]),
///     sensitivity: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
///     covariance: DMatrix::identity(1, 1),
/// };
/// assert_eq!(m.residual.len(), m.sensitivity.nrows());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PseudoMeasurement {
    /// `r_k` (µ).
    pub residual: DVector<f64>,
    /// `H_k` (µ × η, η = NX + NU).
    pub sensitivity: DMatrix<f64>,
    /// `R̀_k` (µ × µ, symmetric positive definite).
    pub covariance: DMatrix<f64>,
}

/// An objective seen by observed control: the pseudo-measurement of horizon step `k` (time `t`)
/// at the prior mean `(x, u)` of that step.
pub trait Objective<const NX: usize, const NU: usize>: Send + Sync {
    /// The pseudo-measurement at horizon step `k`.
    ///
    /// # Errors
    /// A [`ModelError`] when the objective is undefined at this point.
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Result<PseudoMeasurement, ModelError>;
}

/// A reference `z_k` as a function of the horizon step and its time.
pub type ReferenceFn = Arc<dyn Fn(usize, f64) -> DVector<f64> + Send + Sync>;

/// The quadratic mode (Table I a): `r = z_k − H χ`, `R̀ = W⁻¹`, for the cost
/// `Σ ‖z_k − H χ_k‖²_W`. With `H = I` and `W = [[Q, M], [Mᵀ, R]]` this is the LQR cost (11).
/// Rows listed in `angle_rows` have their residual wrapped to (−π, π].
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector, SVector};
/// use steer_observed_control::{Objective, QuadraticTracking};
/// // penalize x (weight 10) of a 1-state, 1-input system toward 2
/// let obj = QuadraticTracking::new(DMatrix::from_row_slice(1, 2, &[1.0, 0.0]), DMatrix::from_element(1, 1, 10.0),
///     |_, _| DVector::from_vec(vec![2.0]))?;
/// let m = Objective::<1, 1>::measure(&obj, 0, 0.0, &SVector::from([0.5]), &SVector::zeros())?;
/// assert_eq!(m.residual[0], 1.5);
/// assert!((m.covariance[(0, 0)] - 0.1).abs() < 1e-15);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Clone)]
pub struct QuadraticTracking {
    selection: DMatrix<f64>,
    covariance: DMatrix<f64>,
    reference: ReferenceFn,
    angle_rows: Vec<usize>,
}

impl std::fmt::Debug for QuadraticTracking {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QuadraticTracking")
            .field("selection", &self.selection)
            .field("covariance", &self.covariance)
            .field("angle_rows", &self.angle_rows)
            .finish_non_exhaustive()
    }
}

fn weight_covariance(weight: &DMatrix<f64>) -> Result<DMatrix<f64>, ModelError> {
    spd_inverse(weight, 0, "weight").map_err(|_| ModelError::InvalidParameter {
        name: "weight",
        value: weight.determinant(),
        why: "the weight W must be symmetric positive definite (its inverse is R̀)",
    })
}

impl QuadraticTracking {
    /// A tracking objective with selection `H` (µ × η), weight `W` (µ × µ, positive definite)
    /// and reference `z(k, t)` (µ).
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] for a weight that is not positive definite or sizes that
    /// do not match.
    pub fn new(
        selection: DMatrix<f64>,
        weight: DMatrix<f64>,
        reference: impl Fn(usize, f64) -> DVector<f64> + Send + Sync + 'static,
    ) -> Result<Self, ModelError> {
        if weight.nrows() != selection.nrows() || !weight.is_square() {
            return Err(ModelError::Dimension {
                what: "weight W (µ × µ with µ the rows of H)",
                expected: selection.nrows(),
                got: weight.nrows(),
            });
        }
        Ok(Self {
            covariance: weight_covariance(&weight)?,
            selection,
            reference: Arc::new(reference),
            angle_rows: Vec::new(),
        })
    }

    /// Wraps the residual of these rows to (−π, π] (angles).
    ///
    /// # Example
    /// ```
    /// use nalgebra::{DMatrix, DVector, SVector};
    /// use steer_observed_control::{Objective, QuadraticTracking};
    /// let obj = QuadraticTracking::new(DMatrix::from_row_slice(1, 2, &[1.0, 0.0]), DMatrix::identity(1, 1),
    ///     |_, _| DVector::from_vec(vec![0.0]))?.with_angle_rows(vec![0]);
    /// let m = Objective::<1, 1>::measure(&obj, 0, 0.0, &SVector::from([1.5 * std::f64::consts::PI]), &SVector::zeros())?;
    /// assert!((m.residual[0] - 0.5 * std::f64::consts::PI).abs() < 1e-12);
    /// # Ok::<(), steer_framework::ModelError>(())
    /// ```
    pub fn with_angle_rows(mut self, rows: Vec<usize>) -> Self {
        self.angle_rows = rows;
        self
    }
}

fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor();
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

/// The augmented state `χ = [x; u]` (the inverse of `ControlProblem::split`).
pub(crate) fn stack<const NX: usize, const NU: usize, A: Dim>(
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
) -> OVector<f64, A>
where
    DefaultAllocator: Allocator<A>,
{
    OVector::from_iterator_generic(
        A::from_usize(NX + NU),
        Const::<1>,
        x.iter().chain(u.iter()).copied(),
    )
}

impl<const NX: usize, const NU: usize> Objective<NX, NU> for QuadraticTracking {
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Result<PseudoMeasurement, ModelError> {
        if self.selection.ncols() != NX + NU {
            return Err(ModelError::Dimension {
                what: "selection H columns (η = NX + NU)",
                expected: NX + NU,
                got: self.selection.ncols(),
            });
        }
        let z = (self.reference)(k, t);
        if z.len() != self.selection.nrows() {
            return Err(ModelError::Dimension {
                what: "reference z_k",
                expected: self.selection.nrows(),
                got: z.len(),
            });
        }
        let mut residual = z - &self.selection * stack::<NX, NU, Dyn>(x, u);
        for &row in &self.angle_rows {
            if let Some(r) = residual.get_mut(row) {
                *r = wrap(*r);
            }
        }
        Ok(PseudoMeasurement {
            residual,
            sensitivity: self.selection.clone(),
            covariance: self.covariance.clone(),
        })
    }
}

/// Output tracking through any framework [`Measurement`] `y = h(x, u)` (the quadratic mode with
/// a nonlinear output, Gauss–Newton): `r = y_ref(k, t) − h(x, u)`, `H = [∂h/∂x, ∂h/∂u]` by AD,
/// `R̀ = W⁻¹`.
///
/// # Example
/// ```
/// use nalgebra::{SMatrix, SVector};
/// use steer_observed_control::{Objective, OutputTracking};
/// use steer_framework::{Measurement, ModelError, Scalar, Signal};
/// struct Square; // y = x²
/// impl Measurement<1, 1, 0, 1> for Square {
///     fn outputs(&self) -> [Signal; 1] { [Signal::new("y", "")] }
///     fn observe<D: Scalar>(&self, x: &SVector<D, 1>, _: &SVector<D, 1>, _: &SVector<D, 0>, _: f64) -> Result<SVector<D, 1>, ModelError> {
///         Ok(SVector::from([x[0] * x[0]]))
///     }
/// }
/// let obj = OutputTracking::new(Square, SMatrix::<f64, 1, 1>::identity(), |_, _| SVector::from([4.0]))?;
/// let m = obj.measure(0, 0.0, &SVector::from([3.0]), &SVector::zeros())?;
/// assert_eq!((m.residual[0], m.sensitivity[(0, 0)]), (-5.0, 6.0));
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
pub struct OutputTracking<M, const NY: usize> {
    measurement: M,
    covariance: DMatrix<f64>,
    reference: Arc<dyn Fn(usize, f64) -> SVector<f64, NY> + Send + Sync>,
}

impl<M, const NY: usize> OutputTracking<M, NY> {
    /// Tracks `reference(k, t)` with weight `W` (NY × NY, positive definite).
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] for a weight that is not positive definite.
    pub fn new(
        measurement: M,
        weight: SMatrix<f64, NY, NY>,
        reference: impl Fn(usize, f64) -> SVector<f64, NY> + Send + Sync + 'static,
    ) -> Result<Self, ModelError> {
        let w = DMatrix::from_column_slice(NY, NY, weight.as_slice());
        Ok(Self {
            measurement,
            covariance: weight_covariance(&w)?,
            reference: Arc::new(reference),
        })
    }

    /// The wrapped measurement model.
    ///
    /// # Example
    /// ```
    /// use nalgebra::{SMatrix, SVector};
    /// use steer_framework::{Measurement, ModelError, Scalar, Signal};
    /// use steer_observed_control::OutputTracking;
    /// struct Square; // y = x²
    /// impl Measurement<1, 1, 0, 1> for Square {
    ///     fn outputs(&self) -> [Signal; 1] { [Signal::new("y", "")] }
    ///     fn observe<D: Scalar>(&self, x: &SVector<D, 1>, _: &SVector<D, 1>, _: &SVector<D, 0>, _: f64) -> Result<SVector<D, 1>, ModelError> {
    ///         Ok(SVector::from([x[0] * x[0]]))
    ///     }
    /// }
    /// let obj = OutputTracking::new(Square, SMatrix::<f64, 1, 1>::identity(), |_, _| SVector::from([4.0]))?;
    /// assert_eq!(obj.measurement().outputs()[0].name, "y");
    /// # Ok::<(), ModelError>(())
    /// ```
    pub fn measurement(&self) -> &M {
        &self.measurement
    }
}

impl<M, const NX: usize, const NU: usize, const NY: usize> Objective<NX, NU>
    for OutputTracking<M, NY>
where
    M: Measurement<NX, NU, 0, NY> + Send + Sync,
{
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Result<PseudoMeasurement, ModelError> {
        let lin = linearize_measurement(&self.measurement, x, u, &SVector::<f64, 0>::zeros(), t)?;
        let z = (self.reference)(k, t);
        let mut h = DMatrix::zeros(NY, NX + NU);
        h.view_mut((0, 0), (NY, NX)).copy_from(&lin.h);
        h.view_mut((0, NX), (NY, NU)).copy_from(&lin.hu);
        Ok(PseudoMeasurement {
            residual: DVector::from_column_slice((z - lin.y).as_slice()),
            sensitivity: h,
            covariance: self.covariance.clone(),
        })
    }
}

/// A scalar stage cost `J_k(x, u)`, written once over [`Scalar`] so its gradient and Hessian come
/// from automatic differentiation (for the SQP-like and gradient modes).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_observed_control::StageCost;
/// use steer_framework::{ModelError, Scalar};
/// struct Energy;
/// impl StageCost<1, 1> for Energy {
///     fn cost<D: Scalar>(&self, _k: usize, _t: f64, x: &SVector<D, 1>, u: &SVector<D, 1>) -> Result<D, ModelError> {
///         Ok(x[0] * x[0] * 5.0 + u[0] * u[0])
///     }
/// }
/// assert_eq!(Energy.cost(0, 0.0, &SVector::from([1.0]), &SVector::from([2.0]))?, 9.0);
/// # Ok::<(), ModelError>(())
/// ```
pub trait StageCost<const NX: usize, const NU: usize>: Send + Sync {
    /// The stage cost at horizon step `k`.
    ///
    /// # Errors
    /// A [`ModelError`] when the cost is undefined at this point.
    fn cost<D: Scalar>(
        &self,
        k: usize,
        t: f64,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
    ) -> Result<D, ModelError>;
}

/// Gradient and Hessian of a stage cost in `χ = [x; u]` by hyper-dual numbers (one evaluation
/// per pair `i ≤ j`: exact second derivatives).
fn gradient_hessian<C, const NX: usize, const NU: usize>(
    cost: &C,
    k: usize,
    t: f64,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
) -> Result<(DVector<f64>, DMatrix<f64>), ModelError>
where
    C: StageCost<NX, NU>,
{
    let n = NX + NU;
    let chi = stack::<NX, NU, Dyn>(x, u);
    let mut g = DVector::zeros(n);
    let mut h = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in i..n {
            let seed = |l: usize| {
                let mut v = HyperDual64::from_re(chi[l]);
                if l == i {
                    v.eps1 = 1.0;
                }
                if l == j {
                    v.eps2 = 1.0;
                }
                v
            };
            let xs = SVector::<HyperDual64, NX>::from_fn(|l, _| seed(l));
            let us = SVector::<HyperDual64, NU>::from_fn(|l, _| seed(NX + l));
            let v = cost.cost(k, t, &xs, &us)?;
            if j == i {
                g[i] = v.eps1;
            }
            h[(i, j)] = v.eps1eps2;
            h[(j, i)] = v.eps1eps2;
        }
    }
    if g.iter().chain(h.iter()).any(|v| !v.is_finite()) {
        return Err(ModelError::NonFinite {
            what: "output",
            name: "cost gradient or Hessian",
            t,
        });
    }
    Ok((g, h))
}

/// The SQP-like mode (Table I b): one Newton step per horizon step, `r = −(∇²J)⁻¹ ∇J` with
/// `H = I` and `R̀ = (∇²J)⁻¹`. A rank-deficient Hessian (costs that ignore some states or
/// controls) is handled as the paper's remark suggests: only its range is measured
/// (`H = V_rᵀ`, `r = −Λ_r⁻¹ V_rᵀ ∇J`, `R̀ = Λ_r⁻¹` over the eigenpairs with λ > 1e-12 λ_max);
/// a Hessian with a negative eigenvalue is rejected (no minimum there).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_observed_control::{Objective, Sqp, StageCost};
/// use steer_framework::{ModelError, Scalar};
/// struct Quad; // J = 5 (x − 2)²: the Newton step from x = 0 is +2
/// impl StageCost<1, 1> for Quad {
///     fn cost<D: Scalar>(&self, _: usize, _: f64, x: &SVector<D, 1>, _: &SVector<D, 1>) -> Result<D, ModelError> {
///         Ok((x[0] - 2.0) * (x[0] - 2.0) * 5.0)
///     }
/// }
/// let m = Sqp(Quad).measure(0, 0.0, &SVector::from([0.0]), &SVector::from([0.0]))?;
/// assert_eq!(m.residual.len(), 1); // only x is measured
/// assert!((m.residual[0].abs() - 2.0).abs() < 1e-12 && (m.covariance[(0, 0)] - 0.1).abs() < 1e-12);
/// # Ok::<(), ModelError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Sqp<C>(pub C);

impl<C, const NX: usize, const NU: usize> Objective<NX, NU> for Sqp<C>
where
    C: StageCost<NX, NU>,
{
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Result<PseudoMeasurement, ModelError> {
        let (g, h) = gradient_hessian(&self.0, k, t, x, u)?;
        let eig = nalgebra::SymmetricEigen::try_new(h, f64::EPSILON, 10_000).ok_or(
            ModelError::Domain {
                what: "the stage cost's Hessian eigen-decomposition did not converge",
                t,
            },
        )?;
        let max = eig.eigenvalues.iter().fold(0.0_f64, |a, b| a.max(b.abs()));
        if eig.eigenvalues.iter().any(|&l| l < -1e-12 * max) {
            return Err(ModelError::Domain {
                what: "the stage cost's Hessian has a negative eigenvalue (no minimum for an SQP step)",
                t,
            });
        }
        let kept: Vec<usize> = (0..eig.eigenvalues.len())
            .filter(|&i| eig.eigenvalues[i] > 1e-12 * max)
            .collect();
        let sensitivity =
            DMatrix::from_fn(kept.len(), NX + NU, |r, c| eig.eigenvectors[(c, kept[r])]);
        let residual = DVector::from_fn(kept.len(), |r, _| {
            -(sensitivity.row(r) * &g)[0] / eig.eigenvalues[kept[r]]
        });
        let covariance = DMatrix::from_fn(kept.len(), kept.len(), |r, c| {
            if r == c {
                1.0 / eig.eigenvalues[kept[r]]
            } else {
                0.0
            }
        });
        Ok(PseudoMeasurement {
            residual,
            sensitivity,
            covariance,
        })
    }
}

/// The gradient-based mode (Table I c): `r = −∇J`, `H = ∇²J`, `R̀ = α I`; `α` acts like a
/// gradient-descent step size (the paper's cart-pole uses α = 1).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_observed_control::{GradientDescent, Objective, StageCost};
/// use steer_framework::{ModelError, Scalar};
/// struct Quad;
/// impl StageCost<1, 1> for Quad {
///     fn cost<D: Scalar>(&self, _: usize, _: f64, x: &SVector<D, 1>, _: &SVector<D, 1>) -> Result<D, ModelError> {
///         Ok((x[0] - 2.0) * (x[0] - 2.0) * 5.0)
///     }
/// }
/// let m = GradientDescent { cost: Quad, alpha: 1.0 }.measure(0, 0.0, &SVector::from([0.0]), &SVector::from([0.0]))?;
/// assert_eq!((m.residual[0], m.sensitivity[(0, 0)]), (20.0, 10.0));
/// # Ok::<(), ModelError>(())
/// ```
#[derive(Debug, Clone)]
pub struct GradientDescent<C> {
    /// The stage cost.
    pub cost: C,
    /// The pseudo-measurement variance α (> 0).
    pub alpha: f64,
}

impl<C, const NX: usize, const NU: usize> Objective<NX, NU> for GradientDescent<C>
where
    C: StageCost<NX, NU>,
{
    fn measure(
        &self,
        k: usize,
        t: f64,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Result<PseudoMeasurement, ModelError> {
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(ModelError::InvalidParameter {
                name: "alpha",
                value: self.alpha,
                why: "the gradient mode's variance α must be finite and > 0",
            });
        }
        let (g, h) = gradient_hessian(&self.cost, k, t, x, u)?;
        Ok(PseudoMeasurement {
            residual: -g,
            sensitivity: h,
            covariance: DMatrix::identity(NX + NU, NX + NU) * self.alpha,
        })
    }
}
