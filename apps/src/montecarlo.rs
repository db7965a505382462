//! The thesis's Monte Carlo study of the Lyapunov law (§3.5.4, Table 3.1): random splined paths,
//! random initial errors, no noise, no saturation; parallel (rayon), deterministic for a seed
//! whatever the thread count, shardable, mergeable.

use nalgebra::{SVector, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use steer_framework::Stamped;
use steer_needle_steering::paths::{Path, Spline};
use steer_needle_steering::{LyapunovController, LyapunovLaw, LyapunovSettings, Reference};
use steer_plants::tip_needle::{DEFAULT_KAPPA_PER_TESLA, ExactTipNeedle};
use steer_runner::{
    BoxError, ClosedLoop, LogEntry, RunSettings, Runner, Safety, SampledPlant, Shared,
};

use super::StudyError;

/// Summary of (a shard of) a Monte Carlo run; shards merge by adding counts.
///
/// # Example
/// ```
/// use steer_apps::thesis::MonteCarloSummary;
/// let a = MonteCarloSummary {
///     trajectories: 1, points: 10, points_within_1mm_count: 9, points_within_5_2mm_count: 10,
///     case_counts: [7, 2, 0, 0], // every point but the last has the law's case
///     total: 2, shard: Some((0, 2)), ..Default::default()
/// };
/// let b = MonteCarloSummary { shard: Some((1, 2)), ..a.clone() };
/// let m = MonteCarloSummary::merge(&[a, b])?;
/// assert_eq!((m.points, m.trajectories), (20, 2));
/// assert!((m.points_within_1mm - 0.9).abs() < 1e-12);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloSummary {
    /// Seed of the run.
    pub seed: u64,
    /// Trajectories simulated.
    pub trajectories: u64,
    /// Control points over all trajectories.
    pub points: u64,
    /// Points with position error ≤ 1 mm.
    pub points_within_1mm_count: u64,
    /// Points with position error ≤ 5.2 mm.
    pub points_within_5_2mm_count: u64,
    /// Trajectories whose final error is ≤ 1 mm.
    pub final_within_1mm_count: u64,
    /// Fraction of points ≤ 1 mm (thesis 95.62 %).
    pub points_within_1mm: f64,
    /// Fraction of final errors ≤ 1 mm (thesis 99.92 %).
    pub final_within_1mm: f64,
    /// Fraction of points ≤ 5.2 mm (thesis 99.999 %).
    pub points_within_5_2mm: f64,
    /// Control steps per case 1–4 (thesis: Case 1 99.75 %).
    pub case_counts: [u64; 4],
    /// Trajectories whose simulation failed (counted, not dropped silently).
    pub failures: u64,
    /// The first failures (index and reason), at most 10.
    pub failure_examples: Vec<String>,
    /// Wall time of this run or the sum over shards, s.
    pub wall_seconds: f64,
    /// Which trajectories: `shard`/`shards` of `total` (`None` for the whole run, merged or
    /// not).
    pub shard: Option<(u64, u64)>,
    /// Trajectories in the whole run (all shards).
    #[serde(default)]
    pub total: u64,
    /// How many shard summaries were merged into this one (0: it was run as one).
    #[serde(default)]
    pub shards_merged: u64,
}

impl MonteCarloSummary {
    fn finish(mut self) -> Self {
        let p = self.points.max(1) as f64;
        self.points_within_1mm = self.points_within_1mm_count as f64 / p;
        self.points_within_5_2mm = self.points_within_5_2mm_count as f64 / p;
        self.final_within_1mm =
            self.final_within_1mm_count as f64 / self.trajectories.max(1) as f64;
        self
    }

