//! Jacobians of discrete transitions and measurements, by automatic differentiation (exact) or
//! central finite differences (fallback and check), and [`check_jacobians`] for plant authors.
//!
//! The AD path propagates up to 16 Jacobian columns per evaluation with `DualSVec64` duals
//! (docs/decisions/0003: one 16-wide pass through the magnetic needle's RK4 step costs ~1.3 µs,
//! 15 scalar `Dual64` passes ~4.3 µs), and it stays allocation-free.

use nalgebra::{SMatrix, SVector};
use num_dual::{Derivative, DualSVec64};
use serde::Serialize;

use crate::{DiscretePlant, Measurement, ModelError, Scalar, Signal};

/// A discrete transition and its Jacobians at one point: `x⁺ ≈ next + A δx + B δu + Dp δp`.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{linearize, Discretized, Euler};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Decay;
/// # impl Plant<1, 1, 1> for Decay {
/// #     fn states(&self) -> [Signal; 1] { [Signal::new("y", "")] }
/// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("u", "")] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>, p: &SVector<D, 1>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([-p[0] * x[0] + u[0]])) }
/// # }
/// // Euler on y' = -k y + u: y⁺ = y + dt(-k y + u), so A = 1 - k dt, B = dt, Dp = -y dt
/// let lin = linearize(&Discretized::new(Decay, Euler), &SVector::from([2.0]), &SVector::from([0.0]),
///     &SVector::from([3.0]), 0.0, 0.1)?;
/// assert!((lin.a[(0, 0)] - 0.7).abs() < 1e-15);
/// assert!((lin.b[(0, 0)] - 0.1).abs() < 1e-15);
/// assert!((lin.dp[(0, 0)] + 0.2).abs() < 1e-15);
/// # Ok::<(), ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Linearization<const NX: usize, const NU: usize, const NP: usize> {
    /// The transition's value `F(x, u, p, t, dt)`.
    pub next: SVector<f64, NX>,
    /// `∂F/∂x`.
    pub a: SMatrix<f64, NX, NX>,
    /// `∂F/∂u`.
    pub b: SMatrix<f64, NX, NU>,
    /// `∂F/∂p`.
    pub dp: SMatrix<f64, NX, NP>,
}

/// A measurement and its Jacobians at one point: `y ≈ y0 + H δx + Hu δu + Hp δp`.
///
/// # Example
/// A range sensor `y = |x| + u` at `x = (3, 4)`: `H = xᵀ/|x| = (0.6, 0.8)`, `Hu = 1`:
/// ```
/// use nalgebra::SVector;
/// use steer_framework::linearize_measurement;
/// # use steer_framework::{Measurement, ModelError, Scalar, Signal};
/// # struct Range;
/// # impl Measurement<2, 1, 0, 1> for Range {
/// #     fn outputs(&self) -> [Signal; 1] { [Signal::new("r", "m")] }
/// #     fn observe<D: Scalar>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([(x[0] * x[0] + x[1] * x[1]).sqrt() + u[0]])) }
/// # }
/// let lin = linearize_measurement(&Range, &SVector::from([3.0, 4.0]), &SVector::from([0.5]), &SVector::zeros(), 0.0)?;
/// assert!((lin.y[0] - 5.5).abs() < 1e-15);
/// assert!((lin.h[(0, 0)] - 0.6).abs() < 1e-15 && (lin.h[(0, 1)] - 0.8).abs() < 1e-15);
/// assert_eq!((lin.hu[(0, 0)], lin.hp.len()), (1.0, 0));
/// # Ok::<(), ModelError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeasurementLinearization<
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NY: usize,
> {
    /// The predicted measurement `h(x, u, p, t)`.
    pub y: SVector<f64, NY>,
    /// `∂h/∂x`.
    pub h: SMatrix<f64, NY, NX>,
    /// `∂h/∂u`.
    pub hu: SMatrix<f64, NY, NU>,
    /// `∂h/∂p`.
    pub hp: SMatrix<f64, NY, NP>,
}

