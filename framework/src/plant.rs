//! Model traits: continuous-time plants, discrete-time transitions, and their glue.

use nalgebra::SVector;

use crate::{Integrator, ModelError, Scalar, Signal};

/// A continuous-time plant `ẋ = f(x, u, p, t)`.
///
/// Write [`Plant::derivative`] once, generic over [`Scalar`]; the framework runs it with `f64` to
/// simulate and with dual numbers to obtain exact Jacobians of the discretized step. `p` is a vector
/// of identifiable parameters (default none: `NP = 0`); the estimators can identify it.
///
/// # Example
/// A mass on a spring, `ẍ = −k x + u`, with stiffness `k` as the parameter:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{ModelError, Plant, Scalar, Signal};
///
/// struct Spring;
/// impl Plant<2, 1, 1> for Spring {
///     fn states(&self) -> [Signal; 2] { [Signal::new("x", "m"), Signal::new("v", "m/s")] }
///     fn inputs(&self) -> [Signal; 1] { [Signal::new("force", "N/kg")] }
///     fn parameters(&self) -> [Signal; 1] { [Signal::new("k", "1/s^2")] }
///     fn derivative<D: Scalar>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>, p: &SVector<D, 1>, _t: f64)
///         -> Result<SVector<D, 2>, ModelError> {
///         Ok(SVector::from([x[1], -p[0] * x[0] + u[0]]))
///     }
/// }
/// let dx = Spring.derivative(&SVector::from([1.0, 0.0]), &SVector::from([0.5]), &SVector::from([2.0]), 0.0)?;
/// assert_eq!(dx[1], -1.5);
/// # Ok::<(), ModelError>(())
/// ```
pub trait Plant<const NX: usize, const NU: usize, const NP: usize = 0> {
    /// Names and units of the state components.
    fn states(&self) -> [Signal; NX];
    /// Names and units of the input components.
    fn inputs(&self) -> [Signal; NU];
    /// Names and units of the parameters (default: `p0`, `p1`, … dimensionless).
    fn parameters(&self) -> [Signal; NP] {
        [Signal::new("p", ""); NP]
    }
    /// The time derivative of the state.
    ///
    /// # Errors
    /// A [`ModelError`] when the model is undefined at this point (domain, singularity).
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
    ) -> Result<SVector<D, NX>, ModelError>;
}

/// A discrete-time transition `x⁺ = F(x, u, p, t, dt)`.
///
/// This is what the estimators and controllers propagate. A continuous [`Plant`] becomes one
/// through [`Discretized`] (plant + integrator); models that are not ODEs (random walks,
/// augmentations, sampled-data maps) implement it directly.
///
/// # Example
/// A random-walk bias that the input does not touch:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{DiscretePlant, ModelError, Scalar, Signal};
/// struct Bias;
/// impl DiscretePlant<1, 0, 0> for Bias {
///     fn states(&self) -> [Signal; 1] { [Signal::new("bias", "m")] }
///     fn inputs(&self) -> [Signal; 0] { [] }
///     fn transition<D: Scalar>(&self, x: &SVector<D, 1>, _u: &SVector<D, 0>, _p: &SVector<D, 0>,
///         _t: f64, _dt: f64) -> Result<SVector<D, 1>, ModelError> { Ok(*x) }
/// }
/// let x1 = Bias.transition(&SVector::from([0.25]), &SVector::zeros(), &SVector::zeros(), 0.0, 0.1)?;
/// assert_eq!(x1[0], 0.25);
/// # Ok::<(), ModelError>(())
/// ```
pub trait DiscretePlant<const NX: usize, const NU: usize, const NP: usize = 0> {
    /// Names and units of the state components.
    fn states(&self) -> [Signal; NX];
    /// Names and units of the input components.
    fn inputs(&self) -> [Signal; NU];
    /// Names and units of the parameters.
    fn parameters(&self) -> [Signal; NP] {
        [Signal::new("p", ""); NP]
    }
    /// The state after a step of length `dt` from time `t`, input held constant.
    ///
    /// # Errors
    /// A [`ModelError`] for an invalid step or a model failure.
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, NX>, ModelError>;
}