    /// Merges the shard summaries of one run into the run's summary. The shards must partition
    /// the run exactly: the same seed and total, the same shard count `N`, every shard `0..N`
    /// once, each with the trajectories its shard holds, and counts that are consistent.
    ///
    /// # Errors
    /// [`StudyError::Config`] naming what is missing, doubled or inconsistent (shards are
    /// numbered in the order given, from 1).
    ///
    /// # Example
    /// ```
    /// let a = steer_apps::thesis::run_montecarlo(6, 7, 0, 2, &|| {})?;
    /// let b = steer_apps::thesis::run_montecarlo(6, 7, 1, 2, &|| {})?;
    /// let all = steer_apps::thesis::run_montecarlo(6, 7, 0, 1, &|| {})?;
    /// let m = steer_apps::thesis::MonteCarloSummary::merge(&[b.clone(), a.clone()])?;
    /// assert_eq!((m.points, m.shard, m.shards_merged), (all.points, None, 2));
    /// assert!(steer_apps::thesis::MonteCarloSummary::merge(&[a.clone(), a]).unwrap_err().to_string().contains("twice"));
    /// assert!(steer_apps::thesis::MonteCarloSummary::merge(&[b]).unwrap_err().to_string().contains("missing"));
    /// # Ok::<(), steer_apps::StudyError>(())
    /// ```
    pub fn merge(parts: &[Self]) -> Result<Self, StudyError> {
        let bad = |why: String| Err(StudyError::Config(format!("merge: {why}")));
        let Some(first) = parts.first() else {
            return bad("nothing to merge".into());
        };
        for (i, p) in parts.iter().enumerate() {
            p.check()
                .map_err(|why| StudyError::Config(format!("merge: summary {}: {why}", i + 1)))?;
            if p.seed != first.seed || p.total != first.total {
                return bad(format!(
                    "summary {} is of seed {} and {} trajectories, summary 1 of seed {} and {}: shards of different runs",
                    i + 1,
                    p.seed,
                    p.total,
                    first.seed,
                    first.total
                ));
            }
        }
        let shards = match first.shard {
            Some((_, n)) => n,
            None => 1,
        };
        if shards > 1 << 20 {
            return bad(format!("{shards} shards: at most 2^20"));
        }
        let mut seen: Vec<Option<usize>> = vec![None; usize::try_from(shards).unwrap_or(1 << 20)];
        for (i, p) in parts.iter().enumerate() {
            let (k, n) = p.shard.unwrap_or((0, 1));
            if n != shards {
                return bad(format!(
                    "summary {} is shard {k}/{n}, summary 1 of {shards} shards",
                    i + 1
                ));
            }
            // `check` holds k < n = seen.len()
            let Some(slot) = usize::try_from(k).ok().and_then(|k| seen.get_mut(k)) else {
                return bad(format!("shard {k}/{n} is out of range"));
            };
            if let Some(j) = slot {
                return bad(format!(
                    "shard {k}/{n} is given twice (summaries {} and {})",
                    *j + 1,
                    i + 1
                ));
            }
            *slot = Some(i);
        }
        let missing: Vec<String> = seen
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_none())
            .map(|(k, _)| format!("{k}/{shards}"))
            .take(20)
            .collect();
        if !missing.is_empty() {
            return bad(format!("shards missing: {}", missing.join(", ")));
        }
        let mut m = Self {
            seed: first.seed,
            total: first.total,
            shards_merged: u64::try_from(parts.len()).unwrap_or(u64::MAX),
            ..Self::default()
        };
        // in shard order, so that the merged summary does not depend on the order the files
        // are given in
        for i in seen.iter().flatten() {
            m.absorb(&parts[*i])
                .map_err(|why| StudyError::Config(format!("merge: {why}")))?;
        }
        Ok(m.finish())
    }

    /// Adds another part's counts (overflow is an error, not a wrap).
    fn absorb(&mut self, p: &Self) -> Result<(), String> {
        let add = |a: &mut u64, b: u64| -> Result<(), String> {
            *a = a
                .checked_add(b)
                .ok_or_else(|| "a count overflows 64 bits".to_string())?;
            Ok(())
        };
        add(&mut self.trajectories, p.trajectories)?;
        add(&mut self.points, p.points)?;
        add(&mut self.points_within_1mm_count, p.points_within_1mm_count)?;
        add(
            &mut self.points_within_5_2mm_count,
            p.points_within_5_2mm_count,
        )?;
        add(&mut self.final_within_1mm_count, p.final_within_1mm_count)?;
        add(&mut self.failures, p.failures)?;
        for k in 0..4 {
            add(&mut self.case_counts[k], p.case_counts[k])?;
        }
        for e in &p.failure_examples {
            if self.failure_examples.len() < 10 {
                self.failure_examples.push(e.clone());
            }
        }
        self.wall_seconds += p.wall_seconds;
        Ok(())
    }

    /// Checks that a (shard) summary is consistent in itself.
    fn check(&self) -> Result<(), String> {
        if self.total == 0 {
            return Err(
                "no `total`: written by an older steer, or by hand; rerun its shard".into(),
            );
        }
        let (k, n) = self.shard.unwrap_or((0, 1));
        if n == 0 || k >= n {
            return Err(format!("shard {k}/{n} is invalid (need 0 ≤ K < N)"));
        }
        if self.shard.is_none() && self.shards_merged > 0 {
            return Err("already a merged run".into());
        }
        let expected = self.total.saturating_sub(k).div_ceil(n);
        if self.trajectories != expected {
            return Err(format!(
                "shard {k}/{n} of {} trajectories holds {expected}, the summary says {}",
                self.total, self.trajectories
            ));
        }
        let cases: u64 = self
            .case_counts
            .iter()
            .fold(0u64, |a, c| a.saturating_add(*c));
        if self.points_within_1mm_count > self.points_within_5_2mm_count
            || self.points_within_5_2mm_count > self.points
            || self.final_within_1mm_count > self.trajectories
            || self.failures > self.trajectories
            || cases > self.points
        {
            return Err("its counts are inconsistent (a count exceeds what it counts)".into());
        }
        // every point but a trajectory's last has its law's case; a failed trajectory may end on
        // a point with or without one
        let completed = self.trajectories - self.failures;
        if cases.saturating_add(self.trajectories) < self.points
            || cases.saturating_add(completed) > self.points
        {
            return Err(format!(
                "its case_counts sum to {cases} over {} points of {} trajectories ({} failed): every point but each trajectory's last has one case",
                self.points, self.trajectories, self.failures
            ));
        }
        Ok(())
    }
}

