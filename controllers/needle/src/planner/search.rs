//! The search: the direct connection, then a rapidly-exploring random tree of arc-then-line
//! pieces, then shortcuts over its waypoints.

use std::time::Instant;

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use super::geometry::{Segment, arc_then_line, arr, single_arc};
use super::{Plan, PlanError, PlanRequest, PlannerSettings, Sphere, Unreachable};
use crate::ControlError;
use crate::checks::{finite, positive};
use crate::feasibility::check_path;

/// The request in vectors, with the planning radius.
struct Problem<'r> {
    entry: Vector3<f64>,
    direction: Vector3<f64>,
    target: Vector3<f64>,
    obstacles: &'r [Sphere],
    clearance: f64,
    min_radius: f64,
    max_turn: f64,
}

impl Problem<'_> {
    /// Smallest clearance of `segments` from the obstacles' surfaces (∞ without obstacles).
    fn clearance_of(&self, segments: &[Segment]) -> f64 {
        let mut least = f64::INFINITY;
        for seg in segments {
            for o in self.obstacles {
                let d = seg.distance_to(&Vector3::from(o.center_m)) - o.radius_m;
                least = least.min(d);
            }
        }
        least
    }

    /// Whether `segments`, after turning `turned` rad, keep the clearance, stay ahead of the
    /// entry plane and within the total turn.
    fn valid(&self, segments: &[Segment], turned: f64) -> bool {
        turned + turn(segments) <= self.max_turn
            && segments
                .iter()
                .all(|s| s.min_ahead(&self.entry, &self.direction) >= -1e-9)
            && self.clearance_of(segments) >= self.clearance
    }

    /// The gentlest valid connection from `(p, h)` to `goal`: the single arc through it when
    /// it is within the curvature allowed, else arc-then-line pieces from a gentler radius down
    /// to the smallest allowed.
    fn connect(
        &self,
        p: &Vector3<f64>,
        h: &Vector3<f64>,
        goal: &Vector3<f64>,
        turned: f64,
    ) -> Option<Vec<Segment>> {
        let (arc, gentlest) = single_arc(p, h, goal)?;
        if gentlest >= self.min_radius {
            let one = vec![arc];
            if self.valid(&one, turned) {
                return Some(one);
            }
        }
        let mut radii = [self.min_radius; 3];
        if gentlest.is_finite() && gentlest > self.min_radius {
            let ratio = self.min_radius / gentlest;
            for (k, r) in radii.iter_mut().enumerate() {
                *r = gentlest * ratio.powf((k + 1) as f64 / 3.0);
            }
        }
        radii
            .iter()
            .filter_map(|&r| arc_then_line(p, h, goal, r.max(self.min_radius)))
            .find(|segs| self.valid(segs, turned))
    }

    /// The path through `waypoints` then the target, each joined by [`Self::connect`].
    fn through(&self, waypoints: &[Vector3<f64>]) -> Option<Vec<Segment>> {
        let (mut p, mut h) = (self.entry, self.direction);
        let mut out = Vec::new();
        for goal in waypoints.iter().chain(std::iter::once(&self.target)) {
            let segs = self.connect(&p, &h, goal, turn(&out))?;
            if let Some(last) = segs.last() {
                (p, h) = last.end();
            }
            out.extend(segs);
        }
        Some(out)
    }
}

struct Node {
    p: Vector3<f64>,
    h: Vector3<f64>,
    /// Heading change from the entry, rad.
    turned: f64,
    parent: usize,
    segments: Vec<Segment>,
}

fn length(segments: &[Segment]) -> f64 {
    segments.iter().map(Segment::length).sum()
}

/// Total heading change, rad.
fn turn(segments: &[Segment]) -> f64 {
    segments.iter().map(|s| s.length() * s.curvature()).sum()
}

/// The shortest distance from the entry to the target a plan is made for, m.
pub const MIN_DISTANCE_M: f64 = 1e-6;

/// The most iterations a search may take (about a minute on one core).
pub const MAX_ITERATIONS: usize = 1_000_000;

