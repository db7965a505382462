//! The paper's §IV-A mass-spring-damper (m = 1, b = 1, k = 2; Q = diag(10, 1), R = 0.1,
//! R̃ = 0.1, Δt = 0.1): step responses (x_ref = 1 from t = 1 s) of Algorithms 1–3 reactive (the
//! reference seen as constant over the horizon) and predictive (the step anticipated), and of
//! Algorithm 4, against the discrete LQR. The controls are measured (H = I, the LQR cost (11));
//! the cost reported is J = Σ ‖x − x_ref‖²_Q + R (u − u_ss)² + R̃ Δu² over 10 s.
//! The last line is a JSON summary. `cargo run --release --example msd`

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_controllers::observed::{
    Algorithm, AnyTimeController, Backend, ControlProblem, HorizonSettings, QuadraticTracking,
    solve,
};
use steer_framework::{
    DiscretePlant, Discretized, ModelError, Plant, Rk4, Scalar, Signal, Substeps,
};

/// m ẍ + b ẋ + k x = F.
struct Msd;

impl Plant<2, 1> for Msd {
    fn states(&self) -> [Signal; 2] {
        [Signal::new("x", "m"), Signal::new("v", "m/s")]
    }
    fn inputs(&self) -> [Signal; 1] {
        [Signal::new("F", "N")]
    }
    fn derivative<D: Scalar>(
        &self,
        x: &SVector<D, 2>,
        u: &SVector<D, 1>,
        _p: &SVector<D, 0>,
        _t: f64,
    ) -> Result<SVector<D, 2>, ModelError> {
        Ok(SVector::from([x[1], u[0] - x[1] - x[0] * 2.0]))
    }
}

const DT: f64 = 0.1;
const STEPS: usize = 100;

fn x_ref(t: f64) -> f64 {
    if t >= 1.0 - 1e-9 { 1.0 } else { 0.0 }
}

type Model = Discretized<Msd, Substeps<Rk4>>;

/// The LQR cost (11) tracking x_ref with u_ss = k x_ref (so the force is not penalized at rest).
fn problem(
    anticipate: bool,
    t_now: f64,
) -> Result<ControlProblem<Model, QuadraticTracking, 2, 1, 0>, Box<dyn std::error::Error>> {
    let cost = QuadraticTracking::new(
        DMatrix::identity(3, 3),
        DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 0.1])),
        move |_, t| {
            let r = if anticipate { x_ref(t) } else { x_ref(t_now) };
            DVector::from_vec(vec![r, 0.0, 2.0 * r])
        },
    )?;
    Ok(ControlProblem::new(
        Discretized::new(Msd, Substeps::new(Rk4, 10)?),
        SVector::zeros(),
        DT,
        cost,
        SMatrix::from([[0.1]]),
    )?)
}

type Failure = Box<dyn std::error::Error>;

/// A control law `u(x, u_last, t)`.
type Law<'a> = dyn FnMut(&SVector<f64, 2>, f64, f64) -> Result<f64, Failure> + 'a;

fn simulate(control: &mut Law<'_>) -> Result<f64, Failure> {
    let plant = Discretized::new(Msd, Substeps::new(Rk4, 10)?);
    let (mut x, mut u_last, mut cost) = (SVector::<f64, 2>::zeros(), 0.0, 0.0);
    for k in 0..STEPS {
        let t = k as f64 * DT;
        let u = control(&x, u_last, t)?;
        let r = x_ref(t);
        cost += 10.0 * (x[0] - r).powi(2)
            + x[1].powi(2)
            + 0.1 * (u - 2.0 * r).powi(2)
            + 0.1 * (u - u_last).powi(2);
        x = plant.transition(&x, &SVector::from([u]), &SVector::zeros(), t, DT)?;
        u_last = u;
    }
    Ok(cost)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // the discrete LQR: Algorithm 4 with no anticipation (reactive gain from the infinite horizon)
    let lqr_problem = problem(false, 0.0)?;
    let any = AnyTimeController::new(&lqr_problem, 100_000)?;
    let lqr_cost = simulate(&mut |x, u_last, t| {
        let p = problem(false, t)?;
        Ok(any.control(&p, x, &SVector::from([u_last]), t, 0)?[0])
    })?;
    let mut rows = Vec::new();
    for n in [1usize, 5, 20, 50] {
        for (alg, name) in [
            (Algorithm::Naive, "naive"),
            (Algorithm::ForwardOnly, "forward-only"),
            (Algorithm::Efficient, "efficient"),
        ] {
            for anticipate in [false, true] {
                let cost = simulate(&mut |x, u_last, t| {
                    let p = problem(anticipate, t)?.with_solver(alg, Backend::Ekf)?;
                    let s = solve(
                        &p,
                        x,
                        &SVector::from([u_last]),
                        t,
                        &[],
                        &HorizonSettings::fixed(n),
                    )?;
                    Ok(s.u[0])
                })?;
                rows.push(serde_json::json!({"algorithm": name, "n": n, "anticipate": anticipate, "cost": cost}));
                eprintln!(
                    "{name:>12} N = {n:>3} {:>10}: J = {cost:.4}",
                    if anticipate { "predictive" } else { "reactive" }
                );
            }
        }
        let cost = simulate(&mut |x, u_last, t| {
            let p = problem(true, t)?;
            Ok(any.control(&p, x, &SVector::from([u_last]), t, n)?[0])
        })?;
        rows.push(
            serde_json::json!({"algorithm": "any-time", "n": n, "anticipate": true, "cost": cost}),
        );
        eprintln!("    any-time N = {n:>3} predictive: J = {cost:.4}");
    }
    eprintln!("discrete LQR (reactive): J = {lqr_cost:.4}");
    println!(
        "{}",
        serde_json::json!({"example": "msd", "lqr_cost": lqr_cost, "runs": rows})
    );
    Ok(())
}