/// Most trajectories one run may hold.
pub const MAX_TRAJECTORIES: u64 = 1_000_000_000;

impl MonteCarloSummary {
    /// Adds one trajectory's counts.
    fn add(&mut self, o: &Outcome) {
        self.trajectories += 1;
        self.points += o.points;
        self.points_within_1mm_count += o.within_1;
        self.points_within_5_2mm_count += o.within_5;
        self.final_within_1mm_count += u64::from(o.final_ok);
        self.failures += u64::from(o.failed);
        if let Some(r) = &o.reason
            && self.failure_examples.len() < 10
        {
            self.failure_examples.push(r.clone());
        }
        for k in 0..4 {
            self.case_counts[k] += o.cases[k];
        }
    }
}

/// One trajectory's counts.
#[derive(Debug, Clone, Default)]
struct Outcome {
    points: u64,
    within_1: u64,
    within_5: u64,
    final_ok: bool,
    cases: [u64; 4],
    failed: bool,
    reason: Option<String>,
}

fn failed(reason: String) -> Outcome {
    Outcome {
        failed: true,
        reason: Some(reason),
        ..Outcome::default()
    }
}

/// Speed along the random paths, m/s.
const SPEED: f64 = 1e-3;

fn trajectory(seed: u64, index: u64) -> Outcome {
    // per-trajectory stream: independent of threads and shards
    let mut rng = StdRng::seed_from_u64(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let n_points = rng.random_range(4..=10);
    let points: Vec<Vector3<f64>> = (0..n_points)
        .map(|_| {
            Vector3::new(
                rng.random_range(0.0..0.2),
                rng.random_range(0.0..0.2),
                rng.random_range(0.0..0.2),
            )
        })
        .collect();
    let path = match Spline::through(&points) {
        Ok(p) => p,
        Err(e) => return failed(format!("#{index}: path: {e}")),
    };
    let resolution = rng.random_range(500..=5000usize);
    let duration = path.length() / SPEED;
    let dt = duration / resolution as f64;
    let start = path.at(0.0);
    // initial errors: position within a 5.2 mm ball, heading within 45°
    let offset = loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm() <= 1.0 {
            break v * 5.2e-3;
        }
    };
    let axis = loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let a = v - start.h * start.h.dot(&v);
        if a.norm() > 0.1 {
            break a.normalize();
        }
    };
    let angle = rng.random_range(0.0..45f64.to_radians());
    let h0 = UnitQuaternion::from_scaled_axis(axis * angle) * start.h;
    let p0 = start.p + offset;
    let controller = match LyapunovController::new(LyapunovSettings {
        law: LyapunovLaw::Blended,
        saturation: None,
        length_scale: 0.03,
        const_v: 5.0,
        const_b: 300.0,
        ..LyapunovSettings::for_duration(duration)
    }) {
        Ok(c) => c,
        Err(e) => return failed(format!("#{index}: controller: {e}")),
    };
    let x0 = SVector::<f64, 6>::from([p0[0], p0[1], p0[2], h0[0], h0[1], h0[2]]);
    let truth = match SampledPlant::new(
        ExactTipNeedle,
        x0,
        SVector::from([DEFAULT_KAPPA_PER_TESLA]),
        dt,
    ) {
        Ok(t) => Shared::new("needle truth", t),
        Err(e) => return failed(format!("#{index}: truth: {e}")),
    };
    let mut app = Follower {
        controller,
        path: &path,
        x: x0,
        dt,
        final_t: resolution as f64 * dt,
        out: Outcome::default(),
        last_error: f64::INFINITY,
    };
    let settings = RunSettings {
        // a slow path's samples may be seconds apart
        safety: Safety {
            sensor_timeout_s: (3.0 * dt).max(1.0),
            ..Safety::default()
        },
        ..RunSettings::simulated(dt, resolution as f64 * dt)
    };
    let run = Runner::<4>::new(settings).map(|r| {
        r.with_sensor::<_, 6>(truth.clone())
            .with_actuator::<_, 4>(truth.clone())
    });
    let result = run.and_then(|mut r| r.run(&mut app, &mut |_: &LogEntry<'_, ()>| Ok(())));
    let mut out = app.out;
    if let Err(e) = result {
        out.failed = true;
        out.reason = Some(format!("#{index}: {e}"));
    }
    out.final_ok = !out.failed && app.last_error <= 1e-3;
    out
}

/// The Lyapunov law along the path from the exact state; every slot counts one point, and the
/// last slot (the end of the path) only measures.
struct Follower<'p> {
    controller: LyapunovController,
    path: &'p Spline,
    x: SVector<f64, 6>,
    dt: f64,
    final_t: f64,
    out: Outcome,
    last_error: f64,
}

