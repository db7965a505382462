//! Closed-loop Lyapunov steering (thesis §3.5): the cube scenario, the runner's safe stop, and the
//! Monte Carlo study's determinism across shards.

use nalgebra::SVector;
use steer::adapters::{
    BoxError, ClosedLoop, LogEntry, RunError, RunSettings, Runner, Shared, SimulatedPlant,
};
use steer::apps::needle::{TrackSettings, TrackTrajectory, run_track};
use steer::apps::thesis::{MonteCarloSummary, run_montecarlo};
use steer::framework::Stamped;
use steer::plants::{PositionCamera, TipNeedle};

#[test]
fn cube_without_noise_or_saturation_tracks_within_the_thesis_average() {
    // Thesis §3.5.7: average error 0.05 mm without noise or saturation (4 mm initial offset).
    let r = run_track(&TrackSettings::new(TrackTrajectory::Cube)).unwrap();
    assert!(r.avg_error_mm <= 0.05, "average {} mm", r.avg_error_mm);
    assert!(r.final_error_mm < 0.05, "final {} mm", r.final_error_mm);
    assert!(r.converged_at_s.is_some_and(|t| t < 30.0));
}

#[test]
fn cube_with_saturation_stays_within_the_limits_and_converges() {
    let r = run_track(&TrackSettings {
        saturate: true,
        ..TrackSettings::new(TrackTrajectory::Cube)
    })
    .unwrap();
    assert!(r.avg_error_mm <= 0.1, "average {} mm", r.avg_error_mm);
    // converges: the error falls below 1 mm (measured at 20.0 s), stays below it (max after
    // convergence measured 0.98 mm) and ends near zero (measured 2.3e-8 mm)
    let at = r.converged_at_s.unwrap_or(f64::INFINITY);
    assert!(at <= 25.0, "error below 1 mm only after {at} s");
    let max = r.max_error_mm.unwrap_or(f64::INFINITY);
    assert!(max < 1.0, "max error after convergence {max} mm");
    assert!(
        r.final_error_mm < 1e-3,
        "final error {} mm",
        r.final_error_mm
    );
    assert!(
        r.samples
            .iter()
            .all(|s| s.v >= 0.0 && s.v <= 5.6e-3 + 1e-15)
    );
}

struct FailingController {
    calls: usize,
}

impl ClosedLoop<4> for FailingController {
    type Record = f64;
    fn measure(&mut self, _sensor: usize, _r: &Stamped<&[f64]>) -> Result<(), BoxError> {
        Ok(())
    }
    fn control(&mut self, t: f64) -> Result<(SVector<f64, 4>, f64), BoxError> {
        self.calls += 1;
        if self.calls > 3 {
            return Err("controller diverged".into());
        }
        Ok((SVector::from([1e-3, 0.0, 0.0, 0.0]), t))
    }
}

