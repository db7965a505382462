//! Quasi-static Cosserat-rod magnetic catheter (docs/decisions/0008-catheter-jacobians-and-measurement.md).
//!
//! A rod clamped at a base pose carries a tip magnet in a uniform field `B`; its free length `L`
//! is a control. The static rod equations on `s ∈ [0, L]` (world-frame internal force `n` and
//! moment `m`):
//! ```text
//! v = e3 (Kirchhoff) or e3 + K_se⁻¹ Rᵀ n (Cosserat),   u = K_bt⁻¹ Rᵀ m
//! p' = R v,   R' = R [u]×,   n' = −λg,   m' = −(R v) × n
//! ```
//! with tip conditions `n(L) = M_mag g + F_ext` and
//! `m(L) = (R m_b) × B + (ℓ_m/2 R e3) × M_mag g + M_ext`, solved by shooting on the base wrench
//! (only `m(0)` when the base force is known in closed form) with damped Newton and
//! continuation. Integration: fixed-step RK4 with `N` steps.

mod jacobian;
mod measurement;
mod rod;
mod solve;
mod stability;

pub use jacobian::{ControlJacobian, TipJacobian, control_jacobian, tip_jacobian};
pub use measurement::{CatheterTip, Disturbance, TipLinearization};
pub use rod::{CatheterParams, RodModel, RodState};
pub use solve::{
    CatheterError, CatheterInput, CatheterSolution, LENGTH_RANGE_M, MAX_STEPS, STIFFNESS_RANGE,
    SolveSettings, solve, solve_with_continuation,
};
pub use stability::{Stability, is_stable, stability};