/// A continuous plant discretized by a fixed-step integrator: a [`DiscretePlant`].
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{DiscretePlant, Discretized, Rk4};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Decay;
/// # impl Plant<1, 0> for Decay {
/// #     fn states(&self) -> [Signal; 1] { [Signal::new("y", "")] }
/// #     fn inputs(&self) -> [Signal; 0] { [] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 1>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(-*x) }
/// # }
/// let model = Discretized::new(Decay, Rk4);
/// let y = model.transition(&SVector::from([1.0]), &SVector::zeros(), &SVector::zeros(), 0.0, 0.1)?;
/// assert!((y[0] - (-0.1f64).exp()).abs() < 1e-7); // RK4 local error O(dt^5)
/// # Ok::<(), ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Discretized<P, I> {
    /// The continuous plant.
    pub plant: P,
    /// The fixed-step integrator used for each transition.
    pub integrator: I,
}

impl<P, I> Discretized<P, I> {
    /// Pairs a plant with an integrator.
    pub const fn new(plant: P, integrator: I) -> Self {
        Self { plant, integrator }
    }
}

impl<P, I, const NX: usize, const NU: usize, const NP: usize> DiscretePlant<NX, NU, NP>
    for Discretized<P, I>
where
    P: Plant<NX, NU, NP>,
    I: Integrator,
{
    fn states(&self) -> [Signal; NX] {
        self.plant.states()
    }
    fn inputs(&self) -> [Signal; NU] {
        self.plant.inputs()
    }
    fn parameters(&self) -> [Signal; NP] {
        self.plant.parameters()
    }
    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        self.integrator.step(&self.plant, x, u, p, t, dt)
    }
}

/// Checks that every component is finite, naming the first offender.
///
/// # Errors
/// [`ModelError::NonFinite`] with the signal name and time.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{plant::ensure_finite, Signal};
/// let names = [Signal::new("a", ""), Signal::new("b", "")];
/// let err = ensure_finite(&SVector::from([1.0, f64::NAN]), &names, "state", 0.5).unwrap_err();
/// assert!(err.to_string().contains("`b`"));
/// ```
pub fn ensure_finite<D: Scalar, const N: usize>(
    v: &SVector<D, N>,
    names: &[Signal; N],
    what: &'static str,
    t: f64,
) -> Result<(), ModelError> {
    for (value, signal) in v.iter().zip(names.iter()) {
        if !value.re().is_finite() {
            return Err(ModelError::NonFinite {
                what,
                name: signal.name,
                t,
            });
        }
    }
    Ok(())
}

/// Constant states driven only by process noise: `x_{k+1} = x_k` (a random walk once the
/// estimator adds its `Q`). The model of slowly varying disturbances and biases, and of the
/// controls in observed control.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{DiscretePlant, RandomWalk, Signal};
/// let walk = RandomWalk::<2, 1>::new([Signal::new("dx", "m"), Signal::new("dy", "m")], [Signal::new("u", "")]);
/// let x = SVector::from([1.0, 2.0]);
/// assert_eq!(walk.transition(&x, &SVector::zeros(), &SVector::<f64, 0>::zeros(), 0.0, 0.1)?, x);
/// # Ok::<(), steer_framework::ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomWalk<const NX: usize, const NU: usize> {
    states: [Signal; NX],
    inputs: [Signal; NU],
}

impl<const NX: usize, const NU: usize> RandomWalk<NX, NU> {
    /// A random walk with named states and (ignored) inputs.
    pub fn new(states: [Signal; NX], inputs: [Signal; NU]) -> Self {
        Self { states, inputs }
    }
}

impl<const NX: usize, const NU: usize, const NP: usize> DiscretePlant<NX, NU, NP>
    for RandomWalk<NX, NU>
{
    fn states(&self) -> [Signal; NX] {
        self.states
    }

    fn inputs(&self) -> [Signal; NU] {
        self.inputs
    }

    fn transition<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        _u: &SVector<D, NU>,
        _p: &SVector<D, NP>,
        _t: f64,
        dt: f64,
    ) -> Result<SVector<D, NX>, ModelError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ModelError::InvalidStep { dt });
        }
        Ok(*x)
    }
}
