//! Truth simulation: adaptive integration through a zero-order-hold input schedule.

use nalgebra::SVector;

use crate::{
    AdaptiveMethod, AdaptiveSettings, AdaptiveStats, InputSchedule, IntegrationError, Plant,
    Trajectory, integrate_adaptive,
};

/// Simulates `ẋ = f(x, u(t), p, t)` with the adaptive integrator and returns the state at each of
/// `sample_times` (strictly increasing, the first at or after the schedule's start; `x0` is the
/// state at `sample_times[0]`). The integration stops exactly at every input switch and sample
/// time, so zero-order hold is exact and no output is interpolated.
///
/// # Errors
/// [`IntegrationError::Schedule`] when the samples are not increasing or start before the inputs,
/// and any error of [`integrate_adaptive`].
///
/// # Example
/// ```
/// use nalgebra::SVector;
/// use steer_framework::{simulate, AdaptiveMethod, AdaptiveSettings, InputSchedule};
/// # use steer_framework::{ModelError, Plant, Scalar, Signal};
/// # struct Integrator1;
/// # impl Plant<1, 1> for Integrator1 {
/// #     fn states(&self) -> [Signal; 1] { [Signal::new("x", "m")] }
/// #     fn inputs(&self) -> [Signal; 1] { [Signal::new("v", "m/s")] }
/// #     fn derivative<D: Scalar>(&self, _x: &SVector<D, 1>, u: &SVector<D, 1>, _p: &SVector<D, 0>, _t: f64)
/// #         -> Result<SVector<D, 1>, ModelError> { Ok(*u) }
/// # }
/// let mut u = InputSchedule::<1>::new();
/// u.push(0.0, SVector::from([1.0]))?;
/// u.push(1.0, SVector::from([-2.0]))?;
/// let (traj, _) = simulate(AdaptiveMethod::Dopri5, &Integrator1, &SVector::from([0.0]), &u,
///     &SVector::zeros(), &[0.0, 1.5, 2.0], &AdaptiveSettings::default())?;
/// assert!((traj.states[1][0] - 0.0).abs() < 1e-12); // 1 m out, then back 1 m at 2 m/s
/// assert!((traj.states[2][0] + 1.0).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn simulate<P, const NX: usize, const NU: usize, const NP: usize>(
    method: AdaptiveMethod,
    plant: &P,
    x0: &SVector<f64, NX>,
    inputs: &InputSchedule<NU>,
    p: &SVector<f64, NP>,
    sample_times: &[f64],
    settings: &AdaptiveSettings,
) -> Result<(Trajectory<NX>, AdaptiveStats), IntegrationError>
where
    P: Plant<NX, NU, NP>,
{
    let mut traj = Trajectory::new();
    let mut total = AdaptiveStats::default();
    let Some(&t_start) = sample_times.first() else {
        return Ok((traj, total));
    };
    let mut k = inputs
        .index_at(t_start)
        .map_err(|e| IntegrationError::Schedule(e.to_string()))?;
    traj.push(t_start, *x0)
        .map_err(|e| IntegrationError::Schedule(e.to_string()))?;
    let mut x = *x0;
    let mut t = t_start;
    for &ts in &sample_times[1..] {
        if ts.partial_cmp(&t) != Some(std::cmp::Ordering::Greater) {
            return Err(IntegrationError::Schedule(format!(
                "sample time {ts} s does not follow {t} s"
            )));
        }
        // integrate through every input switch before ts
        while k + 1 < inputs.len() && inputs.times()[k + 1] <= ts {
            let switch = inputs.times()[k + 1];
            if switch > t {
                let (xn, st) = integrate_adaptive(
                    method,
                    plant,
                    &x,
                    &inputs.values()[k],
                    p,
                    t,
                    switch,
                    settings,
                )?;
                accumulate(&mut total, st);
                x = xn;
                t = switch;
            }
            k += 1;
        }
        if ts > t {
            let (xn, st) =
                integrate_adaptive(method, plant, &x, &inputs.values()[k], p, t, ts, settings)?;
            accumulate(&mut total, st);
            x = xn;
            t = ts;
        }
        traj.push(ts, x)
            .map_err(|e| IntegrationError::Schedule(e.to_string()))?;
    }
    Ok((traj, total))
}

fn accumulate(total: &mut AdaptiveStats, s: AdaptiveStats) {
    total.accepted += s.accepted;
    total.rejected += s.rejected;
    total.evaluations += s.evaluations;
}