/// The widest dual of one pass: models with more than 16 columns take several passes.
const WIDE: usize = 16;

// `ad_blocks` lists the widths 1 … 16 by hand.
const _: () = assert!(WIDE == 16);

type Wide<const W: usize> = DualSVec64<W>;

/// Seeds `v`, whose columns start at `offset` in the stacked `[x; u; p]` ordering, for the pass
/// covering columns `first .. min(first + W, end)`.
fn seed<const N: usize, const W: usize>(
    v: &SVector<f64, N>,
    offset: usize,
    first: usize,
    end: usize,
) -> SVector<Wide<W>, N> {
    let seeded = first..(first + W).min(end);
    SVector::from_fn(|i, _| {
        let column = offset + i;
        let eps = if seeded.contains(&column) {
            // the unit vector of this column within the pass (`column − first < W`)
            Derivative::some(SVector::from_fn(|k, _| {
                if k + first == column { 1.0 } else { 0.0 }
            }))
        } else {
            Derivative::none()
        };
        Wide::<W>::new(v[i], eps)
    })
}

/// Copies the derivative parts of `out` into the Jacobian columns `first .. min(first + W, end)`.
fn scatter<const R: usize, const W: usize>(
    out: &SVector<Wide<W>, R>,
    first: usize,
    end: usize,
    mut put: impl FnMut(usize, usize, f64),
) {
    for (i, d) in out.iter().enumerate() {
        if let Some(eps) = d.eps.0.as_ref() {
            for k in 0..W.min(end - first) {
                put(i, first + k, eps[k]);
            }
        }
    }
}

/// A function of `(x, u, p)` that can be evaluated on any [`Scalar`]: the one thing the AD
/// passes and the difference rules need from a transition or a measurement.
trait Evaluate<const NX: usize, const NU: usize, const NP: usize, const R: usize> {
    fn eval<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
    ) -> Result<SVector<D, R>, ModelError>;
}

/// One step `F(x, u, p, t, dt)` of a discrete transition.
struct StepOf<'a, F> {
    model: &'a F,
    t: f64,
    dt: f64,
}

impl<F, const NX: usize, const NU: usize, const NP: usize> Evaluate<NX, NU, NP, NX>
    for StepOf<'_, F>
where
    F: DiscretePlant<NX, NU, NP>,
{
    fn eval<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
    ) -> Result<SVector<D, NX>, ModelError> {
        self.model.transition(x, u, p, self.t, self.dt)
    }
}

/// A measurement `h(x, u, p, t)`.
struct ObserveOf<'a, M> {
    sensor: &'a M,
    t: f64,
}

impl<M, const NX: usize, const NU: usize, const NP: usize, const NY: usize> Evaluate<NX, NU, NP, NY>
    for ObserveOf<'_, M>
where
    M: Measurement<NX, NU, NP, NY>,
{
    fn eval<D: Scalar>(
        &self,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        p: &SVector<D, NP>,
    ) -> Result<SVector<D, NY>, ModelError> {
        self.sensor.observe(x, u, p, self.t)
    }
}

/// The value of a function of `(x, u, p)` and its three Jacobian blocks.
struct Blocks<const R: usize, const NX: usize, const NU: usize, const NP: usize> {
    value: SVector<f64, R>,
    x: SMatrix<f64, R, NX>,
    u: SMatrix<f64, R, NU>,
    p: SMatrix<f64, R, NP>,
}

impl<const R: usize, const NX: usize, const NU: usize, const NP: usize> Blocks<R, NX, NU, NP> {
    fn zeros(value: SVector<f64, R>) -> Self {
        Self {
            value,
            x: SMatrix::zeros(),
            u: SMatrix::zeros(),
            p: SMatrix::zeros(),
        }
    }

    /// Writes column `col` of the stacked `[x; u; p]` Jacobian.
    fn set(&mut self, row: usize, col: usize, v: f64) {
        if col < NX {
            self.x[(row, col)] = v;
        } else if col < NX + NU {
            self.u[(row, col - NX)] = v;
        } else {
            self.p[(row, col - NX - NU)] = v;
        }
    }
}

