//! The plausibility gate on a tracker's tip readings (docs/rig-protocol.md, "Readings that make
//! sense"): a reading whose innovation is far beyond what the estimate's spread, the sensor's
//! noise and the tracker's stated accuracy allow is refused as implausible.

use nalgebra::{Matrix3, Vector3};
use steer_runner::Implausible;

/// Refuses a tip reading whose squared distance `νᵀ (S + a² I)⁻¹ ν` to the prediction is over
/// `threshold`: `ν` the position innovation, `S` its covariance (the estimate's spread and the
/// sensor's noise), `a` the tracker's stated accuracy. The accuracy keeps the gate meaningful
/// when the filter's noise model is a numerical floor (a noise-free study's 1 µm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TipGate {
    /// The gate on the squared distance (the χ² quantile of 3 degrees of freedom).
    pub threshold: f64,
    /// The tracker's accuracy, m.
    pub accuracy_m: f64,
}

impl TipGate {
    /// Whether innovation `nu` with covariance `s` passes; `Err` says why not.
    pub(crate) fn check(
        &self,
        nu: &Vector3<f64>,
        s: &Matrix3<f64>,
        t: f64,
    ) -> Result<(), Implausible> {
        let spread = s + Matrix3::identity() * self.accuracy_m.powi(2);
        let d2 = spread
            .cholesky()
            .map_or(f64::INFINITY, |c| nu.dot(&c.solve(nu)));
        if d2 <= self.threshold {
            return Ok(());
        }
        Err(Implausible {
            why: format!(
                "the tip reading at t = {t} s is {:.3} mm from the prediction, {d2:.4e} against the gate {} (tracker accuracy {} mm)",
                nu.norm() * 1e3,
                self.threshold,
                self.accuracy_m * 1e3
            ),
        })
    }

    /// As [`TipGate::check`] from an update's innovation `nu` and normalized innovation squared
    /// `nis` alone: `S` is taken as its variance along `nu`, `|ν|²/nis` (exact when `ν` is an
    /// eigenvector of `S`).
    pub(crate) fn check_along(
        &self,
        nu: &Vector3<f64>,
        nis: f64,
        t: f64,
    ) -> Result<(), Implausible> {
        let n2 = nu.norm_squared();
        let along = if nis > 0.0 { n2 / nis } else { f64::INFINITY };
        let s = if along.is_finite() {
            Matrix3::identity() * along
        } else {
            Matrix3::identity() * f64::MAX.sqrt()
        };
        self.check(nu, &s, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gate_takes_noise_and_refuses_jumps() {
        let gate = TipGate {
            threshold: 30.665,
            accuracy_m: 5e-4,
        };
        let s = Matrix3::identity() * 1e-12;
        // a 1 µm innovation of a noise-free filter passes; 2.7 mm is √30.665 × 0.5 mm less a bit
        assert!(gate.check(&Vector3::new(1e-6, 0.0, 0.0), &s, 0.0).is_ok());
        assert!(gate.check(&Vector3::new(2.7e-3, 0.0, 0.0), &s, 0.0).is_ok());
        // a reversed 4 mm axis (8 mm) and a 1 km jump do not
        assert!(gate.check(&Vector3::new(8e-3, 0.0, 0.0), &s, 1.0).is_err());
        assert!(gate.check(&Vector3::new(1e3, 0.0, 0.0), &s, 1.0).is_err());
        // along the innovation: S = 4 mm² isotropic, |ν| = 4 mm → NIS 4; d² = 16/(4+0.25)
        let nu = Vector3::new(4e-3, 0.0, 0.0);
        let exact = gate.check(&nu, &(Matrix3::identity() * 4e-6), 0.0);
        let along = gate.check_along(&nu, 4.0, 0.0);
        assert_eq!(exact.is_ok(), along.is_ok());
    }
}
