//! Path pieces of a plan (straight segments and circular arcs in any plane), the arc-then-line
//! steering between a pose and a point, and distances from pieces to points.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::ControlError;
use crate::paths::{Circle, Line, Path};

/// One piece of a planned path.
///
/// # Example
/// ```
/// use nalgebra::Vector3;
/// use steer_controllers::planner::Segment;
/// let s = Segment::Line { start_m: [0.0; 3], direction: [0.0, 0.0, 1.0], length_m: 0.01 };
/// let (p, h) = s.end();
/// assert!((p.z - 0.01).abs() < 1e-15 && h == Vector3::z());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Segment {
    /// A straight segment.
    Line {
        /// Start, m.
        start_m: [f64; 3],
        /// Unit direction.
        direction: [f64; 3],
        /// Length, m.
        length_m: f64,
    },
    /// A circular arc: `center + R (u cos θ + w sin θ)` for `θ ∈ [0, angle]`.
    Arc {
        /// Centre, m.
        center_m: [f64; 3],
        /// Radius, m.
        radius_m: f64,
        /// Unit vector from the centre to the start (`u`).
        start_dir: [f64; 3],
        /// Unit heading at the start (`w`, ⊥ `u`).
        heading: [f64; 3],
        /// Angle turned, rad.
        angle_rad: f64,
    },
}

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

pub(crate) fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

impl Segment {
    /// Length, m.
    ///
    /// # Example
    /// See [`Segment`].
    pub fn length(&self) -> f64 {
        match self {
            Self::Line { length_m, .. } => *length_m,
            Self::Arc {
                radius_m,
                angle_rad,
                ..
            } => radius_m * angle_rad,
        }
    }

    /// Curvature, 1/m.
    ///
    /// # Example
    /// See [`Segment`].
    pub fn curvature(&self) -> f64 {
        match self {
            Self::Line { .. } => 0.0,
            Self::Arc { radius_m, .. } => 1.0 / radius_m,
        }
    }

    /// Position and unit heading at arc length `s` from the piece's start (`0 ≤ s ≤ length`).
    ///
    /// # Example
    /// See [`Segment`].
    pub fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Self::Line {
                start_m, direction, ..
            } => (v3(start_m) + v3(direction) * s, v3(direction)),
            Self::Arc {
                center_m,
                radius_m,
                start_dir,
                heading,
                ..
            } => {
                let (u, w) = (v3(start_dir), v3(heading));
                let (sn, cs) = (s / radius_m).sin_cos();
                (
                    v3(center_m) + (u * cs + w * sn) * *radius_m,
                    w * cs - u * sn,
                )
            }
        }
    }

    /// Position and heading at the end.
    ///
    /// # Example
    /// See [`Segment`].
    pub fn end(&self) -> (Vector3<f64>, Vector3<f64>) {
        self.at(self.length())
    }

    /// The first `s` metres of this piece.
    pub(crate) fn truncated(&self, s: f64) -> Self {
        match *self {
            Self::Line {
                start_m, direction, ..
            } => Self::Line {
                start_m,
                direction,
                length_m: s,
            },
            Self::Arc {
                center_m,
                radius_m,
                start_dir,
                heading,
                ..
            } => Self::Arc {
                center_m,
                radius_m,
                start_dir,
                heading,
                angle_rad: s / radius_m,
            },
        }
    }

    /// Distance from `q` to the piece, m (closed form for both kinds).
    ///
    /// # Example
    /// ```
    /// use nalgebra::Vector3;
    /// use steer_controllers::planner::Segment;
    /// let s = Segment::Line { start_m: [0.0; 3], direction: [0.0, 0.0, 1.0], length_m: 0.01 };
    /// assert!((s.distance_to(&Vector3::new(0.003, 0.0, 0.005)) - 0.003).abs() < 1e-15);
    /// ```
    pub fn distance_to(&self, q: &Vector3<f64>) -> f64 {
        match self {
            Self::Line {
                start_m,
                direction,
                length_m,
            } => {
                let (a, d) = (v3(start_m), v3(direction));
                let s = (q - a).dot(&d).clamp(0.0, *length_m);
                (a + d * s - q).norm()
            }
            Self::Arc {
                center_m,
                radius_m,
                start_dir,
                heading,
                angle_rad,
            } => {
                let (u, w) = (v3(start_dir), v3(heading));
                let r = q - v3(center_m);
                let (a, b) = (r.dot(&u), r.dot(&w));
                let off_plane2 = (r - u * a - w * b).norm_squared();
                let in_plane = a.hypot(b);
                let mut phi = b.atan2(a);
                if phi < 0.0 {
                    phi += std::f64::consts::TAU;
                }
                if phi <= *angle_rad {
                    ((in_plane - radius_m).powi(2) + off_plane2).sqrt()
                } else {
                    let start = (self.at(0.0).0 - q).norm();
                    let end = (self.end().0 - q).norm();
                    start.min(end)
                }
            }
        }
    }

    /// The smallest value of `(x − origin)·normal` along the piece, m (how far it stays ahead of a
    /// plane).
    pub(crate) fn min_ahead(&self, origin: &Vector3<f64>, normal: &Vector3<f64>) -> f64 {
        match self {
            Self::Line { .. } => {
                let (a, b) = (self.at(0.0).0, self.end().0);
                (a - origin).dot(normal).min((b - origin).dot(normal))
            }
            Self::Arc {
                center_m,
                radius_m,
                start_dir,
                heading,
                angle_rad,
            } => {
                // (x − o)·n = c + R (α cos θ + β sin θ): the minimum is at an end or at the
                // angle where the derivative vanishes with a positive second derivative
                let (u, w) = (v3(start_dir), v3(heading));
                let c = (v3(center_m) - origin).dot(normal);
                let (al, be) = (u.dot(normal) * radius_m, w.dot(normal) * radius_m);
                let value = |th: f64| c + al * th.cos() + be * th.sin();
                let mut best = value(0.0).min(value(*angle_rad));
                let mut th = (-be).atan2(-al);
                if th < 0.0 {
                    th += std::f64::consts::TAU;
                }
                if th <= *angle_rad {
                    best = best.min(value(th));
                }
                best
            }
        }
    }

    /// The same piece as a [`Path`], validated.
    ///
    /// # Errors
    /// For a non-positive length or radius, or degenerate directions.
    pub(crate) fn to_path(self) -> Result<Box<dyn Path>, ControlError> {
        Ok(match self {
            Self::Line {
                start_m,
                direction,
                length_m,
            } => Box::new(Line::new(v3(&start_m), v3(&direction), length_m)?),
            Self::Arc {
                center_m,
                radius_m,
                start_dir,
                heading,
                angle_rad,
            } => Box::new(Circle::new(
                v3(&center_m),
                radius_m,
                v3(&start_dir),
                v3(&heading),
                angle_rad,
            )?),
        })
    }
}

