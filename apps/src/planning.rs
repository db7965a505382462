//! Monte Carlo of planned insertions: random reachable targets behind random spherical obstacles
//! are planned, then tracked with noise and saturation; the share that ends within the 2 mm
//! clinical target of deep-brain stimulation (thesis §3.7) and the planning time.

use std::collections::BTreeMap;

use nalgebra::{SVector, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;
use steer_needle_steering::planner::{PlanError, PlanRequest, PlannerSettings, Sphere, plan};

use super::{StudyError, TrackSettings, TrackTrajectory, run_track_path};

/// Configuration of [`run_plan_study`].
///
/// # Example
/// ```
/// let c = steer_apps::thesis::PlanStudySettings::default();
/// assert_eq!((c.insertions, c.obstacles), (100, 5));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanStudySettings {
    /// Random scenes.
    pub insertions: usize,
    /// Seed of the scenes (the tracking of scene `k` uses seed `seed + k`).
    pub seed: u64,
    /// Spheres per scene, placed about the straight line to the target.
    pub obstacles: usize,
    /// Clearance kept from the spheres, m.
    pub clearance_m: f64,
    /// Track each plan with noise and saturation (the Table 3.2 setting); off: plan only.
    pub track: bool,
    /// Scale of the Table 2.2 process noise when tracking (docs/decisions/0007).
    pub process_noise_scale: f64,
    /// Planner settings (limits, fractions, search).
    pub planner: PlannerSettings,
}

impl Default for PlanStudySettings {
    fn default() -> Self {
        Self {
            insertions: 100,
            seed: 1,
            obstacles: 5,
            clearance_m: 2e-3,
            track: true,
            process_noise_scale: 0.05,
            planner: PlannerSettings::default(),
        }
    }
}

/// One scene and what became of it.
#[derive(Debug, Clone, Serialize)]
pub struct PlannedInsertion {
    /// The request.
    pub request: PlanRequest,
    /// `planned`, or the unreachable reason (`blocked`, `too_sharp`, …).
    pub outcome: String,
    /// Planning time, ms.
    pub planning_ms: f64,
    /// Path length, mm.
    pub length_mm: Option<f64>,
    /// Samples the tree search drew (0: the direct connection was free).
    pub iterations: Option<usize>,
    /// Tracked final error (true tip to target), mm.
    pub final_error_mm: Option<f64>,
    /// Tracked average error, mm.
    pub avg_error_mm: Option<f64>,
}

/// Order statistics of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// Nearest-rank percentiles of `values` (`None` when empty).
    ///
    /// # Example
    /// ```
    /// let s = steer_apps::thesis::Spread::of(&[3.0, 1.0, 2.0]).unwrap();
    /// assert_eq!((s.median, s.max), (2.0, 3.0));
    /// ```
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            median: rank(0.5),
            p95: rank(0.95),
            p99: rank(0.99),
            max: v[v.len() - 1],
        })
    }
}

