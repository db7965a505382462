//! EM's E-step in bounded memory: the IEKS on the initial condition, each pass a forward EKF
//! pass and a backward RTS sweep that hands every smoothed point to the M-step's
//! [`Statistics`].
//!
//! A pass whose filter and smoother moments fit [`STORED_BUDGET_BYTES`] keeps them all (one
//! segment) and sums them once the IEKS has converged. A longer pass keeps the filter at every
//! segment start, runs each segment again during the sweep and sums as it goes (in every IEKS
//! pass, since which is the last is known only at its end). It holds one segment of moments and,
//! when the trajectory is kept, the smoothed mean of every grid point
//! (docs/design/em-memory.md). Both give the same numbers to the bit: the re-run starts from a
//! copy of the filter, and the sums run from the last point to the first either way.

use nalgebra::{SMatrix, SVector};
use steer_framework::{DiscretePlant, Gaussian, InputSchedule, MeasurementLog};

use crate::em_statistics::{MStepData, SmoothedPoint, Statistics};
use crate::inference::{Moments, rts_step};
use crate::iterated::iterate_initial_condition;
use crate::pass::{PassTotals, advance};
use crate::{
    Ekf, EkfSettings, EstimationError, InitialConditionSettings, StateSpaceModel, TimeGrid,
};

/// Memory for a pass's stored moments (filter and smoother), bytes: a pass whose grid fits keeps
/// them all, a longer one is streamed (docs/design/em-memory.md has the measurements behind the
/// figure).
pub(crate) const STORED_BUDGET_BYTES: usize = 16 << 20;

/// The fewest grid points per streamed segment.
const MIN_SEGMENT: usize = 64;

/// What the backward sweep needs of one grid point's forward pass.
#[derive(Clone)]
struct ForwardPoint<const NA: usize> {
    t: f64,
    predicted: Gaussian<NA>,
    /// `Cov(x(n−1), x(n) | data to n−1)` of the step into this point.
    cross_in: SMatrix<f64, NA, NA>,
    filtered: Gaussian<NA>,
}

/// `x̂(0|N)` and `P(0|N)`.
type FirstPoint<const NA: usize> = (SVector<f64, NA>, SMatrix<f64, NA, NA>);

/// One smoothed point kept for a later sum: `x̂(n|N)`, `P(n|N)` and `P(n+1, n | N)`.
type StoredPoint<const NA: usize> = (SVector<f64, NA>, SMatrix<f64, NA, NA>, SMatrix<f64, NA, NA>);

/// The grid points per segment: all of them when a pass's stored moments fit the budget, else
/// about `√points` (the filter copies at the segment starts and one segment's moments then take
/// about the same memory, both far below the budget, and a segment stays in cache).
pub(crate) fn segment_length<const NA: usize>(points: usize) -> usize {
    let per_point =
        std::mem::size_of::<ForwardPoint<NA>>() + std::mem::size_of::<StoredPoint<NA>>();
    if points <= STORED_BUDGET_BYTES / per_point.max(1) {
        points.max(1)
    } else {
        points.isqrt().max(MIN_SEGMENT)
    }
}

/// The E-step's result: what the M-step and the run's report need.
pub(crate) struct EStep<const NA: usize> {
    /// The last pass's log-likelihood.
    pub log_likelihood: f64,
    /// IEKS passes run.
    pub passes: usize,
    /// The prior of the last pass.
    pub prior: Gaussian<NA>,
    /// `x̂(n|N)` at every grid point (empty unless asked for).
    pub means: Vec<SVector<f64, NA>>,
    /// `x̂(0|N)` (none for an empty grid).
    pub first_mean: Option<SVector<f64, NA>>,
    /// `P(0|N)` (none for an empty grid).
    pub first_cov: Option<SMatrix<f64, NA, NA>>,
    /// The M-step's sums over the last pass.
    pub statistics: Statistics<NA>,
}

/// The filter's state and the grid span of one segment.
struct Segment<'m, F, const NA: usize, const NU: usize> {
    start: Ekf<'m, F, NA, NU, 0>,
    points: std::ops::Range<usize>,
}

