//! Planning a path for the needle from an entry point and insertion direction to a target,
//! around spherical obstacles, within the needle's limits (docs/decisions/0011).
//!
//! Paths are chains of circular arcs and straight lines, the curvature-bounded shortest paths
//! of Dubins for a free final heading. One arc-then-line piece joins a pose to a point
//! ([`Segment`]); a rapidly-exploring random tree of such pieces finds a way around obstacles
//! when the direct connection is blocked, and a shortcut pass then removes needless waypoints.
//! Every arc uses at most [`NeedleLimits::planning_curvature`], which keeps both the curvature
//! and the trailing wire's steady angle within their fractions of the limits in any direction.
//! The result is checked again by [`check_path`](crate::feasibility::check_path).
//!
//! # Example
//! ```
//! use steer_needle_steering::planner::{plan, PlanRequest, PlannerSettings, Sphere};
//! let request = PlanRequest {
//!     entry_m: [0.0, 0.0, 0.0],
//!     direction: [0.0, 0.0, 1.0],
//!     target_m: [0.0, 0.0, 0.12],
//!     obstacles: vec![Sphere { center_m: [0.0, 0.0, 0.06], radius_m: 0.004 }], // on the way
//!     clearance_m: 0.002,
//! };
//! let p = plan(&request, &PlannerSettings::default())?;
//! assert!(p.end_error_m < 1e-4 && p.min_clearance_m.is_some_and(|c| c >= 0.002));
//! assert!(p.feasibility.is_some_and(|f| f.feasible));
//! # Ok::<(), steer_needle_steering::planner::PlanError>(())
//! ```

mod geometry;
mod search;

pub use geometry::{ArcPiece, LinePiece, MAX_PLAN_REACH_M, Segment};
pub use search::{MAX_ITERATIONS, plan};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::ControlError;
use crate::feasibility::{BindingLimit, Feasibility, NeedleLimits};
use crate::paths::Piecewise;

/// A spherical obstacle (a vessel, a ventricle, a structure to spare).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Centre, m.
    pub center_m: [f64; 3],
    /// Radius, m.
    pub radius_m: f64,
}

/// What to plan: where the needle enters and heads, where it must end, what it must avoid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRequest {
    /// Entry point, m.
    pub entry_m: [f64; 3],
    /// Insertion direction (normalized by the planner). The tissue lies ahead of the plane
    /// through the entry perpendicular to it; the path never leaves it.
    pub direction: [f64; 3],
    /// Target, m.
    pub target_m: [f64; 3],
    /// Obstacles.
    pub obstacles: Vec<Sphere>,
    /// Smallest distance kept from every obstacle's surface, m.
    pub clearance_m: f64,
}

/// Settings of the planner.
///
/// # Example
/// ```
/// let s = steer_needle_steering::planner::PlannerSettings::default();
/// assert_eq!((s.limits.curvature_fraction, s.limits.wire_angle_fraction), (0.8, 0.5));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlannerSettings {
    /// The limits and the fractions of them a plan may use (default: the thesis's hardware at
    /// 0.8 of the curvature bound and 0.5 of the 45° wire angle).
    pub limits: NeedleLimits,
    /// Largest total heading change along a path, rad (default π: the thesis's half circle;
    /// loops are not clinical paths).
    pub max_turn_rad: f64,
    /// Samples of the tree search before giving up.
    pub max_iterations: usize,
    /// Longest piece a tree step adds, m.
    pub step_m: f64,
    /// Share of samples drawn at the target.
    pub goal_bias: f64,
    /// Seed of the search (plans are reproducible).
    pub seed: u64,
}

fn default_limits() -> NeedleLimits {
    NeedleLimits::thesis().with_fractions(0.8, 0.5)
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            limits: default_limits(),
            max_turn_rad: std::f64::consts::PI,
            max_iterations: 10000,
            step_m: 0.015,
            goal_bias: 0.1,
            seed: 1,
        }
    }
}

