//! Explicit Runge–Kutta integrators written for this project.
//!
//! - Fixed step, generic over the [`Scalar`]: [`Euler`], [`Rk4`], [`Dopri5`] (5th-order weights),
//!   [`Dop853`] (8th-order weights), and [`Substeps`] to take several sub-steps per step. Run with
//!   dual numbers they give the exact Jacobian of the discrete map the filters propagate.
//! - Adaptive on `f64` ([`integrate_adaptive`]): DOPRI5 and DOP853 with error control and an exact
//!   end point, for truth simulation.
//!
//! Inputs are held constant over a step (zero-order hold); `t` and `dt` are plain `f64` seconds.

mod adaptive;
pub mod tableau;

pub use adaptive::{AdaptiveMethod, AdaptiveSettings, AdaptiveStats, integrate_adaptive};

use nalgebra::SVector;

use crate::{ModelError, Plant, Scalar, plant::ensure_finite};
use tableau::Tableau;

/// A one-step method `x(t + dt) ≈ Φ(x(t), u, p, t, dt)` for a [`Plant`].
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{Integrator, Rk4};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Decay;
/// # impl Plant<1, 0> for Decay {
/// #     fn states(&self) -> [Signal; 1] { [Signal::new("y", "")] }
/// #     fn inputs(&self) -> [Signal; 0] { [] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 1>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(-*x) }
/// # }
/// let y = Rk4.step(&Decay, &SVector::from([1.0]), &SVector::zeros(), &SVector::zeros(), 0.0, 0.5)?;
/// // RK4 on y' = -y reproduces the Taylor series of e^{-dt} to 4th order
/// let dt: f64 = 0.5;
/// let taylor = 1.0 - dt + dt * dt / 2.0 - dt.powi(3) / 6.0 + dt.powi(4) / 24.0;
/// assert!((y[0] - taylor).abs() < 1e-15);
/// # Ok::<(), ModelError>(())
/// ```
pub trait Integrator {
    /// Short name, e.g. `rk4`.
    fn name(&self) -> &'static str;

    /// Advances the state by `dt` seconds with the input held constant.
    ///
    /// # Errors
    /// [`ModelError::InvalidStep`] when `dt` is not finite and positive, a model error, or
    /// [`ModelError::NonFinite`] when the result is not finite.
    fn step<P, D, const NX: usize, const NU: usize, const NP: usize>(
        &self,
        plant: &P,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, NX>, ModelError>
    where
        P: Plant<NX, NU, NP>,
        D: Scalar;
}

/// Validates a step size.
pub(crate) fn check_step(dt: f64) -> Result<(), ModelError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(ModelError::InvalidStep { dt })
    }
}

/// The first `count` stage derivatives `k_i = f(x + dt Σ_j a_ij k_j, u, p, t + c_i dt)` of an
/// explicit RK step (the rest stay zero); `first` is a known `k_0` (first-same-as-last methods).
/// Shared by the fixed-step methods (any scalar) and the adaptive pairs (`f64`).
#[expect(
    clippy::too_many_arguments,
    reason = "tableau, plant, state, known stage, count, input, parameters, time, step"
)]
pub(crate) fn rk_stages<P, D, const S: usize, const NX: usize, const NU: usize, const NP: usize>(
    tab: &Tableau<S>,
    plant: &P,
    x: &SVector<D, NX>,
    first: Option<SVector<D, NX>>,
    count: usize,
    u: &SVector<D, NU>,
    p: &SVector<D, NP>,
    t: f64,
    dt: f64,
) -> Result<[SVector<D, NX>; S], ModelError>
where
    P: Plant<NX, NU, NP>,
    D: Scalar,
{
    let mut k = [SVector::<D, NX>::zeros(); S];
    for i in 0..count.min(S) {
        if i == 0
            && let Some(k0) = first
        {
            k[0] = k0;
            continue;
        }
        let mut xi = *x;
        for (j, kj) in k.iter().enumerate().take(i) {
            let a = tab.a[i][j];
            if a != 0.0 {
                let w = a * dt;
                xi.zip_apply(kj, |xv, kv| *xv += kv * w); // dual × f64: cheaper than dual × dual
            }
        }
        k[i] = plant.derivative(&xi, u, p, t + tab.c[i] * dt)?;
    }
    Ok(k)
}