fn check_request(
    request: &PlanRequest,
    settings: &PlannerSettings,
) -> Result<Vector3<f64>, ControlError> {
    settings.limits.validate()?;
    finite("entry", &request.entry_m)?;
    finite("direction", &request.direction)?;
    finite("target", &request.target_m)?;
    let reach = super::geometry::MAX_PLAN_REACH_M;
    for (what, p) in [("entry", &request.entry_m), ("target", &request.target_m)] {
        if p.iter().any(|c| c.abs() > reach) {
            return Err(ControlError::Input {
                what,
                why: format!(
                    "{p:?} m is not within ±{reach} m (a needle's insertion is centimetres)"
                ),
            });
        }
    }
    let distance = (Vector3::from(request.target_m) - Vector3::from(request.entry_m)).norm();
    if distance < MIN_DISTANCE_M {
        return Err(ControlError::Input {
            what: "target",
            why: format!(
                "is {:.3e} mm from the entry: closer than {} mm is nothing to plan",
                distance * 1e3,
                MIN_DISTANCE_M * 1e3
            ),
        });
    }
    // scaled first: a direction of 1e300 is a direction, not an overflow
    let raw = Vector3::from(request.direction);
    let largest = raw.amax();
    let direction = (largest > 0.0)
        .then(|| (raw / largest).normalize())
        .ok_or_else(|| ControlError::Input {
            what: "direction",
            why: "is the zero vector".into(),
        })?;
    if settings.max_iterations > MAX_ITERATIONS {
        return Err(ControlError::Settings {
            name: "max_iterations",
            why: format!(
                "{} is over the {MAX_ITERATIONS} the search may take",
                settings.max_iterations
            ),
        });
    }
    if !(request.clearance_m.is_finite() && request.clearance_m >= 0.0) {
        return Err(ControlError::Input {
            what: "clearance",
            why: format!("must be finite and ≥ 0, got {}", request.clearance_m),
        });
    }
    for (k, o) in request.obstacles.iter().enumerate() {
        finite("obstacle centre", &o.center_m)?;
        if !(o.radius_m.is_finite() && o.radius_m > 0.0) {
            return Err(ControlError::Input {
                what: "obstacle radius",
                why: format!(
                    "obstacle {k}: must be finite and positive, got {}",
                    o.radius_m
                ),
            });
        }
    }
    positive("step_m", settings.step_m)?;
    positive("max_turn_rad", settings.max_turn_rad)?;
    if !(0.0..1.0).contains(&settings.goal_bias) {
        return Err(ControlError::Settings {
            name: "goal_bias",
            why: format!("must lie in [0, 1), got {}", settings.goal_bias),
        });
    }
    Ok(direction)
}