/// Pieces shorter than this are dropped from a steering result, m.
const NEGLIGIBLE: f64 = 1e-9;

/// The arc of radius `radius` from pose `(p, h)` turning toward `goal`, then the straight line to
/// it; `None` when `goal` lies inside the turning circle (or straight behind). A goal straight
/// ahead gives the line alone.
///
/// In the plane of `h` and `goal − p`, with the lateral distance `l` and forward distance `f`,
/// the turning centre lies at `(R, 0)` and the tangent from the goal touches the circle after
/// `θ = atan2(t, −R) − atan2(f, l − R)` (mod 2π), `t = √(D² − R²)` the line's length.
pub(crate) fn arc_then_line(
    p: &Vector3<f64>,
    h: &Vector3<f64>,
    goal: &Vector3<f64>,
    radius: f64,
) -> Option<Vec<Segment>> {
    let d = goal - p;
    let forward = d.dot(h);
    let lateral_vec = d - h * forward;
    let lateral = lateral_vec.norm();
    if lateral <= 1e-12 * d.norm().max(1e-12) {
        return (forward > NEGLIGIBLE).then(|| {
            vec![Segment::Line {
                start_m: arr(p),
                direction: arr(h),
                length_m: forward,
            }]
        });
    }
    let n = lateral_vec / lateral;
    let (qx, qy) = (lateral - radius, forward);
    let dist2 = qx * qx + qy * qy;
    let r2 = radius * radius;
    if dist2 < r2 * (1.0 - 1e-12) {
        return None;
    }
    let t = (dist2 - r2).max(0.0).sqrt();
    let mut theta = t.atan2(-radius) - qy.atan2(qx);
    theta = theta.rem_euclid(std::f64::consts::TAU);
    let arc = Segment::Arc {
        center_m: arr(&(p + n * radius)),
        radius_m: radius,
        start_dir: arr(&-n),
        heading: arr(h),
        angle_rad: theta,
    };
    let mut out = Vec::with_capacity(2);
    let (q, hq) = arc.end();
    if theta * radius > NEGLIGIBLE {
        out.push(arc);
    }
    if t > NEGLIGIBLE {
        out.push(Segment::Line {
            start_m: arr(&q),
            direction: arr(&hq),
            length_m: t,
        });
    }
    (!out.is_empty()).then_some(out)
}

/// The single arc from `(p, h)` through `goal`, of radius `(l² + f²)/(2 l)` (the gentlest turn
/// that reaches it: lateral distance `l`, forward `f`), with that radius; the line alone for a
/// goal straight ahead, `None` straight behind.
pub(crate) fn single_arc(
    p: &Vector3<f64>,
    h: &Vector3<f64>,
    goal: &Vector3<f64>,
) -> Option<(Segment, f64)> {
    let d = goal - p;
    let forward = d.dot(h);
    let lateral_vec = d - h * forward;
    let lateral = lateral_vec.norm();
    if lateral <= 1e-12 * d.norm().max(1e-12) {
        return (forward > NEGLIGIBLE).then(|| {
            (
                Segment::Line {
                    start_m: arr(p),
                    direction: arr(h),
                    length_m: forward,
                },
                f64::INFINITY,
            )
        });
    }
    let n = lateral_vec / lateral;
    let radius = (lateral * lateral + forward * forward) / (2.0 * lateral);
    // the point at angle θ is p + R (1 − cos θ) n + R sin θ h
    let theta = (forward / radius).atan2(1.0 - lateral / radius);
    let theta = theta.rem_euclid(std::f64::consts::TAU);
    Some((
        Segment::Arc {
            center_m: arr(&(p + n * radius)),
            radius_m: radius,
            start_dir: arr(&-n),
            heading: arr(h),
            angle_rad: theta,
        },
        radius,
    ))
}