/// One AD pass with `W`-wide duals over the columns `first .. min(first + W, end)`.
fn ad_pass<E, const W: usize, const NX: usize, const NU: usize, const NP: usize, const R: usize>(
    e: &E,
    (x, u, p): (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NP>),
    first: usize,
    end: usize,
    blocks: &mut Blocks<R, NX, NU, NP>,
) -> Result<(), ModelError>
where
    E: Evaluate<NX, NU, NP, R>,
{
    let out = e.eval(
        &seed::<NX, W>(x, 0, first, end),
        &seed::<NU, W>(u, NX, first, end),
        &seed::<NP, W>(p, NX + NU, first, end),
    )?;
    scatter(&out, first, end, |i, col, v| blocks.set(i, col, v));
    if first == 0 {
        blocks.value = out.map(|d| d.re);
    }
    Ok(())
}

/// Which columns of `[x; u; p]` an AD evaluation seeds, as a constant the compiler sees: the
/// dual width is chosen from it, so only the width a model uses is compiled.
trait Span<const NX: usize, const NU: usize, const NP: usize> {
    /// The columns `0 .. END` are seeded.
    const END: usize;
    /// The columns left after the 16-wide passes of a model with more than 16.
    const REST: usize = Self::END % WIDE;
}

/// Every column: `∂/∂x`, `∂/∂u` and `∂/∂p`.
struct AllColumns;

impl<const NX: usize, const NU: usize, const NP: usize> Span<NX, NU, NP> for AllColumns {
    const END: usize = NX + NU + NP;
}

/// The state's columns only.
struct StateColumns;

impl<const NX: usize, const NU: usize, const NP: usize> Span<NX, NU, NP> for StateColumns {
    const END: usize = NX;
}