/// Plans a path for `request` (module docs of [`super`]).
///
/// # Errors
/// [`PlanError::Invalid`] for a bad request or settings; [`PlanError::Unreachable`] saying which
/// limit or obstacle prevents the target.
///
/// # Example
/// A target 10 mm to the side at 80 mm depth is reached by an arc then a line; one behind the
/// entry is refused:
/// ```
/// use steer_needle_steering::planner::{plan, PlanRequest, PlannerSettings, Segment};
/// let mut request = PlanRequest { entry_m: [0.0; 3], direction: [0.0, 0.0, 1.0], target_m: [0.01, 0.0, 0.08],
///     obstacles: vec![], clearance_m: 0.002 };
/// let p = plan(&request, &PlannerSettings::default())?;
/// assert!(matches!(p.segments[0], Segment::Arc(_)) && p.end_error_m < 1e-4);
/// assert!(p.max_curvature_per_m <= p.allowed_curvature_per_m + 1e-9);
/// request.target_m = [0.0, 0.0, -0.05];
/// assert!(plan(&request, &PlannerSettings::default()).is_err());
/// # Ok::<(), steer_needle_steering::planner::PlanError>(())
/// ```
pub fn plan(request: &PlanRequest, settings: &PlannerSettings) -> Result<Plan, PlanError> {
    let started = Instant::now();
    let direction = check_request(request, settings)?;
    let (allowed_curvature, binding) = settings.limits.planning_curvature();
    let problem = Problem {
        entry: Vector3::from(request.entry_m),
        direction,
        target: Vector3::from(request.target_m),
        obstacles: &request.obstacles,
        clearance: request.clearance_m,
        min_radius: 1.0 / allowed_curvature,
        max_turn: settings.max_turn_rad,
    };
    let ahead = (problem.target - problem.entry).dot(&direction);
    if ahead <= 0.0 {
        return Err(PlanError::Unreachable(Unreachable::BehindEntry {
            ahead_m: ahead,
        }));
    }
    for (k, o) in request.obstacles.iter().enumerate() {
        let surface = |q: &Vector3<f64>| (q - Vector3::from(o.center_m)).norm() - o.radius_m;
        let d = surface(&problem.target);
        if d < problem.clearance {
            return Err(PlanError::Unreachable(Unreachable::TargetInObstacle {
                obstacle: k,
                distance_m: d,
            }));
        }
        let d = surface(&problem.entry);
        if d < problem.clearance {
            return Err(PlanError::Unreachable(Unreachable::EntryInObstacle {
                obstacle: k,
                distance_m: d,
            }));
        }
    }
    let (segments, iterations, waypoints) =
        match problem.connect(&problem.entry, &problem.direction, &problem.target, 0.0) {
            Some(direct) => (direct, 0, Vec::new()),
            None => search(&problem, settings).map_err(|nodes| {
                let needed = single_arc(&problem.entry, &problem.direction, &problem.target)
                    .map_or(f64::INFINITY, |(_, r)| r);
                if needed < problem.min_radius {
                    PlanError::Unreachable(Unreachable::TooSharp {
                        binding,
                        radius_needed_m: needed,
                        radius_allowed_m: problem.min_radius,
                    })
                } else {
                    PlanError::Unreachable(Unreachable::Blocked {
                        iterations: settings.max_iterations,
                        nodes,
                    })
                }
            })?,
        };
    finish(
        request,
        settings,
        &problem,
        segments,
        iterations,
        waypoints,
        allowed_curvature,
        binding,
        started,
    )
}

#[expect(clippy::too_many_arguments, reason = "one private assembly step")]
fn finish(
    request: &PlanRequest,
    settings: &PlannerSettings,
    problem: &Problem<'_>,
    segments: Vec<Segment>,
    iterations: usize,
    waypoints: Vec<Vector3<f64>>,
    allowed_curvature: f64,
    binding: crate::feasibility::BindingLimit,
    started: Instant,
) -> Result<Plan, PlanError> {
    let end = segments
        .last()
        .map_or(problem.entry, |s: &Segment| s.end().0);
    let mut plan = Plan {
        request: request.clone(),
        entry_m: arr(&problem.entry),
        direction: arr(&problem.direction),
        length_m: length(&segments),
        allowed_curvature_per_m: allowed_curvature,
        binding_limit: binding,
        max_curvature_per_m: segments.iter().map(Segment::curvature).fold(0.0, f64::max),
        total_turn_rad: turn(&segments),
        end_error_m: (end - problem.target).norm(),
        min_clearance_m: Some(problem.clearance_of(&segments)).filter(|c| c.is_finite()),
        segments,
        feasibility: None,
        iterations,
        waypoints_m: waypoints.iter().map(arr).collect(),
        planning_seconds: 0.0,
    };
    let path = plan.path()?;
    let feasibility = check_path(&path, &settings.limits)?;
    // every arc is within the planning curvature by construction: a violation is a defect
    feasibility.require()?;
    plan.feasibility = Some(feasibility);
    plan.planning_seconds = started.elapsed().as_secs_f64();
    Ok(plan)
}

/// The shortcut path found by the tree search: its pieces, the samples drawn and its waypoints.
type Found = (Vec<Segment>, usize, Vec<Vector3<f64>>);