#[test]
fn runner_stops_the_device_safely_and_keeps_the_log_on_an_error() {
    let device = Shared::new(
        "needle",
        SimulatedPlant::<_, _, 6, 4, 1, 3>::new(
            TipNeedle::default(),
            PositionCamera,
            SVector::from([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
            SVector::from([455.0]),
            30.0,
            0,
        )
        .unwrap(),
    );
    let mut app = FailingController { calls: 0 };
    let mut logged = Vec::new();
    let err = Runner::<4>::new(RunSettings::simulated(0.2, 10.0))
        .unwrap()
        .with_sensor::<_, 3>(device.clone())
        .with_actuator::<_, 4>(device.clone())
        .run(&mut app, &mut |e: &LogEntry<'_, f64>| {
            if let LogEntry::Step { record, .. } = e {
                logged.push(**record);
            }
            Ok(())
        })
        .unwrap_err();
    assert!(matches!(err, RunError::Controller { .. }), "{err}");
    assert_eq!(device.with(|d| d.is_stopped()), Some(true));
    assert_eq!(logged.len(), 3); // every step before the failure was logged
}

#[test]
fn monte_carlo_is_deterministic_across_shards() {
    let all = run_montecarlo(12, 5, 0, 1, &|| {}).unwrap();
    let a = run_montecarlo(12, 5, 0, 3, &|| {}).unwrap();
    let b = run_montecarlo(12, 5, 1, 3, &|| {}).unwrap();
    let c = run_montecarlo(12, 5, 2, 3, &|| {}).unwrap();
    let merged = MonteCarloSummary::merge(&[a, b, c]).unwrap();
    assert_eq!(merged.trajectories, 12);
    assert_eq!(merged.points, all.points);
    assert_eq!(merged.points_within_1mm_count, all.points_within_1mm_count);
    assert_eq!(merged.case_counts, all.case_counts);
    assert_eq!(all.failures, 0);
    // a small sample already lands near the thesis's Table 3.1 (final ≤ 1 mm: 99.92 %)
    assert!(all.final_within_1mm >= 0.9, "{}", all.final_within_1mm);
}

#[test]
fn a_merge_takes_only_shards_that_partition_one_run() {
    let a = run_montecarlo(7, 5, 0, 3, &|| {}).unwrap();
    let b = run_montecarlo(7, 5, 1, 3, &|| {}).unwrap();
    let c = run_montecarlo(7, 5, 2, 3, &|| {}).unwrap();
    let all = run_montecarlo(7, 5, 0, 1, &|| {}).unwrap();
    // any order gives the same summary, and it is the whole run's
    let m = MonteCarloSummary::merge(&[c.clone(), a.clone(), b.clone()]).unwrap();
    let again = MonteCarloSummary::merge(&[a.clone(), b.clone(), c.clone()]).unwrap();
    assert_eq!(
        (
            m.trajectories,
            m.points,
            m.case_counts,
            m.shard,
            m.total,
            m.shards_merged
        ),
        (all.trajectories, all.points, all.case_counts, None, 7, 3)
    );
    assert_eq!(m.failure_examples, again.failure_examples);
    let refused =
        |parts: &[MonteCarloSummary]| MonteCarloSummary::merge(parts).unwrap_err().to_string();
    // a shard whose cases do not add up to its points (before, it was merged)
    let mut short = a.clone();
    short.case_counts[0] -= 5;
    assert!(refused(&[short, b.clone(), c.clone()]).contains("case_counts sum to"));
    // the same shard twice, a shard missing
    assert!(
        refused(&[a.clone(), a.clone(), b.clone()])
            .contains("shard 0/3 is given twice (summaries 1 and 2)")
    );
    assert!(refused(&[a.clone(), c.clone()]).contains("shards missing: 1/3"));
    // shards of another run: other seed, other total, other shard count
    let other_seed = run_montecarlo(7, 6, 1, 3, &|| {}).unwrap();
    assert!(refused(&[a.clone(), other_seed, c.clone()]).contains("different runs"));
    let other_total = run_montecarlo(8, 5, 1, 3, &|| {}).unwrap();
    assert!(refused(&[a.clone(), other_total, c.clone()]).contains("different runs"));
    let halves = run_montecarlo(7, 5, 1, 2, &|| {}).unwrap();
    assert!(refused(&[a.clone(), halves]).contains("summary 1 of 3 shards"));
    // counts that do not add up, a count that would wrap, a summary without its total
    let mut bad = b.clone();
    bad.points_within_1mm_count = bad.points + 1;
    assert!(refused(&[a.clone(), bad, c.clone()]).contains("inconsistent"));
    let mut huge = b.clone();
    huge.trajectories = u64::MAX;
    assert!(refused(&[a.clone(), huge, c.clone()]).contains("holds 2"));
    let mut old = b.clone();
    old.total = 0;
    assert!(refused(&[a.clone(), old, c.clone()]).contains("no `total`"));
    // a merged run is not a shard
    assert!(refused(&[m]).contains("already a merged run"));
    // and a run too large to finish is refused before it starts, in constant memory
    let err = run_montecarlo(u64::MAX, 1, 0, 1, &|| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("at most"), "{err}");
}