/// The AD Jacobian over the columns `0 .. S::END` of `[x; u; p]`: one pass with duals exactly as
/// wide as the columns when there are at most 16 (a wider dual would carry unused derivative
/// components through every operation of the model), else 16-wide passes and one as wide as
/// the columns left.
fn ad_blocks<E, S, const NX: usize, const NU: usize, const NP: usize, const R: usize>(
    e: &E,
    args: (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NP>),
) -> Result<Blocks<R, NX, NU, NP>, ModelError>
where
    E: Evaluate<NX, NU, NP, R>,
    S: Span<NX, NU, NP>,
{
    let end = S::END;
    let mut blocks = Blocks::zeros(SVector::zeros());
    // `$first`: the first column of a pass as wide as the constant `$width` says
    macro_rules! exact {
        ($width:expr, $first:expr, $($w:literal)*) => {
            match $width {
                $($w => ad_pass::<E, $w, NX, NU, NP, R>(e, args, $first, end, &mut blocks)?,)*
                _ => {}
            }
        };
    }
    match S::END {
        0 => blocks.value = e.eval(args.0, args.1, args.2)?,
        1..=WIDE => exact!(S::END, 0, 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16),
        _ => {
            // 16-wide passes, then one as wide as the columns left
            let full = end - S::REST;
            let mut first = 0;
            while first < full {
                ad_pass::<E, WIDE, NX, NU, NP, R>(e, args, first, end, &mut blocks)?;
                first += WIDE;
            }
            exact!(S::REST, full, 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
        }
    }
    Ok(blocks)
}

/// Which finite-difference rule builds a column.
#[derive(Clone, Copy)]
enum Rule {
    /// One central difference with an `ε^(1/3)` step (fast fallback).
    Central,
    /// Ridders' extrapolation (accurate check).
    Ridders,
}

fn column<const N: usize, const M: usize>(
    rule: Rule,
    v: &SVector<f64, N>,
    j: usize,
    g: impl FnMut(&SVector<f64, N>) -> Result<SVector<f64, M>, ModelError>,
) -> Result<SVector<f64, M>, ModelError> {
    match rule {
        Rule::Central => central(v, j, g),
        Rule::Ridders => ridders(v, j, g),
    }
}

/// The finite-difference Jacobian blocks of `e` at `(x, u, p)`.
fn difference_blocks<E, const NX: usize, const NU: usize, const NP: usize, const R: usize>(
    e: &E,
    (x, u, p): (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NP>),
    rule: Rule,
) -> Result<Blocks<R, NX, NU, NP>, ModelError>
where
    E: Evaluate<NX, NU, NP, R>,
{
    let mut b = Blocks::zeros(e.eval(x, u, p)?);
    for j in 0..NX {
        b.x.set_column(j, &column(rule, x, j, |xp| e.eval(xp, u, p))?);
    }
    for j in 0..NU {
        b.u.set_column(j, &column(rule, u, j, |up| e.eval(x, up, p))?);
    }
    for j in 0..NP {
        b.p.set_column(j, &column(rule, p, j, |pp| e.eval(x, u, pp))?);
    }
    Ok(b)
}

impl<const NX: usize, const NU: usize, const NP: usize> From<Blocks<NX, NX, NU, NP>>
    for Linearization<NX, NU, NP>
{
    fn from(b: Blocks<NX, NX, NU, NP>) -> Self {
        Self {
            next: b.value,
            a: b.x,
            b: b.u,
            dp: b.p,
        }
    }
}

impl<const NX: usize, const NU: usize, const NP: usize, const NY: usize>
    From<Blocks<NY, NX, NU, NP>> for MeasurementLinearization<NX, NU, NP, NY>
{
    fn from(b: Blocks<NY, NX, NU, NP>) -> Self {
        Self {
            y: b.value,
            h: b.x,
            hu: b.u,
            hp: b.p,
        }
    }
}

/// Linearizes a discrete transition by forward-mode AD (exact to round-off).
///
/// All `NX + NU + NP` Jacobian columns are propagated together through the step with wide dual
/// numbers (`DualSVec64`, exactly as wide as the columns, up to 16 per pass), so the step is
/// evaluated once for models up to 16 columns (e.g. the magnetic needle's 9 + 4 + 1).
///
/// # Errors
/// Whatever the model or integrator returns ([`ModelError`]).
pub fn linearize<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    dt: f64,
) -> Result<Linearization<NX, NU, NP>, ModelError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let step = StepOf { model, t, dt };
    Ok(ad_blocks::<_, AllColumns, NX, NU, NP, NX>(&step, (x, u, p))?.into())
}

/// The transition and its state Jacobian `∂F/∂x` only (what a filter's prediction needs): fewer
/// AD columns than [`linearize`]; `b` and `dp` of the result are zero.
///
/// # Errors
/// Whatever the model or integrator returns ([`ModelError`]).
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{linearize, linearize_state, Discretized, Rk4};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Pendulum;
/// # impl Plant<2, 1> for Pendulum {
/// #     fn states(&self) -> [Signal; 2] { [Signal::new("q", "rad"), Signal::new("w", "rad/s")] }
/// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("tau", "1/s^2")] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 2>, ModelError> { Ok(SVector::from([x[1], -x[0].sin() + u[0]])) }
/// # }
/// let m = Discretized::new(Pendulum, Rk4);
/// let (x, u) = (SVector::from([0.3, -0.2]), SVector::from([0.1]));
/// let full = linearize(&m, &x, &u, &SVector::zeros(), 0.0, 0.05)?;
/// let state = linearize_state(&m, &x, &u, &SVector::zeros(), 0.0, 0.05)?;
/// assert!((full.a - state.a).amax() < 1e-16 && state.b.amax() == 0.0);
/// # Ok::<(), ModelError>(())
/// ```
pub fn linearize_state<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    dt: f64,
) -> Result<Linearization<NX, NU, NP>, ModelError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let step = StepOf { model, t, dt };
    Ok(ad_blocks::<_, StateColumns, NX, NU, NP, NX>(&step, (x, u, p))?.into())
}

