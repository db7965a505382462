//! EM's E-step in bounded memory: the IEKS on the initial condition, each pass a forward EKF
//! pass and a backward RTS sweep that hands every smoothed point to the M-step's
//! [`Statistics`].
//!
//! A pass whose filter and smoother moments fit [`STORED_BUDGET_BYTES`] keeps them all (one
//! segment) and sums them once the IEKS has converged. A longer pass keeps the filter at every
//! segment start, runs each segment again during the sweep and sums as it goes (in every IEKS
//! pass, since which is the last is known only at its end). It holds one segment of moments
//! (up to three when the re-runs go to a second thread, [`Pipelined`]) and,
//! when the trajectory is kept, the smoothed mean of every grid point
//! (docs/design/em-memory.md). Both give the same numbers to the bit: the re-run starts from a
//! copy of the filter, and the sums run from the last point to the first either way.

use std::ops::Range;
use std::sync::mpsc;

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
pub(crate) struct ForwardPoint<const NA: usize> {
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
pub(crate) struct Segment<'m, F, const NA: usize, const NU: usize> {
    start: Ekf<'m, F, NA, NU, 0>,
    points: Range<usize>,
}

/// What a pass runs over: the inputs, the readings and the grid.
type PassData<'d, const NU: usize> = (&'d InputSchedule<NU>, &'d MeasurementLog, &'d TimeGrid);