/// One explicit RK step with tableau `tab` (shared by every fixed-step method).
fn explicit_rk_step<P, D, const S: usize, const NX: usize, const NU: usize, const NP: usize>(
    tab: &Tableau<S>,
    plant: &P,
    x: &SVector<D, NX>,
    u: &SVector<D, NU>,
    p: &SVector<D, NP>,
    t: f64,
    dt: f64,
) -> Result<SVector<D, NX>, ModelError>
where
    P: Plant<NX, NU, NP>,
    D: Scalar,
{
    check_step(dt)?;
    let k = rk_stages(tab, plant, x, None, S, u, p, t, dt)?;
    let mut next = *x;
    for (kb, &b) in k.iter().zip(tab.b.iter()) {
        if b != 0.0 {
            let w = b * dt;
            next.zip_apply(kb, |xv, kv| *xv += kv * w);
        }
    }
    if next.iter().any(|v| !v.re().is_finite()) {
        ensure_finite(&next, &plant.states(), "state", t + dt)?;
    }
    Ok(next)
}

macro_rules! fixed_step_method {
    ($(#[$doc:meta])* $name:ident, $tab:expr, $label:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct $name;

        impl Integrator for $name {
            fn name(&self) -> &'static str {
                $label
            }
            fn step<P, D, const NX: usize, const NU: usize, const NP: usize>(
                &self,
                plant: &P,
                x: &SVector<D, NX>,
                u: &SVector<D, NU>,
                p: &SVector<D, NP>,
                t: f64,
                dt: f64,
            ) -> Result<SVector<D, NX>, ModelError>
            where
                P: Plant<NX, NU, NP>,
                D: Scalar,
            {
                explicit_rk_step(&$tab, plant, x, u, p, t, dt)
            }
        }
    };
}

fixed_step_method!(
    /// Forward Euler (order 1, 1 evaluation per step).
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Euler, Integrator};
    /// assert_eq!(Euler.name(), "euler");
    /// ```
    Euler,
    tableau::EULER,
    "euler"
);
fixed_step_method!(
    /// Classical Runge–Kutta (order 4, 4 evaluations per step).
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Integrator, Rk4};
    /// assert_eq!(Rk4.name(), "rk4");
    /// ```
    Rk4,
    tableau::RK4,
    "rk4"
);
fixed_step_method!(
    /// Dormand–Prince 5th-order weights at a fixed step (order 5, 6 evaluations per step).
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Dopri5, Integrator};
    /// assert_eq!(Dopri5.name(), "dopri5");
    /// ```
    Dopri5,
    tableau::DOPRI5,
    "dopri5"
);
fixed_step_method!(
    /// Dormand–Prince 8th-order weights at a fixed step (order 8, 12 evaluations per step).
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Dop853, Integrator};
    /// assert_eq!(Dop853.name(), "dop853");
    /// ```
    Dop853,
    tableau::DOP853,
    "dop853"
);

/// Takes `n` equal sub-steps of an inner method per step (finer integration, same interface).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{Euler, Integrator, Substeps};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Decay;
/// # impl Plant<1, 0> for Decay {
/// #     fn states(&self) -> [Signal; 1] { [Signal::new("y", "")] }
/// #     fn inputs(&self) -> [Signal; 0] { [] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 1>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(-*x) }
/// # }
/// let fine = Substeps::new(Euler, 4)?;
/// let y = fine.step(&Decay, &SVector::from([1.0]), &SVector::zeros(), &SVector::zeros(), 0.0, 1.0)?;
/// assert!((y[0] - 0.75f64.powi(4)).abs() < 1e-15); // (1 - 1/4)^4
/// # Ok::<(), ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Substeps<I> {
    inner: I,
    count: usize,
}

impl<I: Integrator> Substeps<I> {
    /// `count` sub-steps of `inner` per step.
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] when `count` is 0.
    ///
    /// # Example
    /// ```
    /// use steer_framework::{Rk4, Substeps};
    /// assert!(Substeps::new(Rk4, 0).is_err());
    /// assert_eq!(Substeps::new(Rk4, 3).unwrap().count(), 3);
    /// ```
    pub fn new(inner: I, count: usize) -> Result<Self, ModelError> {
        if count == 0 {
            return Err(ModelError::InvalidParameter {
                name: "substeps",
                value: 0.0,
                why: "at least one sub-step is needed",
            });
        }
        Ok(Self { inner, count })
    }

    /// Number of sub-steps per step.
    pub fn count(&self) -> usize {
        self.count
    }
}

impl<I: Integrator> Integrator for Substeps<I> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn step<P, D, const NX: usize, const NU: usize, const NP: usize>(
        &self,
        plant: &P,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
        t: f64,
        dt: f64,
    ) -> Result<SVector<D, NX>, ModelError>
    where
        P: Plant<NX, NU, NP>,
        D: Scalar,
    {
        check_step(dt)?;
        let h = dt / self.count as f64;
        let mut state = *x;
        for i in 0..self.count {
            state = self.inner.step(plant, &state, u, p, t + i as f64 * h, h)?;
        }
        Ok(state)
    }
}