/// The tree search; `Err(nodes grown)` when the budget runs out.
fn search(problem: &Problem<'_>, settings: &PlannerSettings) -> Result<Found, usize> {
    let mut rng = StdRng::seed_from_u64(settings.seed);
    let (lo, hi) = sampling_box(problem);
    let mut nodes = vec![Node {
        p: problem.entry,
        h: problem.direction,
        turned: 0.0,
        parent: 0,
        segments: Vec::new(),
    }];
    for iteration in 1..=settings.max_iterations {
        let sample = if rng.random::<f64>() < settings.goal_bias {
            problem.target
        } else {
            let s = Vector3::from_fn(|i, _| lo[i] + (hi[i] - lo[i]) * rng.random::<f64>());
            if (s - problem.entry).dot(&problem.direction) <= 0.0 {
                continue;
            }
            s
        };
        // nearest by distance plus the turn needed to face the sample
        let Some(near) = nodes
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let d = sample - n.p;
                let dist = d.norm();
                let turn = (n.h.dot(&d) / dist.max(1e-12)).clamp(-1.0, 1.0).acos();
                (k, dist + problem.min_radius * turn)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k)
        else {
            continue;
        };
        let (p, h, turned) = (nodes[near].p, nodes[near].h, nodes[near].turned);
        // toward the sample along the single arc when it is gentle enough, else the tightest turn
        let full = match single_arc(&p, &h, &sample) {
            Some((arc, r)) if r >= problem.min_radius => vec![arc],
            _ => match arc_then_line(&p, &h, &sample, problem.min_radius) {
                Some(segs) => segs,
                None => continue,
            },
        };
        let step = truncate(&full, settings.step_m);
        if step.is_empty() || !problem.valid(&step, turned) {
            continue;
        }
        let Some((q, hq)) = step.last().map(Segment::end) else {
            continue;
        };
        let turned = turned + turn(&step);
        nodes.push(Node {
            p: q,
            h: hq,
            turned,
            parent: near,
            segments: step,
        });
        let newest = nodes.len() - 1;
        if let Some(last) = problem.connect(&q, &hq, &problem.target, turned) {
            let mut chain = vec![newest];
            let mut k = newest;
            while k != 0 {
                k = nodes[k].parent;
                chain.push(k);
            }
            chain.reverse();
            let mut segments: Vec<Segment> = chain
                .iter()
                .flat_map(|&k| nodes[k].segments.iter().copied())
                .collect();
            segments.extend(last);
            let waypoints: Vec<Vector3<f64>> = chain[1..].iter().map(|&k| nodes[k].p).collect();
            let (segments, waypoints) = shortcut(problem, segments, waypoints);
            return Ok((segments, iteration, waypoints));
        }
    }
    Err(nodes.len())
}

/// The first `step` metres of `segments`.
fn truncate(segments: &[Segment], step: f64) -> Vec<Segment> {
    let mut out = Vec::new();
    let mut left = step;
    for s in segments {
        if left <= 0.0 {
            break;
        }
        let l = s.length();
        if l <= left {
            out.push(*s);
            left -= l;
        } else {
            out.push(s.truncated(left));
            left = 0.0;
        }
    }
    out
}

/// Removes waypoints while the path through the rest stays valid and gets no longer.
fn shortcut(
    problem: &Problem<'_>,
    mut best: Vec<Segment>,
    mut waypoints: Vec<Vector3<f64>>,
) -> (Vec<Segment>, Vec<Vector3<f64>>) {
    if let Some(rebuilt) = problem.through(&waypoints)
        && length(&rebuilt) <= length(&best)
    {
        best = rebuilt;
    }
    let mut k = 0;
    while k < waypoints.len() {
        let mut fewer = waypoints.clone();
        fewer.remove(k);
        match problem.through(&fewer) {
            Some(segs) if length(&segs) <= length(&best) * (1.0 + 1e-9) => {
                best = segs;
                waypoints = fewer;
            }
            _ => k += 1,
        }
    }
    (best, waypoints)
}

/// Where the tree samples: the box around entry, target and obstacles, grown by half a turning
/// radius.
fn sampling_box(problem: &Problem<'_>) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = problem.entry.inf(&problem.target);
    let mut hi = problem.entry.sup(&problem.target);
    for o in problem.obstacles {
        let c = Vector3::from(o.center_m);
        let r = Vector3::repeat(o.radius_m + problem.clearance);
        lo = lo.inf(&(c - r));
        hi = hi.sup(&(c + r));
    }
    let margin = Vector3::repeat(0.5 * problem.min_radius);
    (lo - margin, hi + margin)
}