/// The IEKS on the initial condition (as [`crate::smooth_initial_condition`]) with the M-step's
/// sums of the last pass (when `sums`: a likelihood alone needs none), `segment` grid points at a
/// time, keeping the smoothed means when `keep_means`.
pub(crate) fn e_step<F, const NA: usize, const NU: usize>(
    model: &StateSpaceModel<F, NA, NU, 0>,
    prior: &Gaussian<NA>,
    (inputs, log, grid): (&InputSchedule<NU>, &MeasurementLog, &TimeGrid),
    (ekf, ic): (&EkfSettings, &InitialConditionSettings),
    (r, per_second): (&[nalgebra::DMatrix<f64>], bool),
    (segment, keep_means, sums): (usize, bool, bool),
) -> Result<EStep<NA>, EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
{
    let data = MStepData {
        transition: &model.transition,
        sensors: &model.sensors,
        inputs,
        log,
        grid,
        per_second,
    };
    let streamed = segment < grid.times.len();
    let t0 = grid.times.first().copied().unwrap_or_default();
    let run = iterate_initial_condition(prior, t0, ic, |current| {
        let mut statistics = Statistics::new(r);
        let mut stored: Vec<StoredPoint<NA>> = Vec::with_capacity(if sums && !streamed {
            grid.times.len()
        } else {
            0
        });
        let mut means =
            vec![SVector::<f64, NA>::zeros(); if keep_means { grid.times.len() } else { 0 }];
        let sink = |p: SmoothedPoint<'_, NA>, keep: &mut Vec<StoredPoint<NA>>| {
            if sums && streamed {
                statistics.add(&data, &p);
            } else if sums {
                let cross = p.next.map_or_else(SMatrix::zeros, |(_, _, c)| *c);
                keep.push((*p.mean, *p.cov, cross));
            }
        };
        let (log_likelihood, first) = pass_and_sweep(
            model,
            current,
            (inputs, log, grid),
            ekf,
            segment,
            &mut means,
            &mut stored,
            sink,
        )?;
        Ok((
            (log_likelihood, first, means, stored, statistics),
            first.map(|(mean, _)| mean),
        ))
    })?;
    let (log_likelihood, first, means, stored, mut statistics) = run.last;
    // a stored pass: the same sums, in the streamed order (last point first)
    let last = stored.len();
    for (i, (mean, cov, _)) in stored.iter().enumerate() {
        let next = (i > 0).then(|| {
            let (m, c, _) = &stored[i - 1];
            (m, c, &stored[i].2)
        });
        statistics.add(
            &data,
            &SmoothedPoint {
                n: last - 1 - i,
                mean,
                cov,
                next,
            },
        );
    }
    Ok(EStep {
        log_likelihood,
        passes: run.passes,
        prior: run.prior,
        means,
        first_mean: first.map(|(mean, _)| mean),
        first_cov: first.map(|(_, cov)| cov),
        statistics,
    })
}