/// Linearizes a measurement model by forward-mode AD.
///
/// # Errors
/// Whatever the measurement model returns.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::linearize_measurement;
/// # use steer_framework::{Measurement, ModelError, Scalar, Signal};
/// # struct Range;
/// # impl Measurement<2, 0, 0, 1> for Range {
/// #     fn outputs(&self) -> [Signal; 1] { [Signal::new("r", "m")] }
/// #     fn observe<D: Scalar>(&self, x: &SVector<D, 2>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([(x[0] * x[0] + x[1] * x[1]).sqrt()])) }
/// # }
/// let lin = linearize_measurement(&Range, &SVector::from([3.0, 4.0]), &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert!((lin.y[0] - 5.0).abs() < 1e-15);
/// assert!((lin.h[(0, 0)] - 0.6).abs() < 1e-15 && (lin.h[(0, 1)] - 0.8).abs() < 1e-15);
/// # Ok::<(), ModelError>(())
/// ```
pub fn linearize_measurement<
    M,
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NY: usize,
>(
    sensor: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
) -> Result<MeasurementLinearization<NX, NU, NP, NY>, ModelError>
where
    M: Measurement<NX, NU, NP, NY>,
{
    measurement_blocks::<_, AllColumns, NX, NU, NP, NY>(sensor, (x, u, p), t)
}

/// A measurement and its state Jacobian `∂h/∂x` only (what a filter's correction needs): fewer
/// AD columns than [`linearize_measurement`]; `hu` and `hp` of the result are zero.
///
/// # Errors
/// Whatever the measurement model returns.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{linearize_measurement, linearize_measurement_state};
/// # use steer_framework::{Measurement, ModelError, Scalar, Signal};
/// # struct Range;
/// # impl Measurement<2, 1, 0, 1> for Range {
/// #     fn outputs(&self) -> [Signal; 1] { [Signal::new("r", "m")] }
/// #     fn observe<D: Scalar>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([(x[0] * x[0] + x[1] * x[1]).sqrt() + u[0]])) }
/// # }
/// let (x, u) = (SVector::from([3.0, 4.0]), SVector::from([0.5]));
/// let full = linearize_measurement(&Range, &x, &u, &SVector::zeros(), 0.0)?;
/// let state = linearize_measurement_state(&Range, &x, &u, &SVector::zeros(), 0.0)?;
/// assert!((full.h - state.h).amax() < 1e-16 && state.hu[(0, 0)] == 0.0 && full.hu[(0, 0)] == 1.0);
/// # Ok::<(), ModelError>(())
/// ```
pub fn linearize_measurement_state<
    M,
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NY: usize,
>(
    sensor: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
) -> Result<MeasurementLinearization<NX, NU, NP, NY>, ModelError>
where
    M: Measurement<NX, NU, NP, NY>,
{
    measurement_blocks::<_, StateColumns, NX, NU, NP, NY>(sensor, (x, u, p), t)
}

/// The measurement's AD blocks, seeding the columns of `S`.
fn measurement_blocks<M, S, const NX: usize, const NU: usize, const NP: usize, const NY: usize>(
    sensor: &M,
    args: (&SVector<f64, NX>, &SVector<f64, NU>, &SVector<f64, NP>),
    t: f64,
) -> Result<MeasurementLinearization<NX, NU, NP, NY>, ModelError>
where
    M: Measurement<NX, NU, NP, NY>,
    S: Span<NX, NU, NP>,
{
    Ok(ad_blocks::<_, S, NX, NU, NP, NY>(&ObserveOf { sensor, t }, args)?.into())
}

/// Relative central-difference step for a component of size `v`: `ε^(1/3) · max(1, |v|)`.
fn fd_step(v: f64) -> f64 {
    f64::EPSILON.cbrt() * v.abs().max(1.0)
}

/// Central-difference column `(g(v + h e_j) − g(v − h e_j)) / 2h`.
fn central<const N: usize, const M: usize>(
    v: &SVector<f64, N>,
    j: usize,
    mut g: impl FnMut(&SVector<f64, N>) -> Result<SVector<f64, M>, ModelError>,
) -> Result<SVector<f64, M>, ModelError> {
    let h = fd_step(v[j]);
    let (mut plus, mut minus) = (*v, *v);
    plus[j] += h;
    minus[j] -= h;
    let (gp, gm) = (g(&plus)?, g(&minus)?);
    Ok((gp - gm) / (plus[j] - minus[j]))
}