impl ClosedLoop<4> for Follower<'_> {
    type Record = ();

    fn measure(&mut self, _sensor: usize, reading: &Stamped<&[f64]>) -> Result<(), BoxError> {
        self.x = SVector::from_column_slice(reading.value);
        Ok(())
    }

    fn control(&mut self, t: f64) -> Result<(SVector<f64, 4>, ()), BoxError> {
        let r: Reference = self.path.reference(t, SPEED);
        let x = &self.x;
        let (p, h) = (
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        );
        let err = (p - r.p).norm();
        self.out.points += 1;
        if err <= 1e-3 {
            self.out.within_1 += 1;
        }
        if err <= 5.2e-3 {
            self.out.within_5 += 1;
        }
        self.last_error = err;
        if t >= self.final_t - 1e-9 {
            return Ok((SVector::zeros(), ()));
        }
        let c = self
            .controller
            .control(&p, &h, &r, DEFAULT_KAPPA_PER_TESLA, self.dt)?;
        self.out.cases[c.case.index() - 1] += 1;
        Ok((SVector::from([c.v, c.field[0], c.field[1], c.field[2]]), ()))
    }
}

/// Runs trajectories `shard, shard + shards, …` below `total` (all of them for `shard = 0`,
/// `shards = 1`) in parallel, calling `progress` as trajectories finish.
///
/// # Errors
/// [`StudyError::Config`] for an invalid shard.
///
/// # Example
/// ```
/// let s = steer_apps::thesis::run_montecarlo(4, 7, 0, 1, &|| {})?;
/// assert_eq!(s.trajectories, 4);
/// let again = steer_apps::thesis::run_montecarlo(4, 7, 0, 1, &|| {})?;
/// assert_eq!(s.points_within_1mm_count, again.points_within_1mm_count); // deterministic
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_montecarlo(
    total: u64,
    seed: u64,
    shard: u64,
    shards: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<MonteCarloSummary, StudyError> {
    if shards == 0 || shard >= shards {
        return Err(StudyError::Config(format!(
            "shard {shard}/{shards} is invalid (need 0 ≤ K < N)"
        )));
    }
    if total > MAX_TRAJECTORIES {
        return Err(StudyError::Config(format!(
            "{total} trajectories: at most {MAX_TRAJECTORIES} (at about 1400 per second on two cores, more would run for decades)"
        )));
    }
    let start = std::time::Instant::now();
    let count = total.saturating_sub(shard).div_ceil(shards);
    // reduced as it goes: each thread folds its contiguous run of trajectories, the runs are
    // combined in order, so memory is constant in the number of trajectories and the summary
    // (its first failures included) does not depend on the thread count
    let empty = || MonteCarloSummary {
        seed,
        ..Default::default()
    };
    let mut s = (0..count)
        .into_par_iter()
        .fold(empty, |mut acc, j| {
            let o = trajectory(seed, shard + j * shards);
            progress();
            acc.add(&o);
            acc
        })
        .reduce(empty, |mut a, b| {
            // two runs of one shard hold at most `total` trajectories: no overflow
            let _ = a.absorb(&b);
            a
        });
    s.shard = (shards > 1).then_some((shard, shards));
    s.total = total;
    s.wall_seconds = start.elapsed().as_secs_f64();
    Ok(s.finish())
}
