//! The M-step's sufficient statistics, summed point by point as the smoother hands out its
//! smoothed moments (last grid point first), so that a streamed E-step never holds them all:
//! ```text
//! Σ_Q   = Σ_n w_n [ (x̂(n+1|N) − F(x̂(n|N)))(·)ᵀ + P(n+1|N) − C_n A_nᵀ − A_n C_nᵀ + A_n P(n|N) A_nᵀ ]
//! Σ_R_j = Σ_m [ (y_j,m − h_j(x̂(m|N)))(·)ᵀ + H P(m|N) Hᵀ ]
//! ```
//! with `w_n = 1/Δt_n` for a process noise per second, 1 per step (docs/design/em-memory.md).
//! The sums run from the last grid point to the first whether the smoothed moments were stored
//! or streamed, so both give the same numbers to the bit.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use steer_framework::{DiscretePlant, InputSchedule, MeasurementLog, ModelError, linearize_state};

use crate::sensor::{JACOBIAN_X, check_dimensions, check_shape};
use crate::{EstimationError, SensorSpec, TimeGrid};

/// One smoothed grid point as the backward sweep hands it out, with the interval to the next
/// point (none at the last): `(x̂(n+1|N), P(n+1|N), P(n+1, n | N))`.
pub(crate) struct SmoothedPoint<'a, const NA: usize> {
    pub n: usize,
    pub mean: &'a SVector<f64, NA>,
    pub cov: &'a SMatrix<f64, NA, NA>,
    pub next: Option<(
        &'a SVector<f64, NA>,
        &'a SMatrix<f64, NA, NA>,
        &'a SMatrix<f64, NA, NA>,
    )>,
}

/// What the M-step's sums need besides the smoothed moments: the transition and sensors they
/// are re-linearized with, the data, and whether `Q` is per second.
pub(crate) struct MStepData<'a, F, const NA: usize, const NU: usize> {
    pub transition: &'a F,
    pub sensors: &'a [SensorSpec<NA, NU, 0>],
    pub inputs: &'a InputSchedule<NU>,
    pub log: &'a MeasurementLog,
    pub grid: &'a TimeGrid,
    pub per_second: bool,
}

/// The running sums of the M-step and the failures met while summing (the sweep goes on; the
/// M-step reports them as EM always has: a failure of `Q`'s terms first, at the lowest grid
/// point, then one of the readings', at the lowest grid point and its first failing reading).
pub(crate) struct Statistics<const NA: usize> {
    /// `Σ_Q` over the intervals so far.
    pub q_sum: SMatrix<f64, NA, NA>,
    /// Intervals summed.
    pub intervals: usize,
    /// `Σ_R_j` per sensor.
    pub r_sum: Vec<DMatrix<f64>>,
    /// Readings summed per sensor.
    pub counts: Vec<usize>,
    /// The transition could not be re-linearized at a smoothed state: the lowest such point.
    pub q_failure: Option<EstimationError>,
    /// A sensor could not be re-linearized at a smoothed state: the lowest such point.
    pub r_failure: Option<EstimationError>,
}

impl<const NA: usize> Statistics<NA> {
    /// Empty sums for sensors of noise sizes `r`.
    pub fn new(r: &[DMatrix<f64>]) -> Self {
        Self {
            q_sum: SMatrix::zeros(),
            intervals: 0,
            r_sum: r
                .iter()
                .map(|m| DMatrix::zeros(m.nrows(), m.ncols()))
                .collect(),
            counts: vec![0; r.len()],
            q_failure: None,
            r_failure: None,
        }
    }

    /// Adds point `n`'s readings and, before the last point, the interval to `n + 1`. A failure
    /// is recorded (replacing one from a higher point) and the rest of that point's readings
    /// skipped; the sums are not used once a failure is recorded.
    pub fn add<F, const NU: usize>(
        &mut self,
        data: &MStepData<'_, F, NA, NU>,
        p: &SmoothedPoint<'_, NA>,
    ) where
        F: DiscretePlant<NA, NU, 0>,
    {
        let (n, grid) = (p.n, data.grid);
        let t = grid.times[n];
        let u = match grid.input(data.inputs, n) {
            Ok(u) => u,
            Err(e) => {
                self.q_failure = Some(e);
                return;
            }
        };
        if let Err(e) = self.add_readings(data, p, &u) {
            self.r_failure = Some(e);
        }
        if let Some((mean_next, cov_next, c)) = p.next {
            let dt = grid.times[n + 1] - t;
            match linearize_state(
                data.transition,
                p.mean,
                &u,
                &SVector::<f64, 0>::zeros(),
                t,
                dt,
            ) {
                Ok(lin) => {
                    let res = mean_next - lin.next;
                    let a = lin.a;
                    let term =
                        res * res.transpose() + cov_next - c * a.transpose() - a * c.transpose()
                            + a * p.cov * a.transpose();
                    self.q_sum += if data.per_second { term / dt } else { term };
                    self.intervals += 1;
                }
                Err(source) => {
                    self.q_failure = Some(EstimationError::Model { step: n, t, source });
                }
            }
        }
    }