/// Ridders' extrapolation of central differences (Numerical Recipes `dfridr`), one column: starts
/// at a large step (2 % of the variable, at least 0.02) and shrinks it by 1.4 per stage (24 stages) while a Richardson tableau cancels the
/// truncation error, keeping the estimate whose successive extrapolations agree best. Robust to
/// badly scaled variables (e.g. an insertion speed of 2e-3 m/s under κ = 1000 1/m), where a single
/// `ε^(1/3)` step is either too coarse or too noisy. Points where the model fails (a singularity
/// within the first, large steps) are skipped by shrinking the step.
fn ridders<const N: usize, const M: usize>(
    v: &SVector<f64, N>,
    j: usize,
    mut g: impl FnMut(&SVector<f64, N>) -> Result<SVector<f64, M>, ModelError>,
) -> Result<SVector<f64, M>, ModelError> {
    const SHRINK: f64 = 1.4;
    const STAGES: usize = 24;
    let mut h = 0.02 * v[j].abs().max(1.0);
    let mut diff = |h: f64| -> Result<SVector<f64, M>, ModelError> {
        let (mut plus, mut minus) = (*v, *v);
        plus[j] += h;
        minus[j] -= h;
        Ok((g(&plus)? - g(&minus)?) / (plus[j] - minus[j]))
    };
    // first stage: shrink until the model evaluates at ±h
    let mut first = diff(h);
    let mut tries = 0;
    while first.is_err() && tries < 30 {
        h /= SHRINK * SHRINK;
        first = diff(h);
        tries += 1;
    }
    let mut previous: Vec<SVector<f64, M>> = vec![first?];
    let mut best = previous[0];
    let mut best_err = f64::INFINITY;
    for _ in 1..STAGES {
        h /= SHRINK;
        let Ok(column) = diff(h) else { break };
        let mut current = vec![column];
        let mut factor = SHRINK * SHRINK;
        for k in 1..=previous.len() {
            let next = (current[k - 1] * factor - previous[k - 1]) / (factor - 1.0);
            factor *= SHRINK * SHRINK;
            let err = (next - current[k - 1])
                .amax()
                .max((next - previous[k - 1]).amax());
            if err <= best_err {
                best_err = err;
                best = next;
            }
            current.push(next);
        }
        previous = current;
    }
    Ok(best)
}

/// Linearizes a discrete transition by central finite differences (`ε^(1/3)`-relative steps).
///
/// Use for models that cannot run on dual numbers, or to check the AD path.
///
/// # Errors
/// Whatever the model returns at any perturbed point.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{linearize, linearize_fd, Discretized, Rk4};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Pendulum;
/// # impl Plant<2, 1> for Pendulum {
/// #     fn states(&self) -> [Signal; 2] { [Signal::new("q", "rad"), Signal::new("w", "rad/s")] }
/// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("tau", "1/s^2")] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 2>, ModelError> { Ok(SVector::from([x[1], -x[0].sin() + u[0]])) }
/// # }
/// let m = Discretized::new(Pendulum, Rk4);
/// let (x, u, p) = (SVector::from([0.3, -0.2]), SVector::from([0.1]), SVector::zeros());
/// let ad = linearize(&m, &x, &u, &p, 0.0, 0.05)?;
/// let fd = linearize_fd(&m, &x, &u, &p, 0.0, 0.05)?;
/// assert!((ad.a - fd.a).abs().max() < 1e-9);
/// # Ok::<(), ModelError>(())
/// ```
pub fn linearize_fd<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    dt: f64,
) -> Result<Linearization<NX, NU, NP>, ModelError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let step = StepOf { model, t, dt };
    Ok(difference_blocks(&step, (x, u, p), Rule::Central)?.into())
}