/// One forward pass from `prior` and the backward sweep over it, segment by segment from the
/// last; every smoothed point goes to `sink` (last first) and its mean into `means` (when it has
/// room). Returns the pass's log-likelihood and `x̂(0|N)`, `P(0|N)`.
fn pass_and_sweep<F, const NA: usize, const NU: usize>(
    model: &StateSpaceModel<F, NA, NU, 0>,
    prior: &Gaussian<NA>,
    data: (&InputSchedule<NU>, &MeasurementLog, &TimeGrid),
    ekf: &EkfSettings,
    segment: usize,
    means: &mut [SVector<f64, NA>],
    keep: &mut Vec<StoredPoint<NA>>,
    mut sink: impl FnMut(SmoothedPoint<'_, NA>, &mut Vec<StoredPoint<NA>>),
) -> Result<(f64, Option<FirstPoint<NA>>), EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
{
    let grid = data.2;
    let total = grid.times.len();
    let segment = segment.max(1);
    let t0 = grid.times.first().copied().unwrap_or_default();
    let mut filter = Ekf::new(model, *prior, t0, *ekf)?;
    let mut totals = PassTotals::default();
    let mut segments = Vec::with_capacity(total.div_ceil(segment.max(1)));
    let mut points: Vec<ForwardPoint<NA>> = Vec::with_capacity(segment.min(total));
    for n in 0..total {
        if n % segment == 0 {
            segments.push(Segment {
                start: filter.clone(),
                points: n..(n + segment).min(total),
            });
            points.clear();
        }
        points.push(forward_point(&mut filter, data, n, &mut totals)?);
    }
    // the sweep: the last segment's points are at hand, earlier ones are run again; the point
    // after a segment's last is carried over from the segment before
    let mut carried: Option<ForwardPoint<NA>> = None;
    let mut next: Option<(SVector<f64, NA>, SMatrix<f64, NA, NA>)> = None;
    let last = segments.len().saturating_sub(1);
    for (i, seg) in segments.into_iter().enumerate().rev() {
        if i != last {
            carried = points.first().cloned();
            let mut again = seg.start;
            points.clear();
            let mut unused = PassTotals::default();
            for n in seg.points.clone() {
                points.push(forward_point(&mut again, data, n, &mut unused)?);
            }
        }
        let first = seg.points.start;
        for n in seg.points.rev() {
            let now = &points[n - first];
            let after = points.get(n + 1 - first).or(carried.as_ref());
            let (mean, cov, cross) = match (after, &next) {
                (Some(after), Some((mean_next, cov_next))) => {
                    let step = rts_step(
                        Moments {
                            mean: &now.filtered.mean,
                            cov: &now.filtered.cov,
                        },
                        Moments {
                            mean: &after.predicted.mean,
                            cov: &after.predicted.cov,
                        },
                        &after.cross_in,
                        Moments {
                            mean: mean_next,
                            cov: cov_next,
                        },
                    )
                    .map_err(|source| EstimationError::Inference {
                        source,
                        sensor: None,
                        step: n,
                        t: now.t,
                    })?;
                    (step.mean, step.cov, Some(step.cross))
                }
                _ => (now.filtered.mean, now.filtered.cov, None),
            };
            sink(
                SmoothedPoint {
                    n,
                    mean: &mean,
                    cov: &cov,
                    next: match (&next, &cross) {
                        (Some((m, c)), Some(x)) => Some((m, c, x)),
                        _ => None,
                    },
                },
                keep,
            );
            if let Some(slot) = means.get_mut(n) {
                *slot = mean;
            }
            next = Some((mean, cov));
        }
    }
    Ok((totals.log_likelihood, next))
}

fn forward_point<F, const NA: usize, const NU: usize>(
    filter: &mut Ekf<'_, F, NA, NU, 0>,
    data: (&InputSchedule<NU>, &MeasurementLog, &TimeGrid),
    n: usize,
    totals: &mut PassTotals,
) -> Result<ForwardPoint<NA>, EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
{
    let point = advance(filter, data, n, totals, drop)?;
    Ok(ForwardPoint {
        t: data.2.times[n],
        predicted: point.predicted,
        cross_in: point.prediction.map_or_else(SMatrix::zeros, |p| p.cross),
        filtered: point.filtered,
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, SMatrix, SVector};
    use steer_framework::measurement_log::{MeasurementLog, SensorChannel};
    use steer_framework::{Discretized, Gaussian, InputSchedule, Rk4, Signal};
    use steer_plants::{PositionCamera, TipNeedle};

    use super::{MIN_SEGMENT, STORED_BUDGET_BYTES, segment_length};
    use crate::em::identify_in_segments;
    use crate::{EmSettings, ProcessNoise, SensorModel, StateSpaceModel};

    /// A curving insertion (the tip turns under a field) seen by a camera with deterministic
    /// pseudo-noise, identified with κ free: the IEKS takes several passes per iteration.
    fn fit(segment: Option<usize>) -> serde_json::Value {
        fit_keeping(segment, true)
    }

    fn fit_keeping(segment: Option<usize>, keep_trajectory: bool) -> serde_json::Value {
        let model = StateSpaceModel::new(
            Discretized::new(TipNeedle::default(), Rk4),
            SVector::from([400.0]),
            ProcessNoise::PerSecond(SMatrix::<f64, 6, 6>::identity() * 1e-9),
        )
        .unwrap()
        .with_sensor(
            SensorModel::<_, 3>::new("camera", PositionCamera),
            DMatrix::identity(3, 3) * 1e-8,
        )
        .unwrap();
        let mut u = InputSchedule::new();
        u.push(0.0, SVector::from([1e-3, 0.0, 2e-5, 0.0])).unwrap();
        let channel = SensorChannel::new(
            "camera",
            &[
                Signal::new("px", "m"),
                Signal::new("py", "m"),
                Signal::new("pz", "m"),
            ],
        );
        let mut log = MeasurementLog::new(vec![channel]).unwrap();
        let mut wobble = 0.37_f64;
        for k in 0..=40 {
            let t = 0.5 * f64::from(k);
            let mut y = [0.0, 1e-5 * t * t, 1e-3 * t];
            for v in &mut y {
                wobble = (wobble * 3.9 * (1.0 - wobble)).clamp(0.01, 0.99); // logistic map
                *v += 1e-4 * (wobble - 0.5);
            }
            log.push(t, 0, y.to_vec()).unwrap();
        }
        let prior = Gaussian::new(
            SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
            SMatrix::identity() * 1e-6,
        )
        .unwrap();
        let settings = EmSettings {
            max_iterations: 4,
            keep_trajectory,
            ..EmSettings::default()
        };
        let cov = SMatrix::<f64, 1, 1>::new(1e4);
        let fit = identify_in_segments::<_, 6, 4, 1, 7>(
            &model,
            (&prior, &cov, 0.0),
            (&u, &log),
            &settings,
            segment,
        )
        .unwrap();
        assert!(
            fit.history.iter().any(|h| h.ieks_passes > 1),
            "{:?}",
            fit.history
        );
        serde_json::to_value(&fit).unwrap()
    }

    #[test]
    fn streamed_segments_give_the_stored_pass_numbers_to_the_bit() {
        // serde_json writes each f64 as its shortest round-trip decimal: equal text, equal bits
        let stored = fit(None);
        for segment in [1, 5, 40] {
            assert_eq!(
                fit(Some(segment)),
                stored,
                "segments of {segment} grid points"
            );
        }
    }

    #[test]
    fn a_fit_without_its_trajectory_has_the_same_estimates() {
        for segment in [None, Some(5)] {
            let (mut with, without) = (fit(segment), fit_keeping(segment, false));
            assert!(
                with["smoothed_states"]
                    .as_array()
                    .is_some_and(|states| !states.is_empty())
            );
            assert_eq!(without["smoothed_states"], serde_json::json!([]));
            assert_eq!(without["smoothed_times"], serde_json::json!([]));
            for key in ["smoothed_states", "smoothed_times"] {
                with[key] = serde_json::json!([]);
            }
            assert_eq!(with, without, "segments {segment:?}");
        }
    }

    #[test]
    fn a_pass_that_fits_the_budget_is_one_segment_and_a_longer_one_is_split() {
        assert_eq!(segment_length::<10>(100), 100);
        assert_eq!(segment_length::<2>(1), 1);
        // the 10-state model's filter and smoother moments take 8·(1 + 2·10 + 3·10²) bytes and
        // up per point: 10⁶ points are over the budget, and go √10⁶ = 1000 at a time
        const { assert!(8 * (1 + 20 + 300) * 1_000_000 > STORED_BUDGET_BYTES) };
        assert_eq!(segment_length::<10>(1_000_000), 1000);
        assert_eq!(segment_length::<10>(1_000_001), 1000);
        // 10⁵ points of 10 states are over the budget too: √10⁵ = 316 at a time
        const { assert!(8 * 321 * 100_000 > STORED_BUDGET_BYTES) };
        assert_eq!(segment_length::<10>(100_000), 316);
        assert!(segment_length::<1>(STORED_BUDGET_BYTES) >= MIN_SEGMENT);
    }
}