    /// Point `n`'s readings, in log order, up to the first that fails.
    fn add_readings<F, const NU: usize>(
        &mut self,
        data: &MStepData<'_, F, NA, NU>,
        p: &SmoothedPoint<'_, NA>,
        u: &SVector<f64, NU>,
    ) -> Result<(), EstimationError> {
        let (n, grid) = (p.n, data.grid);
        let t = grid.times[n];
        for &(j, k) in &grid.updates[n] {
            let sensor = &data.sensors[j];
            let y = &data.log.records()[k].value;
            let at = (p.mean, p.cov, u, t);
            let sum = &mut self.r_sum[j];
            match sensor.model.dimension() {
                1 => add_reading_term::<1, NA, NU>(sum, sensor, y, at),
                2 => add_reading_term::<2, NA, NU>(sum, sensor, y, at),
                3 => add_reading_term::<3, NA, NU>(sum, sensor, y, at),
                4 => add_reading_term::<4, NA, NU>(sum, sensor, y, at),
                5 => add_reading_term::<5, NA, NU>(sum, sensor, y, at),
                6 => add_reading_term::<6, NA, NU>(sum, sensor, y, at),
                _ => add_reading_term_dynamic(sum, sensor, y, at),
            }
            .map_err(|source| EstimationError::Model { step: n, t, source })?;
            self.counts[j] += 1;
        }
        Ok(())
    }
}

/// A reading's smoothed state, covariance, input and time.
type ReadingAt<'a, const NA: usize, const NU: usize> = (
    &'a SVector<f64, NA>,
    &'a SMatrix<f64, NA, NA>,
    &'a SVector<f64, NU>,
    f64,
);

/// Adds `(y − h(x̂))(·)ᵀ + H P Hᵀ` of one reading to `sum`, at the sensor's compile-time size
/// `NY` (no allocation).
fn add_reading_term<const NY: usize, const NA: usize, const NU: usize>(
    sum: &mut DMatrix<f64>,
    sensor: &SensorSpec<NA, NU, 0>,
    y: &[f64],
    (mean, cov, u, t): ReadingAt<'_, NA, NU>,
) -> Result<(), ModelError> {
    check_sizes(sum, y, NY)?;
    let mut predicted = SVector::<f64, NY>::zeros();
    let mut h = SMatrix::<f64, NY, NA>::zeros();
    sensor.model.linearize_into(
        mean,
        u,
        &SVector::<f64, 0>::zeros(),
        t,
        predicted.as_mut_slice(),
        h.as_mut_slice(),
        &mut [],
    )?;
    let nu = SVector::<f64, NY>::from_column_slice(y) - predicted;
    let term = nu * nu.transpose() + h * cov * h.transpose();
    for (s, v) in sum.iter_mut().zip(term.iter()) {
        *s += v;
    }
    Ok(())
}

/// [`add_reading_term`] through run-time-sized matrices, for sensors of more outputs.
fn add_reading_term_dynamic<const NA: usize, const NU: usize>(
    sum: &mut DMatrix<f64>,
    sensor: &SensorSpec<NA, NU, 0>,
    y: &[f64],
    (mean, cov, u, t): ReadingAt<'_, NA, NU>,
) -> Result<(), ModelError> {
    let lin = sensor
        .model
        .linearize(mean, u, &SVector::<f64, 0>::zeros(), t)?;
    check_sizes(sum, y, lin.y.len())?;
    check_shape(JACOBIAN_X, lin.h.shape(), (lin.y.len(), NA))?;
    let nu = DVector::from_column_slice(y) - &lin.y;
    let pd = DMatrix::from_column_slice(NA, NA, cov.as_slice());
    *sum += &nu * nu.transpose() + &lin.h * pd * lin.h.transpose();
    Ok(())
}

/// A reading of `ny` values, and a sum of `ny × ny`.
fn check_sizes(sum: &DMatrix<f64>, y: &[f64], ny: usize) -> Result<(), ModelError> {
    check_dimensions([
        ("reading", ny, y.len()),
        ("measurement-noise sum", ny * ny, sum.len()),
    ])
}