/// Linearizes a measurement model by central finite differences.
///
/// # Errors
/// Whatever the model returns at any perturbed point.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{linearize_measurement, linearize_measurement_fd};
/// # use steer_framework::{Measurement, ModelError, Scalar, Signal};
/// # struct Range;
/// # impl Measurement<2, 0, 0, 1> for Range {
/// #     fn outputs(&self) -> [Signal; 1] { [Signal::new("r", "m")] }
/// #     fn observe<D: Scalar>(&self, x: &SVector<D, 2>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([(x[0] * x[0] + x[1] * x[1]).sqrt()])) }
/// # }
/// let x = SVector::from([3.0, 4.0]);
/// let fd = linearize_measurement_fd(&Range, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// let ad = linearize_measurement(&Range, &x, &SVector::zeros(), &SVector::zeros(), 0.0)?;
/// assert!((fd.h - ad.h).amax() < 1e-9);
/// # Ok::<(), ModelError>(())
/// ```
pub fn linearize_measurement_fd<
    M,
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NY: usize,
>(
    sensor: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
) -> Result<MeasurementLinearization<NX, NU, NP, NY>, ModelError>
where
    M: Measurement<NX, NU, NP, NY>,
{
    let observe = ObserveOf { sensor, t };
    Ok(difference_blocks(&observe, (x, u, p), Rule::Central)?.into())
}

/// The worst disagreement between AD and finite-difference Jacobians.
///
/// The error measure per entry is `|AD − FD| / max(1, |AD|)` (absolute for small entries,
/// relative for large ones).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JacobianCheck {
    /// Largest scaled error over all entries.
    pub max_error: f64,
    /// Where it occurred, e.g. `d(hx)/d(kappa)`.
    pub worst_entry: String,
    /// The AD value there.
    pub ad_value: f64,
    /// The finite-difference value there.
    pub fd_value: f64,
}

impl JacobianCheck {
    /// Whether the worst error is within `tol`.
    ///
    /// # Example
    /// ```
    /// use steer_framework::JacobianCheck;
    /// let c = JacobianCheck { max_error: 1e-9, worst_entry: "d(x)/d(x)".into(), ad_value: 1.0, fd_value: 1.0 };
    /// assert!(c.passes(1e-6) && !c.passes(1e-12));
    /// ```
    pub fn passes(&self, tol: f64) -> bool {
        self.max_error <= tol
    }

    /// Compares all three blocks of an AD and a finite-difference Jacobian.
    fn between<const R: usize, const NX: usize, const NU: usize, const NP: usize>(
        ad: &Blocks<R, NX, NU, NP>,
        fd: &Blocks<R, NX, NU, NP>,
        rows: &[Signal; R],
        (xs, us, ps): (&[Signal; NX], &[Signal; NU], &[Signal; NP]),
    ) -> Self {
        let mut check = Self::none();
        check.compare(&ad.x, &fd.x, rows, xs);
        check.compare(&ad.u, &fd.u, rows, us);
        check.compare(&ad.p, &fd.p, rows, ps);
        check
    }

    fn none() -> Self {
        Self {
            max_error: 0.0,
            worst_entry: String::from("(no entries)"),
            ad_value: 0.0,
            fd_value: 0.0,
        }
    }

    fn compare<const R: usize, const C: usize>(
        &mut self,
        ad: &SMatrix<f64, R, C>,
        fd: &SMatrix<f64, R, C>,
        rows: &[Signal; R],
        cols: &[Signal; C],
    ) {
        for i in 0..R {
            for j in 0..C {
                let (a, f) = (ad[(i, j)], fd[(i, j)]);
                let err = if a.is_finite() && f.is_finite() {
                    (a - f).abs() / a.abs().max(1.0)
                } else {
                    f64::INFINITY
                };
                if err > self.max_error || (err.is_infinite() && self.max_error.is_finite()) {
                    self.max_error = err;
                    self.worst_entry = format!("d({})/d({})", rows[i].name, cols[j].name);
                    self.ad_value = a;
                    self.fd_value = f;
                }
            }
        }
    }
}

