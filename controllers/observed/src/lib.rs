//! Observed control (Hamzezadeh & Petruska, arXiv 2508.13339): model-predictive control solved
//! by a Kalman filter and smoother that treat the objective as measurements.
//!
//! The augmented state `χ = [x; u]` evolves by `χ_k = [f(x_{k−1}, u_{k−1}); u_{k−1} + w_u]`
//! (the controls are a random walk whose covariance `Q̀_u = R̃⁻¹` is the inverse control-rate
//! weight), the current state is known exactly (`P₀ = Q̀`), and every horizon step contributes a
//! pseudo-measurement `(r_k, H_k, R̀_k)` built from the objective ([`Objective`], Table I of the
//! paper). Filtering forward and smoothing back gives the first control `u₀[s]`:
//!
//! | algorithm | pass | paper |
//! | --- | --- | --- |
//! | [`Algorithm::Naive`] | filter forward, RTS back | Algorithm 1 |
//! | [`Algorithm::ForwardOnly`] | forward, accumulator Γ = ∏ L_k | Algorithm 2 (EKF or UKF backend) |
//! | [`Algorithm::Efficient`] | forward, inverse-free G, S | Algorithm 3 |
//! | [`AnyTimeController`] | reactive LQR + anticipatory forward pass | Algorithm 4 (linear) |
//!
//! Algorithms 2–4 stop early once `ρ_k ≤ δ₁` and `τ_k ≤ δ₂` (eqs 45–47, 59–60): the adaptive
//! horizon. [`ObservedController`] runs the receding-horizon loop with a warm start (the previous
//! plan, shifted) and enforces control bounds and rate limits by projection (decision 0009).

mod algorithms;
mod anytime;
mod error;
mod linalg;
mod objective;
mod problem;
mod receding;

pub use algorithms::{
    Algorithm, Backend, HorizonSettings, MAX_HORIZON_STEPS, Solution, check_pair, solve,
};
pub use anytime::AnyTimeController;
pub use error::ObservedControlError;
pub use objective::{
    GradientDescent, Objective, OutputTracking, PseudoMeasurement, QuadraticTracking, Sqp,
    StageCost,
};
pub use problem::ControlProblem;
pub use receding::{ControlBounds, ControlUpdate, ObservedController, SmoothBounds};