/// Why no path reaches the target.
///
/// # Example
/// ```
/// use steer_needle_steering::planner::{plan, PlanError, PlanRequest, PlannerSettings, Unreachable};
/// let request = PlanRequest {
///     entry_m: [0.0; 3],
///     direction: [0.0, 0.0, 1.0],
///     target_m: [0.0, 0.0, -0.01], // behind the entry
///     obstacles: vec![],
///     clearance_m: 0.0,
/// };
/// let err = plan(&request, &PlannerSettings::default()).unwrap_err();
/// assert!(matches!(err, PlanError::Unreachable(Unreachable::BehindEntry { .. })));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Unreachable {
    /// The target is not ahead of the entry plane (the needle cannot back out of the tissue).
    BehindEntry {
        /// Distance of the target ahead of the entry plane, m (≤ 0).
        ahead_m: f64,
    },
    /// The target lies inside the tightest turn allowed, and no detour within the tissue and
    /// the total turn was found.
    TooSharp {
        /// The limit that sets the tightest turn.
        binding: BindingLimit,
        /// The radius a single arc to the target would need, m.
        radius_needed_m: f64,
        /// The smallest radius allowed, m.
        radius_allowed_m: f64,
    },
    /// The target lies within an obstacle or its clearance.
    TargetInObstacle {
        /// Index of the obstacle.
        obstacle: usize,
        /// Distance from its surface, m (negative inside).
        distance_m: f64,
    },
    /// The entry lies within an obstacle or its clearance.
    EntryInObstacle {
        /// Index of the obstacle.
        obstacle: usize,
        /// Distance from its surface, m.
        distance_m: f64,
    },
    /// Obstacles block every path the search tried.
    Blocked {
        /// Samples drawn.
        iterations: usize,
        /// Tree nodes grown.
        nodes: usize,
    },
}

impl std::fmt::Display for Unreachable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BehindEntry { ahead_m } => write!(
                f,
                "the target lies {:.1} mm behind the entry plane",
                -ahead_m * 1e3
            ),
            Self::TooSharp {
                binding,
                radius_needed_m,
                radius_allowed_m,
            } => write!(
                f,
                "the target needs a turn of radius {:.1} mm; the {} limit allows {:.1} mm at the least",
                radius_needed_m * 1e3,
                binding.name(),
                radius_allowed_m * 1e3
            ),
            Self::TargetInObstacle {
                obstacle,
                distance_m,
            } => write!(
                f,
                "the target is {:.1} mm from obstacle {obstacle}, within the clearance",
                distance_m * 1e3
            ),
            Self::EntryInObstacle {
                obstacle,
                distance_m,
            } => write!(
                f,
                "the entry is {:.1} mm from obstacle {obstacle}, within the clearance",
                distance_m * 1e3
            ),
            Self::Blocked { iterations, nodes } => write!(
                f,
                "obstacles block every path found in {iterations} samples ({nodes} tree nodes)"
            ),
        }
    }
}

/// A failure to plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The request or the settings are invalid.
    #[error(transparent)]
    Invalid(#[from] ControlError),
    /// No path reaches the target.
    #[error("the target is unreachable: {0}")]
    Unreachable(Unreachable),
}

/// A planned path and how it uses the limits.
///
/// # Example
/// A free straight target: one line, no turn, no search:
/// ```
/// use steer_needle_steering::planner::{plan, PlanRequest, PlannerSettings, Segment};
/// let request = PlanRequest { entry_m: [0.0; 3], direction: [0.0, 0.0, 1.0], target_m: [0.0, 0.0, 0.1],
///     obstacles: vec![], clearance_m: 0.002 };
/// let p = plan(&request, &PlannerSettings::default())?;
/// assert!(matches!(p.segments.as_slice(), [Segment::Line(_)]));
/// assert!((p.length_m - 0.1).abs() < 1e-12 && p.total_turn_rad.abs() < 1e-12 && p.end_error_m < 1e-12);
/// assert_eq!((p.iterations, p.min_clearance_m, p.max_curvature_per_m), (0, None, 0.0));
/// # Ok::<(), steer_needle_steering::planner::PlanError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// What was asked.
    pub request: PlanRequest,
    /// Entry point, m (the first piece's start).
    pub entry_m: [f64; 3],
    /// Unit insertion direction (the first piece's heading).
    pub direction: [f64; 3],
    /// The pieces, in order; each starts where the previous ends, along its heading.
    pub segments: Vec<Segment>,
    /// Total length, m.
    pub length_m: f64,
    /// Largest curvature the planner allowed, 1/m, and the limit that set it.
    pub allowed_curvature_per_m: f64,
    /// The limit that set `allowed_curvature_per_m`.
    pub binding_limit: BindingLimit,
    /// Largest curvature used, 1/m.
    pub max_curvature_per_m: f64,
    /// Total heading change along the path, rad.
    pub total_turn_rad: f64,
    /// Distance from the path's end to the target, m.
    pub end_error_m: f64,
    /// Smallest distance from the path to an obstacle's surface, m (`None` without obstacles).
    pub min_clearance_m: Option<f64>,
    /// The path against the planning limits.
    #[serde(skip_deserializing, default = "unchecked")]
    pub feasibility: Option<Feasibility>,
    /// Samples the tree search drew (0 when the direct connection was free).
    pub iterations: usize,
    /// Waypoints kept after shortcutting (between entry and target), m.
    pub waypoints_m: Vec<[f64; 3]>,
    /// Planning time, s.
    pub planning_seconds: f64,
}