/// Compares the AD Jacobians of a discrete transition with finite differences (Ridders'
/// extrapolation of central differences, accurate to ~1e-10 on smooth models).
///
/// Call it in every plant's tests (at a few random states); a failing entry is named by its
/// signals, e.g. `d(hx)/d(kappa)`.
///
/// # Errors
/// Whatever the model returns.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{check_jacobians, Discretized, Rk4};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Pendulum;
/// # impl Plant<2, 1, 1> for Pendulum {
/// #     fn states(&self) -> [Signal; 2] { [Signal::new("q", "rad"), Signal::new("w", "rad/s")] }
/// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("tau", "1/s^2")] }
/// #     fn parameters(&self) -> [Signal; 1] { [Signal::new("g_over_l", "1/s^2")] }
/// #     fn derivative<D: Scalar>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>, p: &SVector<D, 1>, _t: f64)
/// #         -> Result<SVector<D, 2>, ModelError> { Ok(SVector::from([x[1], -p[0] * x[0].sin() + u[0]])) }
/// # }
/// let check = check_jacobians(&Discretized::new(Pendulum, Rk4), &SVector::from([0.3, -0.2]),
///     &SVector::from([0.1]), &SVector::from([9.81]), 0.0, 0.05)?;
/// assert!(check.passes(1e-7), "{check:?}");
/// # Ok::<(), ModelError>(())
/// ```
pub fn check_jacobians<F, const NX: usize, const NU: usize, const NP: usize>(
    model: &F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    dt: f64,
) -> Result<JacobianCheck, ModelError>
where
    F: DiscretePlant<NX, NU, NP>,
{
    let step = StepOf { model, t, dt };
    let ad = ad_blocks::<_, AllColumns, NX, NU, NP, NX>(&step, (x, u, p))?;
    let fd = difference_blocks(&step, (x, u, p), Rule::Ridders)?;
    let (xs, us, ps) = (model.states(), model.inputs(), model.parameters());
    Ok(JacobianCheck::between(&ad, &fd, &xs, (&xs, &us, &ps)))
}

/// Compares the AD Jacobians of a measurement model with finite differences (Ridders).
///
/// `states`, `inputs` and `parameters` name the columns (take them from the plant).
///
/// # Errors
/// Whatever the model returns.
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{check_measurement_jacobians, Signal};
/// # use steer_framework::{Measurement, ModelError, Scalar};
/// # struct Range;
/// # impl Measurement<2, 0, 0, 1> for Range {
/// #     fn outputs(&self) -> [Signal; 1] { [Signal::new("r", "m")] }
/// #     fn observe<D: Scalar>(&self, x: &SVector<D, 2>, _u: &SVector<D, 0>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(SVector::from([(x[0] * x[0] + x[1] * x[1]).sqrt()])) }
/// # }
/// let names = [Signal::new("x", "m"), Signal::new("y", "m")];
/// let c = check_measurement_jacobians(&Range, &SVector::from([3.0, 4.0]), &SVector::zeros(),
///     &SVector::zeros(), 0.0, &names, &[], &[])?;
/// assert!(c.passes(1e-8));
/// # Ok::<(), ModelError>(())
/// ```
pub fn check_measurement_jacobians<
    M,
    const NX: usize,
    const NU: usize,
    const NP: usize,
    const NY: usize,
>(
    sensor: &M,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    p: &SVector<f64, NP>,
    t: f64,
    states: &[Signal; NX],
    inputs: &[Signal; NU],
    parameters: &[Signal; NP],
) -> Result<JacobianCheck, ModelError>
where
    M: Measurement<NX, NU, NP, NY>,
{
    let observe = ObserveOf { sensor, t };
    let ad = ad_blocks::<_, AllColumns, NX, NU, NP, NY>(&observe, (x, u, p))?;
    let fd = difference_blocks(&observe, (x, u, p), Rule::Ridders)?;
    Ok(JacobianCheck::between(
        &ad,
        &fd,
        &sensor.outputs(),
        (states, inputs, parameters),
    ))
}