/// Outcome of [`run_plan_study`].
#[derive(Debug, Clone, Serialize)]
pub struct PlanStudyReport {
    /// Configuration.
    pub config: PlanStudySettings,
    /// Scenes planned.
    pub planned: usize,
    /// Scenes per unreachable reason.
    pub unreachable: BTreeMap<String, usize>,
    /// Planning time over all scenes (one core, one after another), ms.
    pub planning_ms: Option<Spread>,
    /// Planning time of the planned scenes whose straight connection was blocked (the tree
    /// search ran), ms.
    pub searched_planning_ms: Option<Spread>,
    /// Scenes planned with the tree search.
    pub searched: usize,
    /// Final errors of the tracked plans, mm.
    pub final_error_mm: Option<Spread>,
    /// Share of tracked plans whose final error is below 2 mm.
    pub final_below_2mm: Option<f64>,
    /// Tracked plans whose run failed (with the reason in `insertions`).
    pub tracking_failures: usize,
    /// Every scene.
    pub insertions: Vec<PlannedInsertion>,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// A random scene: the target 60–110 mm deep and within the reach of a single arc at 1/1.3 of
/// the planning curvature (so that it is reachable without obstacles), and the spheres of
/// 3–6 mm radius centred within 15 mm of the straight line to it, between 40 % and 75 % of the
/// way (nearer the entry the needle cannot yet move aside: 7.5 mm at 30 mm depth with the
/// 64 mm turning radius), none covering the entry or the target.
fn scene(rng: &mut StdRng, cfg: &PlanStudySettings, min_radius: f64) -> PlanRequest {
    let depth = 0.06 + 0.05 * rng.random::<f64>();
    let r = 1.3 * min_radius;
    let reach = if depth < r {
        r - (r * r - depth * depth).sqrt()
    } else {
        0.04
    };
    let lateral = reach.min(0.04) * rng.random::<f64>().sqrt();
    let azimuth = std::f64::consts::TAU * rng.random::<f64>();
    let target = Vector3::new(lateral * azimuth.cos(), lateral * azimuth.sin(), depth);
    let mut obstacles = Vec::with_capacity(cfg.obstacles);
    while obstacles.len() < cfg.obstacles {
        let along = target * (0.4 + 0.35 * rng.random::<f64>());
        let offset = Vector3::from_fn(|_, _| rng.random::<f64>() - 0.5).normalize()
            * (0.015 * rng.random::<f64>());
        let center = along + offset;
        let radius = 0.003 + 0.003 * rng.random::<f64>();
        let keep = cfg.clearance_m + radius + 1e-3;
        if (center - target).norm() > keep && center.norm() > keep {
            obstacles.push(Sphere {
                center_m: [center[0], center[1], center[2]],
                radius_m: radius,
            });
        }
    }
    PlanRequest {
        entry_m: [0.0; 3],
        direction: [0.0, 0.0, 1.0],
        target_m: [target[0], target[1], target[2]],
        obstacles,
        clearance_m: cfg.clearance_m,
    }
}

/// Plans `cfg.insertions` random scenes one after another (timed), then tracks the plans in
/// parallel with noise and saturation.
///
/// # Errors
/// [`StudyError::Config`] for a planner that rejects its settings.
///
/// # Example
/// ```no_run
/// let r = steer_apps::thesis::run_plan_study(&steer_apps::thesis::PlanStudySettings::default())?;
/// println!("{:?}", r.final_below_2mm);
/// # Ok::<(), steer_apps::StudyError>(())
/// ```
pub fn run_plan_study(cfg: &PlanStudySettings) -> Result<PlanStudyReport, StudyError> {
    let started = std::time::Instant::now();
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let min_radius = 1.0 / cfg.planner.limits.planning_curvature().0;
    let mut planned = Vec::with_capacity(cfg.insertions);
    let mut insertions = Vec::with_capacity(cfg.insertions);
    let mut unreachable = BTreeMap::new();
    for _ in 0..cfg.insertions {
        let request = scene(&mut rng, cfg, min_radius);
        let t0 = std::time::Instant::now();
        let result = plan(&request, &cfg.planner);
        let planning_ms = t0.elapsed().as_secs_f64() * 1e3;
        let outcome = match &result {
            Ok(_) => "planned".to_string(),
            Err(PlanError::Unreachable(u)) => {
                let name = serde_json::to_value(u)
                    .ok()
                    .and_then(|v| v["reason"].as_str().map(str::to_string))
                    .unwrap_or_else(|| "unreachable".into());
                *unreachable.entry(name.clone()).or_insert(0) += 1;
                name
            }
            Err(e) => return Err(StudyError::failed("planner", e.to_string())),
        };
        insertions.push(PlannedInsertion {
            request,
            outcome,
            planning_ms,
            length_mm: result.as_ref().ok().map(|p| p.length_m * 1e3),
            iterations: result.as_ref().ok().map(|p| p.iterations),
            final_error_mm: None,
            avg_error_mm: None,
        });
        planned.push(result.ok());
    }
    let mut tracking_failures = 0;
    if cfg.track {
        let tracked: Vec<Option<Result<(f64, f64), String>>> = planned
            .par_iter()
            .enumerate()
            .map(|(k, p)| {
                p.as_ref().map(|p| {
                    let path = p.path().map_err(|e| e.to_string())?;
                    let (e, h) = (p.entry_m, p.direction);
                    let x0 = SVector::from([e[0], e[1], e[2], h[0], h[1], h[2]]);
                    let track = TrackSettings {
                        noise: true,
                        saturate: true,
                        seed: cfg.seed + k as u64,
                        process_noise_scale: cfg.process_noise_scale,
                        ..TrackSettings::new(TrackTrajectory::Planned)
                    };
                    run_track_path(&track, &path, x0)
                        .map(|r| (r.final_error_mm, r.avg_error_mm))
                        .map_err(|e| e.to_string())
                })
            })
            .collect();
        for (ins, t) in insertions.iter_mut().zip(tracked) {
            match t {
                Some(Ok((fin, avg))) => {
                    ins.final_error_mm = Some(fin);
                    ins.avg_error_mm = Some(avg);
                }
                Some(Err(why)) => {
                    tracking_failures += 1;
                    ins.outcome = format!("planned; tracking failed: {why}");
                }
                None => {}
            }
        }
    }
    let finals: Vec<f64> = insertions.iter().filter_map(|i| i.final_error_mm).collect();
    let times: Vec<f64> = insertions.iter().map(|i| i.planning_ms).collect();
    let searched: Vec<f64> = insertions
        .iter()
        .filter(|i| i.iterations.is_some_and(|n| n > 0))
        .map(|i| i.planning_ms)
        .collect();
    let tracked = finals.len() + tracking_failures;
    Ok(PlanStudyReport {
        config: *cfg,
        planned: planned.iter().filter(|p| p.is_some()).count(),
        unreachable,
        planning_ms: Spread::of(&times),
        searched_planning_ms: Spread::of(&searched),
        searched: searched.len(),
        final_error_mm: Spread::of(&finals),
        final_below_2mm: (tracked > 0)
            .then(|| finals.iter().filter(|e| **e < 2.0).count() as f64 / tracked as f64),
        tracking_failures,
        insertions,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}