fn unchecked() -> Option<Feasibility> {
    None
}

/// Two consecutive pieces must meet within this, m.
const JOIN_TOLERANCE: f64 = 1e-6;

impl Plan {
    /// The plan as a path to track, after checking that its pieces are valid and continuous
    /// (a plan read from a file is checked here).
    ///
    /// # Errors
    /// [`ControlError::Input`] naming the first bad piece.
    ///
    /// # Example
    /// ```
    /// use steer_needle_steering::paths::Path;
    /// use steer_needle_steering::planner::{plan, PlanRequest, PlannerSettings};
    /// let request = PlanRequest {
    ///     entry_m: [0.0; 3], direction: [0.0, 0.0, 1.0], target_m: [0.0, 0.01, 0.05],
    ///     obstacles: vec![], clearance_m: 0.0,
    /// };
    /// let p = plan(&request, &PlannerSettings::default())?;
    /// let path = p.path()?;
    /// assert!((path.at(path.length()).p - nalgebra::Vector3::new(0.0, 0.01, 0.05)).norm() < 1e-9);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn path(&self) -> Result<Piecewise, ControlError> {
        let bad = |k: usize, why: String| ControlError::Input {
            what: "plan segment",
            why: format!("segment {k}: {why}"),
        };
        if self.segments.is_empty() {
            return Err(ControlError::Input {
                what: "plan",
                why: "has no segments".into(),
            });
        }
        let direction = Vector3::from(self.direction);
        if (direction.norm() - 1.0).abs() > 1e-9
            || self
                .entry_m
                .iter()
                .any(|c| !(c.is_finite() && c.abs() <= geometry::MAX_PLAN_REACH_M))
        {
            return Err(ControlError::Input {
                what: "plan",
                why: format!(
                    "its entry {:?} m must lie within ±{} m and its direction {:?} be a unit vector",
                    self.entry_m,
                    geometry::MAX_PLAN_REACH_M,
                    self.direction
                ),
            });
        }
        let mut pieces = Vec::with_capacity(self.segments.len());
        let mut previous: Option<(Vector3<f64>, Vector3<f64>)> = None;
        for (k, seg) in self.segments.iter().enumerate() {
            seg.check().map_err(|why| bad(k, why))?;
            let piece = seg.to_path().map_err(|e| bad(k, e.to_string()))?;
            let (start, heading) = seg.at(0.0);
            let expected =
                previous.unwrap_or((Vector3::from(self.entry_m), Vector3::from(self.direction)));
            if (start - expected.0).norm() > JOIN_TOLERANCE {
                return Err(bad(
                    k,
                    format!(
                        "starts {:.3} mm from where the path is",
                        (start - expected.0).norm() * 1e3
                    ),
                ));
            }
            if (heading - expected.1).norm() > 1e-4 {
                return Err(bad(k, "starts at a kink in the heading".into()));
            }
            previous = Some(seg.end());
            pieces.push(piece);
        }
        Piecewise::new(pieces)
    }
}