/// How a streamed sweep gets the forward points of its earlier segments again: [`Sequential`]
/// runs each one when the sweep reaches it, [`Pipelined`] runs the next one on a second thread
/// while the sweep works through the current one. Both hand the sweep the same points in the
/// same order, so the numbers are the same to the bit.
pub(crate) trait Rerun<F, const NA: usize, const NU: usize> {
    /// Runs `segments` again from their filter copies, the last first, and hands each one's
    /// grid span and forward points to `sweep`; the first error (of a re-run or of `sweep`)
    /// ends it. `spare` is a buffer to reuse (the forward pass's).
    fn rerun(
        segments: Vec<Segment<'_, F, NA, NU>>,
        data: PassData<'_, NU>,
        spare: Vec<ForwardPoint<NA>>,
        sweep: impl FnMut(Range<usize>, &[ForwardPoint<NA>]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError>;
}

/// Re-runs each segment on the sweep's own thread.
pub(crate) struct Sequential;

impl<F, const NA: usize, const NU: usize> Rerun<F, NA, NU> for Sequential
where
    F: DiscretePlant<NA, NU, 0>,
{
    fn rerun(
        segments: Vec<Segment<'_, F, NA, NU>>,
        data: PassData<'_, NU>,
        spare: Vec<ForwardPoint<NA>>,
        mut sweep: impl FnMut(Range<usize>, &[ForwardPoint<NA>]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        let mut points = spare;
        for segment in segments.into_iter().rev() {
            run_segment(segment.start, data, segment.points.clone(), &mut points)?;
            sweep(segment.points, &points)?;
        }
        Ok(())
    }
}

/// Re-runs the segments on a second thread, one ahead of the sweep (the plant must be `Sync`).
/// The two threads pass at most three segments' points between them, so memory stays that of
/// the sequential sweep plus two segments.
pub(crate) struct Pipelined;

/// One re-run segment, or the error that ended the re-runs.
type RerunResult<const NA: usize> = Result<(Range<usize>, Vec<ForwardPoint<NA>>), EstimationError>;

impl<F, const NA: usize, const NU: usize> Rerun<F, NA, NU> for Pipelined
where
    F: DiscretePlant<NA, NU, 0> + Sync,
{
    fn rerun(
        segments: Vec<Segment<'_, F, NA, NU>>,
        data: PassData<'_, NU>,
        spare: Vec<ForwardPoint<NA>>,
        mut sweep: impl FnMut(Range<usize>, &[ForwardPoint<NA>]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        if segments.is_empty() {
            return Ok(());
        }
        std::thread::scope(|scope| {
            // one segment waits in the channel while the next is being run
            let (to_sweep, from_rerun) = mpsc::sync_channel::<RerunResult<NA>>(1);
            let (to_rerun, returned) = mpsc::channel::<Vec<ForwardPoint<NA>>>();
            // the segments go to the thread once it exists: where the system refuses a thread,
            // they are still here and the sweep re-runs them itself
            let (hand_over, handed) = mpsc::channel::<Vec<Segment<'_, F, NA, NU>>>();
            let started = std::thread::Builder::new()
                .name("em-rerun".into())
                .spawn_scoped(scope, move || {
                    let Ok(segments) = handed.recv() else {
                        return;
                    };
                    for segment in segments.into_iter().rev() {
                        let mut points = returned.try_recv().unwrap_or_default();
                        let run =
                            run_segment(segment.start, data, segment.points.clone(), &mut points)
                                .map(|()| (segment.points, points));
                        let failed = run.is_err();
                        // a closed channel: the sweep stopped at an error of its own
                        if to_sweep.send(run).is_err() || failed {
                            return;
                        }
                    }
                });
            if started.is_err() {
                return Sequential::rerun(segments, data, spare, sweep);
            }
            // the thread's first buffer (it may have finished before taking it: then dropped)
            let _ = to_rerun.send(spare);
            if let Err(mpsc::SendError(segments)) = hand_over.send(segments) {
                // the thread is gone before it took them (it cannot be, but the sweep is owed
                // every segment)
                return Sequential::rerun(segments, data, Vec::new(), sweep);
            }
            for run in from_rerun {
                let (span, points) = run?;
                sweep(span, &points)?;
                // the re-run thread may have finished: then the buffer is simply dropped
                let _ = to_rerun.send(points);
            }
            Ok(())
        })
    }
}

/// Runs the filter copy `start` over the grid points `span` into `points` (cleared first).
fn run_segment<F, const NA: usize, const NU: usize>(
    mut start: Ekf<'_, F, NA, NU, 0>,
    data: PassData<'_, NU>,
    span: Range<usize>,
    points: &mut Vec<ForwardPoint<NA>>,
) -> Result<(), EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
{
    points.clear();
    let mut unused = PassTotals::default();
    for n in span {
        points.push(forward_point(&mut start, data, n, &mut unused)?);
    }
    Ok(())
}

/// The IEKS on the initial condition (as [`crate::smooth_initial_condition`]) with the M-step's
/// sums of the last pass (when `sums`: a likelihood alone needs none), `segment` grid points at a
/// time, keeping the smoothed means when `keep_means`.
pub(crate) fn e_step<F, R, const NA: usize, const NU: usize>(
    model: &StateSpaceModel<F, NA, NU, 0>,
    prior: &Gaussian<NA>,
    (inputs, log, grid): (&InputSchedule<NU>, &MeasurementLog, &TimeGrid),
    (ekf, ic): (&EkfSettings, &InitialConditionSettings),
    (r, per_second): (&[nalgebra::DMatrix<f64>], bool),
    (segment, keep_means, sums): (usize, bool, bool),
) -> Result<EStep<NA>, EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
    R: Rerun<F, NA, NU>,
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
        let (log_likelihood, first) = pass_and_sweep::<F, R, NA, NU>(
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
/// last (the earlier ones run again by `R`); every smoothed point goes to `sink` (last first)
/// and its mean into `means` (when it has room). Returns the pass's log-likelihood and
/// `x̂(0|N)`, `P(0|N)`.
fn pass_and_sweep<F, R, const NA: usize, const NU: usize>(
    model: &StateSpaceModel<F, NA, NU, 0>,
    prior: &Gaussian<NA>,
    data: PassData<'_, NU>,
    ekf: &EkfSettings,
    segment: usize,
    means: &mut [SVector<f64, NA>],
    keep: &mut Vec<StoredPoint<NA>>,
    mut sink: impl FnMut(SmoothedPoint<'_, NA>, &mut Vec<StoredPoint<NA>>),
) -> Result<(f64, Option<FirstPoint<NA>>), EstimationError>
where
    F: DiscretePlant<NA, NU, 0>,
    R: Rerun<F, NA, NU>,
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
    // the sweep: the last segment's points are at hand, earlier ones are run again
    let mut sweep = Sweep {
        carried: None,
        next: None,
        means,
        keep,
    };
    if let Some(last) = segments.pop() {
        sweep.segment(last.points, &points, &mut sink)?;
    }
    R::rerun(segments, data, points, |span, points| {
        sweep.segment(span, points, &mut sink)
    })?;
    Ok((totals.log_likelihood, sweep.next))
}

/// The backward sweep's state between segments.
struct Sweep<'a, const NA: usize> {
    /// The first forward point of the segment after the current one.
    carried: Option<ForwardPoint<NA>>,
    /// The smoothed mean and covariance of the point after the current one.
    next: Option<(SVector<f64, NA>, SMatrix<f64, NA, NA>)>,
    means: &'a mut [SVector<f64, NA>],
    keep: &'a mut Vec<StoredPoint<NA>>,
}

impl<const NA: usize> Sweep<'_, NA> {
    /// Smooths the grid points `span`, whose forward points are `points`, from the last.
    fn segment(
        &mut self,
        span: Range<usize>,
        points: &[ForwardPoint<NA>],
        sink: &mut impl FnMut(SmoothedPoint<'_, NA>, &mut Vec<StoredPoint<NA>>),
    ) -> Result<(), EstimationError> {
        let first = span.start;
        for n in span.rev() {
            let now = &points[n - first];
            let after = points.get(n + 1 - first).or(self.carried.as_ref());
            let (mean, cov, cross) = match (after, &self.next) {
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
                    next: match (&self.next, &cross) {
                        (Some((m, c)), Some(x)) => Some((m, c, x)),
                        _ => None,
                    },
                },
                self.keep,
            );
            if let Some(slot) = self.means.get_mut(n) {
                *slot = mean;
            }
            self.next = Some((mean, cov));
        }
        self.carried = points.first().cloned();
        Ok(())
    }
}

fn forward_point<F, const NA: usize, const NU: usize>(
    filter: &mut Ekf<'_, F, NA, NU, 0>,
    data: PassData<'_, NU>,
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

    use super::{MIN_SEGMENT, Pipelined, Rerun, STORED_BUDGET_BYTES, Sequential, segment_length};
    use crate::augment::Augmented;
    use crate::em::identify_in_segments;
    use crate::{EmSettings, ProcessNoise, SensorModel, StateSpaceModel};

    /// A curving insertion (the tip turns under a field) seen by a camera with deterministic
    /// pseudo-noise, identified with κ free: the IEKS takes several passes per iteration.
    fn fit(segment: Option<usize>) -> serde_json::Value {
        fit_keeping::<Sequential>(segment, true)
    }

    fn fit_keeping<R>(segment: Option<usize>, keep_trajectory: bool) -> serde_json::Value
    where
        R: for<'a> Rerun<Augmented<'a, Discretized<TipNeedle, Rk4>, 6, 4, 1, 7>, 7, 4>,
    {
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
        let fit = identify_in_segments::<_, R, 6, 4, 1, 7>(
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
            assert_eq!(
                fit_keeping::<Pipelined>(Some(segment), true),
                stored,
                "segments of {segment} grid points, re-run on a second thread"
            );
        }
    }

    #[test]
    fn a_fit_without_its_trajectory_has_the_same_estimates() {
        for segment in [None, Some(5)] {
            let (mut with, without) = (fit(segment), fit_keeping::<Sequential>(segment, false));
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
